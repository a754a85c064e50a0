"""Exact labels of rendered vehicles: official vertices, 2D box, visibility and truncation.

Pure NumPy / OpenCV (no pyrender). Visibility of vehicle k is the number of
pixels showing it in the instance pass divided by the pixels of its box
silhouette inside the image (the convex hull of its 8 projected vertices):
1 for an unoccluded box, below 1 when something hides it. (With the shaped
style the vehicle fills its box only partly, so even an unoccluded shaped
vehicle has visibility below 1.) Truncation is the fraction of the
silhouette's area that lies outside the image.
"""
from __future__ import annotations

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel, box_2d, perspective_from_center, project_points, projected_center
from centerloc3d.geometry.polygons import convex_hull_2d
from centerloc3d.io.svld3d import ObjectLabel

from .traffic import vehicle_vertices

def silhouette(vertices2d: np.ndarray) -> np.ndarray:
    """Convex hull ``(K, 2)`` (float64, px) of projected vertices ``(8, 2)`` (:func:`convex_hull_2d`).

    The vertices are first rounded to float32 and the hull starts at its
    lexicographically largest vertex: the values and the order OpenCV's
    ``convexHull`` gave the labels before (the OpenCV area routines below work
    in float32 anyway).
    """
    hull = convex_hull_2d(np.asarray(vertices2d, dtype=np.float32))
    start = max(range(len(hull)), key=lambda i: (hull[i, 0], hull[i, 1])) if len(hull) else 0
    return np.roll(hull, -start, axis=0)


def truncation(hull: np.ndarray, image_size) -> float:
    """Fraction of the polygon's area outside the image ``(width, height)``."""
    area = cv2.contourArea(hull.astype(np.float32))
    if area <= 0:
        return 1.0
    w, h = image_size
    rect = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], dtype=np.float32)
    inside, _ = cv2.intersectConvexConvex(hull.astype(np.float32), rect)
    return float(np.clip(1.0 - inside / area, 0.0, 1.0))


def pixel_box(hull: np.ndarray, image_size) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: the pixel columns ``x0 .. x1 - 1`` and rows ``y0 .. y1 - 1`` of the image that
    can hold a pixel centre of the polygon ``hull (K, 2)`` (its bounding box, clipped to the image)."""
    w, h = image_size
    x0, y0 = np.clip(np.floor(hull.min(0)).astype(int), 0, [w - 1, h - 1])
    x1, y1 = np.clip(np.ceil(hull.max(0)).astype(int) + 1, 1, [w, h])
    return int(x0), int(y0), int(x1), int(y1)


def _edges(hull: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Edge start points ``a``, end points ``b`` and the orientation sign of the polygon (+1 counter-clockwise)."""
    b = np.roll(hull, -1, axis=0)
    return hull, b, float(np.sign(np.sum(hull[:, 0] * b[:, 1] - b[:, 0] * hull[:, 1])) or 1.0)


def rasterize(hull: np.ndarray, image_size) -> tuple[np.ndarray, tuple[int, int]]:
    """Pixels of a convex polygon inside the image: a boolean crop and its top-left ``(x0, y0)``.

    A pixel belongs to the polygon when its centre (integer coordinates, as
    in the camera model) is inside, the rule OpenGL rasterises with.
    """
    x0, y0, x1, y1 = pixel_box(hull, image_size)
    px, py = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
    a, b, orient = _edges(hull)
    inside = np.ones(px.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(a, b):
        inside &= orient * ((bx - ax) * (py - ay) - (by - ay) * (px - ax)) >= 0
    return inside, (int(x0), int(y0))


def pixel_count(hull: np.ndarray, image_size) -> int:
    """Number of pixels of a convex polygon inside the image: ``rasterize(hull, image_size)[0].sum()``.

    Same pixel-centre rule as :func:`rasterize`, counted row by row: on the
    row of pixel centres ``y`` every edge bounds ``x`` from one side, so a row
    costs one bound per edge instead of one test per pixel.
    """
    x0, y0, x1, y1 = pixel_box(hull, image_size)
    a, b, orient = _edges(hull)
    py = np.arange(y0, y1, dtype=np.float64)[:, None]                                    # (R, 1)
    # inside edge (a, b): orient * ((bx - ax) (py - ay) - (by - ay) (px - ax)) >= 0, i.e. slope * px + c >= 0
    slope = -orient * (b[:, 1] - a[:, 1])                                                 # (E,)
    c = orient * ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) + (b[:, 1] - a[:, 1]) * a[:, 0])   # (R, E)
    lo = np.full(len(py), float(x0))
    hi = np.full(len(py), float(x1 - 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -c / slope
    up, down, flat = slope > 0, slope < 0, slope == 0
    if up.any():
        lo = np.maximum(lo, np.ceil(bound[:, up]).max(1))
    if down.any():
        hi = np.minimum(hi, np.floor(bound[:, down]).min(1))
    rows = (c[:, flat] >= 0).all(1) if flat.any() else np.ones(len(py), dtype=bool)
    return int(np.sum(np.clip(hi - lo + 1, 0, None)[rows]))


def label_vehicles(camera: CameraModel, vehicles, instances: np.ndarray | None, digits: int = 4) -> list[ObjectLabel]:
    """Official labels of ``vehicles`` (``simgen.traffic.Vehicle``) in the order given.

    Args:
        camera: the frame's camera.
        vehicles: sequence with ``.type``, ``.center (3,)``, ``.dims (3,)``, ``.yaw``.
        instances: ``(H, W)`` instance ids from the segmentation pass (k = k-th vehicle), or None.
        digits: decimals kept for pixel values in the file (the 3D values are exact).

    Returns:
        One :class:`ObjectLabel` per vehicle with extra tags ``visibility``,
        ``truncation`` and ``yaw`` (rad).
    """
    labels = []
    if not len(vehicles):
        return labels
    persp = perspective_from_center(np.array([veh.center for veh in vehicles], dtype=np.float64))
    v3s = vehicle_vertices(vehicles, persp)                                                    # (N, 8, 3)
    v2s = project_points(camera.P, v3s.reshape(-1, 3)).reshape(-1, 8, 2)                       # (N, 8, 2)
    boxes = np.round(box_2d(v2s, camera.image_size), digits)                                   # (N, 4)
    centres = np.round(projected_center(camera.P, v3s), digits)                                # (N, 2) veh_loc_2d
    for k, (veh, v3, v2) in enumerate(zip(vehicles, v3s, v2s), 1):
        hull = silhouette(v2)
        trunc = truncation(hull, camera.image_size)
        if instances is not None:
            # vehicle k's pixels all lie inside its silhouette's bounding box
            x0, y0, x1, y1 = pixel_box(hull, camera.image_size)
            shown = np.count_nonzero(instances[y0:y1, x0:x1] == k)
            vis = float(min(shown / max(pixel_count(hull, camera.image_size), 1), 1.0))
        else:
            vis = 1.0
        v2r = np.round(v2, digits)
        labels.append(ObjectLabel(
            type=veh.type,
            bbox2d=boxes[k - 1],
            vertex2d=v2r,
            dims=np.asarray(veh.dims, dtype=np.float64),
            perspective=str(persp[k - 1]),
            base_point=v2r[1].copy(),
            vertex3d=v3,
            centroid2d=centres[k - 1],
            extra={"visibility": f"{vis:.4f}", "truncation": f"{trunc:.4f}", "yaw": repr(float(veh.yaw))},
        ))
    return labels
