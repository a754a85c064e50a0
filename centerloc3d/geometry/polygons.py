"""Convex polygons in the plane: hull and overlap test (pure NumPy).

Used for image silhouettes of boxes (pixels) and ground footprints (metres);
the functions do not care about the unit. The area of the intersection of
convex polygons (batched clipping, for IoU) is in :mod:`centerloc3d.metrics.polygon`.
"""
from __future__ import annotations

import numpy as np

__all__ = ["convex_hull_2d", "convex_polygons_intersect"]


def convex_hull_2d(points) -> np.ndarray:
    """``(K, 2)`` convex hull of ``points (N, 2)``, counter-clockwise (monotone chain).

    Counter-clockwise means a positive shoelace area (with image coordinates,
    y down, the polygon turns clockwise on screen). Collinear points are
    dropped; the hull starts at the lexicographically smallest point. With
    two points or fewer the sorted points are returned.
    """
    pts = sorted(map(tuple, np.asarray(points, dtype=np.float64)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def convex_polygons_intersect(a, b, tol: float = 1e-9) -> bool:
    """Whether convex polygons ``a (N, 2)`` and ``b (M, 2)`` overlap by more than ``tol`` (separating axes).

    ``tol`` is in the unit of the points: polygons that only touch, or overlap
    by at most ``tol`` along some edge normal, do not intersect.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], -1)
        for n in normals:
            norm = np.hypot(*n)
            if norm < 1e-12:
                continue
            pa, pb = a @ (n / norm), b @ (n / norm)
            if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                return False
    return True
