"""Real background plates: the scene's plate and road mask, and compositing rendered vehicles over the plate.

A scene with ``background.plate`` is rendered as vehicles only (an empty
:class:`simgen.world.World`); :func:`composite` lays the renderer's colour pass
over the plate with its multisample coverage, so a pixel no vehicle touches
keeps the plate's value exactly. The images are read once per process and
kept while their files do not change (workers render many frames of one scene).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from centerloc3d.io.plates import read_plate, read_road_mask


@dataclass(frozen=True)
class Background:
    """``plate (H, W, 3)`` uint8 RGB or None, ``road_mask (H, W)`` bool (True = road) or None; both read-only."""

    plate: np.ndarray | None = None
    road_mask: np.ndarray | None = None


_CACHE: dict = {}


def _resized(image: np.ndarray, image_size, nearest: bool) -> np.ndarray:
    """``image`` at ``image_size`` ``(W, H)``: OpenCV's area resize (pixel centres ``u' = s (u + 0.5) - 0.5``,
    as :meth:`CameraModel.scaled`), nearest neighbour for a boolean mask."""
    import cv2

    if tuple(image.shape[1::-1]) == tuple(image_size):
        return image
    if nearest:
        return cv2.resize(image.astype(np.uint8), tuple(image_size), interpolation=cv2.INTER_NEAREST).astype(bool)
    return cv2.resize(image, tuple(image_size), interpolation=cv2.INTER_AREA)


def _read_cached(reader, path: Path, source_size, image_size) -> np.ndarray:
    stat = path.stat()
    key = (reader.__name__, str(path.resolve()), stat.st_mtime_ns, stat.st_size, tuple(source_size), tuple(image_size))
    if key not in _CACHE:
        for old in [k for k in _CACHE if k[:2] == key[:2]]:  # the file changed: forget its old content
            del _CACHE[old]
        image = np.ascontiguousarray(_resized(reader(path, source_size), image_size, nearest=reader is read_road_mask))
        image.setflags(write=False)
        _CACHE[key] = image
    return _CACHE[key]


def scene_background(scene, image_size) -> Background | None:
    """The plate and road mask of ``scene`` (a :class:`centerloc3d.scene.SceneConfig`) at ``image_size`` ``(W, H)``.

    The files must have the scene's ``camera.image_size``; they are resized to
    ``image_size`` (the rendered size, ``camera.render_scale`` times it). None
    when the scene has neither. Raises (naming the file) when one is missing,
    unreadable or of another size: :func:`centerloc3d.scene.load_scene` checks
    the same, so a loaded scene only fails here if its files changed.
    """
    plate_path, mask_path = scene.background_paths()
    if plate_path is None and mask_path is None:
        return None
    source = scene.camera.image_size
    plate = None if plate_path is None else _read_cached(read_plate, plate_path, source, image_size)
    mask = None if mask_path is None else _read_cached(read_road_mask, mask_path, source, image_size)
    return Background(plate=plate, road_mask=mask)


def occluder_boxes(scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """The plate's ``background.occluders`` of ``scene`` as road-aligned boxes (yaw 0): ``(center (3,), dims (3,))``
    in metres, ``center`` the box centre (z = ``bottom`` + h / 2) and ``dims`` ``(l, w, h)``, l along the road."""
    return [(np.array([o.center[0], o.center[1], o.bottom + o.dims[2] / 2]), np.array(o.dims, dtype=np.float64))
            for o in scene.background.occluders]


def composite(plate: np.ndarray, color: np.ndarray, coverage: np.ndarray) -> np.ndarray:
    """Rendered vehicles over a plate: ``color + (1 - coverage / 255) * plate``, uint8 ``(H, W, 3)``.

    Args:
        plate: ``(H, W, 3)`` uint8 background.
        color: ``(H, W, 3)`` uint8 colour pass, premultiplied by its coverage
            (the renderer draws over transparent black).
        coverage: ``(H, W)`` uint8, 0 = nothing drawn, 255 = fully covered
            (:attr:`simgen.render.RenderOutput.coverage`).

    Returns:
        A new image: the plate exactly where ``coverage == 0``, the colour pass
        exactly where it is 255, blended (rounded) in between.
    """
    plate, color, coverage = np.asarray(plate), np.asarray(color), np.asarray(coverage)
    if plate.shape != color.shape or plate.ndim != 3 or plate.shape[2] != 3 or coverage.shape != plate.shape[:2]:
        raise ValueError(f"composite: plate {plate.shape}, color {color.shape} and coverage {coverage.shape} "
                         f"must be (H, W, 3), (H, W, 3) and (H, W)")
    out = plate.copy()
    rows, cols = np.flatnonzero(coverage.any(axis=1)), np.flatnonzero(coverage.any(axis=0))
    if len(rows) == 0:
        return out
    box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]  # work inside the vehicles' bounding box only
    cov, col, bg, dst = coverage[box], color[box], plate[box], out[box]
    full = cov == 255
    dst[full] = col[full]
    edge = (cov > 0) & ~full
    if edge.any():
        a = cov[edge].astype(np.float32)[:, None] / 255.0
        mixed = col[edge].astype(np.float32) + (1.0 - a) * bg[edge].astype(np.float32)
        dst[edge] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)
    return out
