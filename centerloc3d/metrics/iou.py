"""Intersection over union of 3D boxes (exact for any yaw), their ground footprints and 2D rectangles.

3D boxes are ``(x, y, z_centre, l, w, h, yaw)`` in metres and radians
(docs/architecture.md "One box"): ``l`` along the heading, yaw 0 heads along +y, a
positive yaw turns the heading counter-clockwise seen from above (from +y
toward -x): heading = ``(-sin yaw, cos yaw)``. Footprints come from
:func:`centerloc3d.geometry.box_corners_bev` (same convention, corners
counter-clockwise); their intersection is found by Sutherland-Hodgman
clipping (:mod:`.polygon`), vectorised over box pairs.

Sizes must be >= 0; a pair whose union is empty (two zero-size boxes) has IoU 0.
"""
from __future__ import annotations

import numpy as np

from ..geometry import box_corners_bev
from ._checks import as_rows, check_nonnegative
from .polygon import convex_intersection_area

PAIR_CHUNK = 8192  # pairs clipped at once (bounds memory: ~PAIR_CHUNK * 16 * 2 floats per step)


def _boxes3d(boxes, name: str) -> np.ndarray:
    b = as_rows(boxes, 7, name)
    check_nonnegative(b, [3, 4, 5], name)
    return b


def bev_intersection(boxes_a, boxes_b, candidates=None) -> np.ndarray:
    """Area of overlap of the ground footprints of every pair of boxes.

    Only pairs whose circumscribed circles meet (and, if given, that
    ``candidates`` selects) are clipped; the others are 0.

    Args:
        boxes_a: ``(N, 7)`` boxes; boxes_b: ``(M, 7)`` boxes.
        candidates: optional ``(N, M)`` bool mask of pairs worth clipping.

    Returns:
        ``(N, M)`` areas (m^2).
    """
    a, b = _boxes3d(boxes_a, "boxes_a"), _boxes3d(boxes_b, "boxes_b")
    out = np.zeros((len(a), len(b)))
    if len(a) == 0 or len(b) == 0:
        return out
    ra = 0.5 * np.hypot(a[:, 3], a[:, 4])
    rb = 0.5 * np.hypot(b[:, 3], b[:, 4])
    dist = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    mask = dist <= ra[:, None] + rb[None, :]
    if candidates is not None:
        mask &= candidates
    ia, ib = np.nonzero(mask)
    if len(ia) == 0:
        return out
    ca, cb = box_corners_bev(a), box_corners_bev(b)
    areas = np.empty(len(ia))
    for s in range(0, len(ia), PAIR_CHUNK):
        sl = slice(s, s + PAIR_CHUNK)
        areas[sl] = convex_intersection_area(ca[ia[sl]], cb[ib[sl]])
    out[ia, ib] = areas
    return out


def _ratio(inter: np.ndarray, union: np.ndarray) -> np.ndarray:
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def iou_bev(boxes_a, boxes_b) -> np.ndarray:
    """IoU of the ground footprints (bird's-eye view) of 3D boxes.

    Args:
        boxes_a: ``(N, 7)``; boxes_b: ``(M, 7)`` as ``(x, y, z, l, w, h, yaw)``.

    Returns:
        ``(N, M)`` IoU in [0, 1].
    """
    a, b = _boxes3d(boxes_a, "boxes_a"), _boxes3d(boxes_b, "boxes_b")
    inter = bev_intersection(a, b)
    area_a, area_b = a[:, 3] * a[:, 4], b[:, 3] * b[:, 4]
    return np.clip(_ratio(inter, area_a[:, None] + area_b[None, :] - inter), 0.0, 1.0)


def iou3d(boxes_a, boxes_b) -> np.ndarray:
    """3D IoU of yawed boxes: footprint overlap times vertical overlap over the union volume.

    Exact for any yaws (boxes stand upright: yaw is their only rotation).

    Args:
        boxes_a: ``(N, 7)``; boxes_b: ``(M, 7)`` as ``(x, y, z_centre, l, w, h, yaw)`` (m, rad).

    Returns:
        ``(N, M)`` IoU in [0, 1].
    """
    a, b = _boxes3d(boxes_a, "boxes_a"), _boxes3d(boxes_b, "boxes_b")
    top = np.minimum(a[:, None, 2] + 0.5 * a[:, None, 5], b[None, :, 2] + 0.5 * b[None, :, 5])
    bottom = np.maximum(a[:, None, 2] - 0.5 * a[:, None, 5], b[None, :, 2] - 0.5 * b[None, :, 5])
    dz = np.maximum(top - bottom, 0.0)
    inter = bev_intersection(a, b, candidates=dz > 0) * dz
    vol_a, vol_b = np.prod(a[:, 3:6], axis=1), np.prod(b[:, 3:6], axis=1)
    return np.clip(_ratio(inter, vol_a[:, None] + vol_b[None, :] - inter), 0.0, 1.0)


def iou2d(boxes_a, boxes_b) -> np.ndarray:
    """IoU of axis-aligned image rectangles ``(left, top, width, height)`` (the SVLD-3D ``bbox2d`` form).

    Continuous coordinates: a rectangle covers ``[left, left + width] x [top, top + height]``
    (no VOC ``+1`` pixel).

    Args:
        boxes_a: ``(N, 4)``; boxes_b: ``(M, 4)`` in pixels, width and height >= 0.

    Returns:
        ``(N, M)`` IoU in [0, 1].
    """
    a, b = as_rows(boxes_a, 4, "boxes_a"), as_rows(boxes_b, 4, "boxes_b")
    check_nonnegative(a, [2, 3], "boxes_a")
    check_nonnegative(b, [2, 3], "boxes_b")
    iw = np.minimum(a[:, None, 0] + a[:, None, 2], b[None, :, 0] + b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 1] + a[:, None, 3], b[None, :, 1] + b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.maximum(iw, 0.0) * np.maximum(ih, 0.0)
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None, :] - inter
    return np.clip(_ratio(inter, union), 0.0, 1.0)
