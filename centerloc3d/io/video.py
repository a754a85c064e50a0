"""Reading video frames (OpenCV) and building background plates; writing images atomically."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from .files import DataFormatError, write_bytes_atomic


def _cv2():
    import cv2  # opencv-python-headless; imported here so that io stays importable without it

    return cv2


def open_video(path):
    """An opened ``cv2.VideoCapture``; a missing or unreadable file raises (naming it)."""
    cv2 = _cv2()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: video not found")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise DataFormatError(path, "video", "OpenCV cannot open it (unknown container or codec)")
    return cap


def video_frame_count(path) -> int | None:
    """The frame count the container reports, or None when it reports none."""
    cap = open_video(path)
    try:
        n = int(cap.get(_cv2().CAP_PROP_FRAME_COUNT))
    finally:
        cap.release()
    return n if n > 0 else None


def iter_video_frames(path, stride: int = 1, max_frames: int | None = None, start: int = 0,
                      seek: bool = False) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame index, BGR uint8 (H, W, 3) image)`` for frames ``start, start + stride, ...``.

    By default frames between the yielded ones are grabbed (decoded, not
    converted): exact indices with any codec. ``seek=True`` jumps with
    ``CAP_PROP_POS_FRAMES`` instead: much faster for large strides over long
    videos, but with inter-frame codecs a container may land a few frames off
    (fine for a background plate). Stops at the end of the video or after
    ``max_frames`` frames.
    """
    if int(stride) < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if max_frames is not None and int(max_frames) < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    if int(start) < 0:
        raise ValueError(f"start must be >= 0, got {start}")
    stride, start = int(stride), int(start)
    cv2 = _cv2()
    cap = open_video(path)
    try:
        count = 0
        if seek:
            index = start
            while max_frames is None or count < int(max_frames):
                if stride > 1 or index == start:
                    cap.set(cv2.CAP_PROP_POS_FRAMES, index)
                ok, frame = cap.read()
                if not ok:
                    break
                yield index, frame
                count += 1
                index += stride
            return
        index = 0
        while max_frames is None or count < int(max_frames):
            if index >= start and (index - start) % stride == 0:
                ok, frame = cap.read()
                if not ok:
                    break
                yield index, frame
                count += 1
            elif not cap.grab():
                break
            index += 1
    finally:
        cap.release()


def temporal_median(frames, rows_per_chunk: int = 64) -> np.ndarray:
    """Per-pixel median over frames ``(N, H, W[, C])`` uint8 -> ``(H, W[, C])`` uint8 (rounded).

    A pixel covered by moving objects in fewer than half of the frames gets
    its background value exactly (for odd N; for even N the two middle values
    are averaged). Computed in row chunks to bound the float memory.
    """
    stack = np.asarray(frames)
    if stack.ndim not in (3, 4) or stack.shape[0] == 0:
        raise ValueError(f"frames must have shape (N, H, W) or (N, H, W, C) with N >= 1, got {stack.shape}")
    out = np.empty(stack.shape[1:], dtype=np.uint8)
    for r in range(0, stack.shape[1], max(1, int(rows_per_chunk))):
        med = np.median(stack[:, r:r + rows_per_chunk], axis=0)
        out[r:r + rows_per_chunk] = np.clip(np.rint(med), 0, 255).astype(np.uint8)
    return out


def read_mask(path, shape) -> np.ndarray:
    """A binary image mask (non-zero = keep) as a ``(H, W)`` bool array; its size must match ``shape`` (H, W)."""
    cv2 = _cv2()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mask not found")
    mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise DataFormatError(path, "image", "not a readable image")
    if mask.shape != tuple(shape[:2]):
        raise DataFormatError(path, "size", f"mask is {mask.shape[1]}x{mask.shape[0]}, the video frames are {shape[1]}x{shape[0]}")
    return mask > 127


def write_image_atomic(path, image: np.ndarray, jpeg_quality: int = 95) -> None:
    """Encode ``image`` by the extension of ``path`` (.jpg, .png, ...) and write it atomically."""
    cv2 = _cv2()
    path = Path(path)
    ext = path.suffix.lower() or ".png"
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if ext in (".jpg", ".jpeg") else []
    ok, buf = cv2.imencode(ext, image, params)
    if not ok:
        raise ValueError(f"{path}: OpenCV cannot encode an image as '{ext}'")
    write_bytes_atomic(path, buf.tobytes())
