"""The paper's augmentations: colour jitter, horizontal flip, perspective transformation; and a zoom (not the
paper's: a random window of the input crop, for the far view of ``eval.far_view``).

Each geometric augmentation updates the projection matrix with the image
(:func:`centerloc3d.data.transforms.warp_sample`), so that projecting the 3D
ground truth with the new matrix gives the augmented 2D vertices.
Every random choice comes from the ``rng`` passed in.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from .sample import Sample
from .transforms import hflip_matrix, random_perspective_matrix, warp_sample


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation settings (YAML ``augment`` section).

    Attributes:
        color_jitter: relative range of brightness, contrast and saturation changes (0 = off).
        hue: hue shift range in degrees.
        flip: probability of a horizontal flip.
        perspective: probability of a random perspective warp.
        perspective_strength: corner displacement, as a fraction of the image size.
        zoom: probability that a sample's input crop is replaced by a random window of it (:func:`zoom_window`).
        zoom_scale: that window's size is the crop's divided by this (>= 1): the network sees it this much larger.
    """

    color_jitter: float = 0.3
    hue: float = 5.0
    flip: float = 0.5
    perspective: float = 0.3
    perspective_strength: float = 0.04
    zoom: float = 0.0
    zoom_scale: float = 1.5

    def __post_init__(self):
        for name in ("color_jitter", "flip", "perspective", "perspective_strength", "zoom"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"augment.{name} must be in [0, 1], got {v}")
        if not 0 <= self.hue <= 90:
            raise ValueError(f"augment.hue must be in [0, 90] degrees, got {self.hue}")
        if not 1 <= self.zoom_scale <= 4:
            raise ValueError(f"augment.zoom_scale must be in [1, 4], got {self.zoom_scale}")


def zoom_window(crop, scale: float, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A window of ``crop`` (``(left, top, right, bottom)`` fractions of the image), ``1 / scale`` of its width and
    height, placed uniformly at random inside it (two draws from ``rng``)."""
    left, top, right, bottom = crop
    w, h = (right - left) / scale, (bottom - top) / scale
    x0 = left + rng.random() * (right - left - w)
    y0 = top + rng.random() * (bottom - top - h)
    return x0, y0, x0 + w, y0 + h


def color_jitter(image: np.ndarray, strength: float, hue_deg: float, rng) -> np.ndarray:
    """Random brightness, contrast, saturation and hue of a uint8 RGB image."""
    b, c, s = 1.0 + rng.uniform(-strength, strength, size=3)
    dh = rng.uniform(-hue_deg, hue_deg)
    img = image.astype(np.float32)
    mean = img.mean()
    img = (img - mean) * c + mean * b
    img = np.clip(img, 0, 255).astype(np.uint8)
    if abs(s - 1.0) > 1e-3 or abs(dh) > 1e-3:
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(np.float32)
        hsv[..., 0] = np.mod(hsv[..., 0] + dh / 2.0, 180.0)  # OpenCV hue is in [0, 180)
        hsv[..., 1] = np.clip(hsv[..., 1] * s, 0, 255)
        img = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)
    return img


def hflip(sample: Sample) -> Sample:
    """Mirror the image left-right (and the world, so the camera stays proper; ``perspective`` swaps)."""
    return warp_sample(sample, hflip_matrix(sample.size[0]), sample.size, mirror=True)


def augment(sample: Sample, cfg: AugmentConfig, rng: np.random.Generator) -> Sample:
    """Colour jitter, then a flip, then a perspective warp, each drawn from ``rng``."""
    if cfg.color_jitter > 0 or cfg.hue > 0:
        sample = replace(sample, image=color_jitter(sample.image, cfg.color_jitter, cfg.hue, rng))
    if rng.random() < cfg.flip:
        sample = hflip(sample)
    if rng.random() < cfg.perspective:
        A = random_perspective_matrix(sample.size, cfg.perspective_strength, rng)
        sample = warp_sample(sample, A, sample.size)
    return sample
