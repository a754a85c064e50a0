"""Drawing 3D boxes over images (OpenCV; no torch)."""
from __future__ import annotations

import cv2
import numpy as np

from .constants import OTHER_TYPE_COLOR, TYPE_COLORS

# official vertex order: bottom 0-3, top 4-7 (see centerloc3d.geometry.boxes)
BOX_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))


def type_color(name: str) -> tuple[int, int, int]:
    """The RGB (0-255) drawing colour of vehicle type ``name`` (:data:`centerloc3d.constants.TYPE_COLORS`)."""
    return TYPE_COLORS.get(name, OTHER_TYPE_COLOR)


def draw_box3d(image: np.ndarray, vertex2d: np.ndarray, color=(0, 200, 255), thickness: int = 2,
               base_point=None, centroid=None, text: str | None = None) -> np.ndarray:
    """Draw one box (``vertex2d (8, 2)`` px, official order) in place on an RGB ``image``; returns it.

    The base point (vertex 1) is a filled circle, the 2D centroid a cross.
    """
    pts = np.round(np.asarray(vertex2d, dtype=np.float64) * 16).astype(np.int64)
    for a, b in BOX_EDGES:
        cv2.line(image, tuple(int(v) for v in pts[a]), tuple(int(v) for v in pts[b]), color, thickness, cv2.LINE_AA, shift=4)
    if base_point is not None:
        cv2.circle(image, tuple(int(round(v)) for v in base_point), 2 * thickness + 1, (255, 40, 40), -1, cv2.LINE_AA)
    if centroid is not None:
        cv2.drawMarker(image, tuple(int(round(v)) for v in centroid), (255, 255, 255), cv2.MARKER_CROSS, 6 * thickness, thickness)
    if text:
        org = tuple(int(v) for v in np.asarray(vertex2d)[4:].min(0) - [0, 4])
        cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.4 + 0.1 * thickness, color, max(1, thickness - 1), cv2.LINE_AA)
    return image


def draw_objects(image: np.ndarray, objects, thickness: int = 2, label: bool = True) -> np.ndarray:
    """Draw :class:`~centerloc3d.io.svld3d.ObjectLabel` boxes (base points, centroids, types) on a copy of ``image``."""
    out = np.ascontiguousarray(image.copy())
    for obj in objects:
        draw_box3d(out, obj.vertex2d, type_color(obj.type), thickness, obj.base_point, obj.centroid2d,
                   obj.type if label else None)
    return out
