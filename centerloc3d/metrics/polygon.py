"""Convex polygon clipping and area, vectorised over a batch of polygon pairs.

Polygons are stored padded: ``vertices (P, K, 2)`` with the first ``count[p]``
rows valid (the rest is ignored), in counter-clockwise order.
"""
from __future__ import annotations

import numpy as np


def polygon_area(vertices: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Signed shoelace area of padded polygons (positive when counter-clockwise).

    Args:
        vertices: ``(P, K, 2)``.
        count: ``(P,)`` valid vertices per polygon (fewer than 3 give 0).

    Returns:
        ``(P,)`` areas in the squared unit of ``vertices``.
    """
    P, K, _ = vertices.shape
    if K == 0:
        return np.zeros(P)
    idx = np.arange(K)
    valid = idx < count[:, None]
    nxt = np.where(idx + 1 < count[:, None], idx + 1, 0)
    nx = np.take_along_axis(vertices[..., 0], nxt, 1)
    ny = np.take_along_axis(vertices[..., 1], nxt, 1)
    cross = vertices[..., 0] * ny - vertices[..., 1] * nx
    return 0.5 * np.sum(np.where(valid, cross, 0.0), axis=1)


def clip_convex(subject: np.ndarray, clip: np.ndarray, subject_count=None):
    """Sutherland-Hodgman: each ``subject`` polygon clipped by the convex ``clip`` polygon of its pair.

    All pairs go through each clip edge together (a loop over the ``C`` clip
    edges only). A vertex on a clip edge counts as inside; a crossing is
    emitted only between strictly opposite sides, so divisions are safe. The
    output buffer grows to the largest vertex count in the batch (no
    truncation; a convex quadrilateral clipped by a quadrilateral has at most 8).

    Args:
        subject: ``(P, K, 2)`` padded polygons (any orientation is clipped, but
            areas are signed by it: pass counter-clockwise polygons).
        clip: ``(P, C, 2)`` convex polygons, counter-clockwise.
        subject_count: ``(P,)`` valid subject vertices; default ``K``.

    Returns:
        ``(vertices (P, K', 2), count (P,))`` of the intersections.
    """
    poly = np.asarray(subject, dtype=np.float64)
    clip = np.asarray(clip, dtype=np.float64)
    P, K, _ = poly.shape
    C = clip.shape[1]
    n = np.full(P, K, dtype=np.int64) if subject_count is None else np.asarray(subject_count, dtype=np.int64).copy()
    for j in range(C):
        if poly.shape[1] == 0:
            break
        a, b = clip[:, j], clip[:, (j + 1) % C]
        ex, ey = (b - a)[:, 0:1], (b - a)[:, 1:2]
        # > 0 left of the edge a -> b, i.e. inside a counter-clockwise clip polygon
        d = ex * (poly[..., 1] - a[:, 1:2]) - ey * (poly[..., 0] - a[:, 0:1])
        idx = np.arange(poly.shape[1])
        valid = idx < n[:, None]
        nxt = np.where(idx + 1 < n[:, None], idx + 1, 0)
        d_next = np.take_along_axis(d, nxt, 1)
        p_next = np.take_along_axis(poly, nxt[..., None], 1)
        inside, inside_next = d >= 0, d_next >= 0
        crossing = valid & (inside != inside_next)
        t = d / np.where(crossing, d - d_next, 1.0)
        inter = poly + t[..., None] * (p_next - poly)
        keep = valid & inside
        cand = np.stack([poly, inter], axis=2).reshape(P, -1, 2)
        ok = np.stack([keep, crossing], axis=2).reshape(P, -1)
        n = ok.sum(1)
        width = int(n.max()) if P else 0
        order = np.argsort(~ok, axis=1, kind="stable")[:, :width]
        poly = np.take_along_axis(cand, order[..., None], 1)
    return poly, n


def convex_intersection_area(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Area of the intersection of convex counter-clockwise polygons, pair by pair.

    Args:
        a: ``(P, K, 2)``; b: ``(P, C, 2)``.

    Returns:
        ``(P,)`` areas (>= 0).
    """
    poly, n = clip_convex(a, b)
    return np.maximum(polygon_area(poly, n), 0.0)
