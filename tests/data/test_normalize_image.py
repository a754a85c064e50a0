"""normalize_image: the NumPy reference expression, bit for bit, as a contiguous (3, H, W) float32 tensor."""
from __future__ import annotations

import numpy as np

from centerloc3d.data.dataset import MEAN, STD, normalize_image


def reference(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(((image.astype(np.float32) / 255.0 - MEAN) / STD).transpose(2, 0, 1))


def test_every_value_of_every_channel_bit_for_bit():
    values = np.arange(256, dtype=np.uint8)
    image = np.stack([values, values[::-1], np.roll(values, 77)], axis=1).reshape(16, 16, 3)
    x = normalize_image(image)
    assert x.dtype.is_floating_point and x.numpy().dtype == np.float32
    assert tuple(x.shape) == (3, 16, 16) and x.is_contiguous()
    np.testing.assert_array_equal(x.numpy(), reference(image))
    # by hand: the first pixel's red value is 0
    assert x[0, 0, 0].item() == np.float32((np.float32(0) / np.float32(255) - MEAN[0]) / STD[0])


def test_non_contiguous_and_odd_sized_inputs():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (41, 67, 3), dtype=np.uint8)
    flipped = image[::-1, ::2]  # a strided view, as a crop or flip hands over
    np.testing.assert_array_equal(normalize_image(flipped).numpy(), reference(flipped))
