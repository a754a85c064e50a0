"""Background plates and road masks of real camera views (images the generator renders over).

A plate is an RGB image of exactly the camera's image size (a
``centerloc3d brno plate`` temporal median, or any still of the view); a road
mask is a binary image of the same size, white (non-zero) = road. Both are
read with OpenCV (imported on use, so that io stays importable without it);
errors name the file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import DataFormatError


def _imread(path, flags):
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise DataFormatError(path, "image", "not a readable image")
    return image


def _check_size(path, image: np.ndarray, image_size) -> None:
    w, h = (int(v) for v in image_size)
    if image.shape[:2] != (h, w):
        raise DataFormatError(path, "size", f"image is {image.shape[1]}x{image.shape[0]}, the camera's image_size is {w}x{h}")


def read_plate(path, image_size) -> np.ndarray:
    """``(H, W, 3)`` uint8 **RGB** plate; its size must equal ``image_size`` ``(W, H)`` (alpha dropped, grey expanded)."""
    import cv2

    image = _imread(path, cv2.IMREAD_COLOR)
    _check_size(path, image, image_size)
    return np.ascontiguousarray(image[..., ::-1])


def read_road_mask(path, image_size) -> np.ndarray:
    """``(H, W)`` bool road mask (True = road); its size must equal ``image_size`` ``(W, H)``.

    White is road: grey values above 127, or above 0 in a 0/1 image. A mask
    without any road pixel is refused.
    """
    import cv2

    image = _imread(path, cv2.IMREAD_GRAYSCALE)
    _check_size(path, image, image_size)
    mask = image > (127 if image.max() > 1 else 0)
    if not mask.any():
        raise DataFormatError(path, "mask", "no road (white) pixel")
    return mask



