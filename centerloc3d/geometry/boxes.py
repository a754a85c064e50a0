"""3D vehicle boxes in the official SVLD-3D / LabelImg-3D vertex order.

A box is ``(x, y, z_centre, l, w, h, yaw)``: centre (m), length along the
heading, width, height (m), yaw (rad) about +z; yaw 0 heads along +y and a
positive yaw turns the heading counter-clockwise seen from above (+y toward -x).

Official vertex order (0-based; bottom 0-3, top 4-7 directly above), with
``a`` the length axis oriented away from the camera and ``r`` the axis to its
right (``a = +y, r = +x`` at yaw 0):

- vertex 1 is the base point: the bottom corner nearest the camera on the
  vehicle's outer side;
- ``perspective = right``: ``v1 = c + (w/2) r - (l/2) a``, ``v0 = v1 - w r``;
- ``perspective = left``:  ``v1 = c - (w/2) r - (l/2) a``, ``v0 = v1 + w r``;
- ``v2 = v1 + l a``, ``v3 = v0 + l a``, ``v4..v7 = v0..v3 + h z``.

A box and the same box turned by pi are one geometric box, so the order is
defined by the geometry (yaw is taken modulo pi for it).

Functions here are vectorised and duck-typed over NumPy / torch where noted.
"""
from __future__ import annotations

import math

import numpy as np

from ..constants import SIZE_ANCHORS
from .projection import array_module, backproject_points, project_points

PERSPECTIVES = ("left", "right")

def perspective_sign(perspective):
    """``+1`` for ``'right'``, ``-1`` for ``'left'``; arrays of strings, booleans (True = right) or signs accepted."""
    p = np.asarray(perspective)
    if p.dtype.kind in "US":
        bad = ~np.isin(p, PERSPECTIVES)
        if np.any(bad):
            raise ValueError(f"perspective must be 'left' or 'right', got {p[bad].ravel()[:3].tolist()}")
        return np.where(p == "right", 1.0, -1.0)
    if p.dtype == bool:
        return np.where(p, 1.0, -1.0)
    p = p.astype(np.float64)
    if not np.all(np.isin(p, (-1.0, 1.0))):
        raise ValueError(f"perspective signs must be +1 (right) or -1 (left), got {p.ravel()[:3].tolist()}")
    return p


def perspective_from_center(center) -> np.ndarray:
    """The perspective rule: a vehicle whose centre has world ``x >= 0`` is seen on its right side.

    Args:
        center: ``(..., 3)`` or ``(..., 2)`` world positions (m).

    Returns:
        ``(...)`` array of ``'right'`` / ``'left'``.
    """
    c = np.asarray(center, dtype=np.float64)
    return np.where(c[..., 0] >= 0, "right", "left")


def _axes(yaw, xp):
    """Length axis ``a`` and right axis ``r`` (each ``(..., 2)``) with ``a`` pointing to +y (yaw mod pi)."""
    ca, sa = xp.cos(yaw), xp.sin(yaw)
    flip = xp.where(ca < 0, -1.0 + 0 * ca, 1.0 + 0 * ca)  # heading with a -y component: same box, turned
    ax, ay = -sa * flip, ca * flip
    return (ax, ay), (ay, -ax)


def _vertices_from_base(v1x, v1y, z0, l, w, h, yaw, sign, xp):
    """``(..., 8, 3)`` vertices from the base corner ``v1`` (ground coordinates, z0 = bottom height)."""
    (ax, ay), (rx, ry) = _axes(yaw, xp)
    v0x, v0y = v1x - sign * w * rx, v1y - sign * w * ry
    xs = [v0x, v1x, v1x + l * ax, v0x + l * ax]
    ys = [v0y, v1y, v1y + l * ay, v0y + l * ay]
    bottom = xp.stack([xp.stack([x, y, z0 + 0 * x], -1) for x, y in zip(xs, ys)], -2)
    top = xp.stack([xp.stack([x, y, z0 + h + 0 * x], -1) for x, y in zip(xs, ys)], -2)
    return xp.concatenate([bottom, top], -2) if xp is np else xp.cat([bottom, top], -2)


def box_vertices(center, dims, yaw=0.0, perspective=None) -> np.ndarray:
    """The 8 vertices of boxes in the official order.

    Args:
        center: ``(3,)`` or ``(N, 3)`` box centres (m), z at half height.
        dims: ``(3,)`` or ``(N, 3)`` ``(l, w, h)`` in metres.
        yaw: scalar or ``(N,)`` yaw (rad).
        perspective: ``'left'``/``'right'`` (or ``(N,)`` of them); None applies
            :func:`perspective_from_center`.

    Returns:
        ``(8, 3)`` or ``(N, 8, 3)`` vertices (m).
    """
    c = np.asarray(center, dtype=np.float64)
    d = np.asarray(dims, dtype=np.float64)
    single = c.ndim == 1
    c, d = np.atleast_2d(c), np.atleast_2d(d)
    if c.shape[-1] != 3 or d.shape[-1] != 3:
        raise ValueError(f"box_vertices expects center (N, 3) and dims (N, 3); got {c.shape} and {d.shape}")
    if np.any(d <= 0) or not np.all(np.isfinite(d)):
        raise ValueError(f"box dimensions must be finite and > 0, got {d[~np.all(d > 0, -1)][:3].tolist()}")
    n = max(len(c), len(d))
    c, d = np.broadcast_to(c, (n, 3)), np.broadcast_to(d, (n, 3))
    yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (n,))
    sign = perspective_sign(perspective_from_center(c) if perspective is None else np.broadcast_to(perspective, (n,)))
    l, w, h = d[:, 0], d[:, 1], d[:, 2]
    (ax, ay), (rx, ry) = _axes(yaw, np)
    v1x = c[:, 0] + sign * 0.5 * w * rx - 0.5 * l * ax
    v1y = c[:, 1] + sign * 0.5 * w * ry - 0.5 * l * ay
    verts = _vertices_from_base(v1x, v1y, c[:, 2] - 0.5 * h, l, w, h, yaw, sign, np)
    return verts[0] if single else verts


def box_from_base_point(camera, base_point, dims, perspective, yaw=0.0):
    """Boxes standing on the road whose base corner (vertex 1) is seen at ``base_point``.

    The base point is back-projected to the road (z = 0) with the camera's
    matrix and the box is built from it with :func:`box_vertices`' order.
    Duck-typed: with torch tensors (``P (N, 3, 4)``, ``base_point (N, 2)``,
    ``dims (N, 3)``, ``perspective`` signs ``(N,)``) the result is
    differentiable in the base point, the dimensions and P.

    Args:
        camera: a :class:`CameraModel`, or ``P`` of shape ``(3, 4)`` / ``(N, 3, 4)``.
        base_point: ``(2,)`` or ``(N, 2)`` pixels.
        dims: ``(3,)`` or ``(N, 3)`` ``(l, w, h)`` in metres.
        perspective: ``'left'``/``'right'``, ``(N,)`` of them, or signs (+1 right).
        yaw: scalar or ``(N,)`` (rad).

    Returns:
        ``(8, 3)`` or ``(N, 8, 3)`` vertices (m).
    """
    P = getattr(camera, "P", camera)
    xp = array_module(base_point)
    if xp is np:
        P = np.asarray(P, dtype=np.float64)
        base = np.asarray(base_point, dtype=np.float64)
        single = base.ndim == 1
        base = np.atleast_2d(base)
        d = np.atleast_2d(np.asarray(dims, dtype=np.float64))
        sign = perspective_sign(np.broadcast_to(np.asarray(perspective), (len(base),)))
        yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (len(base),))
    else:
        base, d, single = base_point, dims, base_point.ndim == 1
        if single:
            base, d = base[None], d[None]
        sign = perspective if not isinstance(perspective, str) else (1.0 if perspective == "right" else -1.0)
        yaw = yaw if not isinstance(yaw, float) else base.new_full(base.shape[:1], yaw)
    if P.ndim == 3:
        ground, depth = backproject_points(P, base[:, None, :], 0.0, return_depth=True)
        ground = ground[:, 0]
    else:
        ground, depth = backproject_points(P, base, 0.0, return_depth=True)
    if xp is np and np.any(depth <= 0):
        raise ValueError("box_from_base_point: a base point is at or above the horizon")
    verts = _vertices_from_base(ground[..., 0], ground[..., 1], 0.0 * ground[..., 0], d[..., 0], d[..., 1], d[..., 2], yaw, sign, xp)
    return verts[0] if single else verts


def box_corners_bev(boxes) -> np.ndarray:
    """Ground-plane footprint of ``(N, 7)`` boxes: ``(N, 4, 2)`` corners, counter-clockwise."""
    b = np.atleast_2d(np.asarray(boxes, dtype=np.float64))
    c, s = np.cos(b[:, 6]), np.sin(b[:, 6])
    head = np.stack([-s, c], -1)
    right = np.stack([c, s], -1)
    hl, hw = 0.5 * b[:, 3:4], 0.5 * b[:, 4:5]
    ctr = b[:, None, :2]
    corners = np.stack([-hl * head + hw * right, hl * head + hw * right, hl * head - hw * right, -hl * head - hw * right], 1)
    return ctr + corners


def boxes_from_vertices(vertices) -> np.ndarray:
    """``(N, 8, 3)`` official-order vertices to ``(N, 7)`` boxes ``(x, y, z, l, w, h, yaw)``.

    Yaw is returned in ``(-pi/2, pi/2]`` (the order does not record the heading's sign).
    """
    v = np.asarray(vertices, dtype=np.float64)
    single = v.ndim == 2
    v = np.atleast_3d(v) if not single else v[None]
    center = v.mean(axis=1)
    along = v[:, 2, :2] - v[:, 1, :2]
    across = v[:, 1, :2] - v[:, 0, :2]
    l = np.linalg.norm(along, axis=-1)
    w = np.linalg.norm(across, axis=-1)
    h = v[:, 4, 2] - v[:, 0, 2]
    yaw = np.arctan2(-along[:, 0], along[:, 1])
    out = np.stack([center[:, 0], center[:, 1], center[:, 2], l, w, h, yaw], -1)
    return out[0] if single else out


def box_2d(vertices2d, image_size=None) -> np.ndarray:
    """Enclosing rectangle of projected vertices ``(..., 8, 2)`` -> ``(..., 4)`` ``(left, top, width, height)``.

    With ``image_size = (w, h)`` the rectangle is clipped to the image.
    """
    v = np.asarray(vertices2d, dtype=np.float64)
    lo, hi = v.min(axis=-2), v.max(axis=-2)
    if image_size is not None:
        lim = np.asarray(image_size, dtype=np.float64) - 1.0
        lo, hi = np.clip(lo, 0.0, lim), np.clip(hi, 0.0, lim)
    return np.concatenate([lo, hi - lo], axis=-1)


def bottom_center_2d(vertex2d: np.ndarray) -> np.ndarray:
    """``(N, 2)``: the image of the bottom face's centre of boxes with projected vertices ``vertex2d (N, 8, 2)``
    (official order: bottom 0-3 around the face), the crossing of the diagonals 0-2 and 1-3 (pixels). A face seen
    edge-on (a camera at the road's height: its diagonals on one line) gives the mean of its corners, on that line."""
    v = np.asarray(vertex2d, dtype=np.float64).reshape(-1, 8, 2)
    a, c, b, d = v[:, 0], v[:, 2], v[:, 1], v[:, 3]
    r, s = c - a, d - b
    denom = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    flat = np.abs(denom) <= 1e-9 * np.linalg.norm(r, axis=1) * np.linalg.norm(s, axis=1)
    t = ((b - a)[:, 0] * s[:, 1] - (b - a)[:, 1] * s[:, 0]) / np.where(flat, 1.0, denom)
    return np.where(flat[:, None], v[:, :4].mean(1), a + t[:, None] * r)


def projected_center(camera, vertices) -> np.ndarray:
    """The official 2D centroid (``veh_loc_2d``): the projection of the 3D box centre.

    The centre is the mean of the 8 vertices: the centre of the bottom face
    raised by half the height (z = h / 2 for a box on the road). LabelImg-3D
    writes ``veh_loc_2d`` this way and the official scripts back-project it at
    z = h / 2 to get the 3D centre; it is NOT the mean of the 8 projected
    vertices (which lies up to tens of pixels off for near, tall vehicles).
    Real labels hold it rounded to whole pixels (within about 1.2 px).

    Args:
        camera: a :class:`CameraModel`, or ``P`` of shape ``(3, 4)`` / ``(N, 3, 4)`` (one per box).
        vertices: ``(8, 3)`` or ``(..., 8, 3)`` box vertices (m).

    Returns:
        ``(2,)`` or ``(..., 2)`` pixels.
    """
    P = np.asarray(getattr(camera, "P", camera), dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    if v.shape[-2:] != (8, 3):
        raise ValueError(f"projected_center expects vertices (..., 8, 3), got {v.shape}")
    return project_points(P, v.mean(-2)[..., None, :])[..., 0, :]


def scale_boxes(P, centroid2d, center, dims, factors, anchor: str = SIZE_ANCHORS[0]):
    """Boxes standing on the road (centre at z = h / 2) scaled by ``factors``, placed by ``anchor`` (a size
    calibration, :mod:`centerloc3d.decode`). Duck-typed over NumPy / torch.

    Args:
        P: ``(..., 3, 4)`` world-to-image matrix.
        centroid2d: ``(..., N, 2)`` the image of each box's centre (px).
        center: ``(..., N, 3)`` the boxes' centres (m).
        dims: ``(..., N, 3)`` their ``(l, w, h)`` (m).
        factors: ``(..., N, 3)`` multipliers of ``(l, w, h)``.
        anchor: ``'centroid'``: the image of the centre stays, the centre is ``centroid2d`` back-projected at the
            new h / 2 (eq. 6; a box made taller moves toward the camera along that ray); ``'bottom'``: the bottom
            face's centre stays (x, y kept, z = the new h / 2).

    Returns:
        ``(center (..., N, 3), dims (..., N, 3), centroid2d (..., N, 2), depth (..., N))``: the new boxes, the image
        of their centres and its projective depth (``<= 0``: at or beyond the horizon).
    """
    xp = array_module(dims)
    dims = dims * factors
    if anchor == "centroid":
        center, depth = backproject_points(P, centroid2d, dims[..., 2] / 2.0, return_depth=True)
        return center, dims, centroid2d, depth
    if anchor not in SIZE_ANCHORS:
        raise ValueError(f"scale_boxes: anchor must be one of {', '.join(SIZE_ANCHORS)}, got {anchor!r}")
    cat = np.concatenate if xp is np else xp.cat
    center = cat([center[..., :2], dims[..., 2:] / 2.0], -1)
    centroid2d, depth = project_points(P, center, return_depth=True)
    return center, dims, centroid2d, depth


def project_box(camera, vertices) -> np.ndarray:
    """Project ``(..., 8, 3)`` vertices with a camera or matrix -> ``(..., 8, 2)`` pixels."""
    P = getattr(camera, "P", camera)
    return project_points(P, vertices)


def normalize_yaw(yaw):
    """Yaw wrapped to ``(-pi, pi]``."""
    return math.pi - np.mod(math.pi - np.asarray(yaw, dtype=np.float64), 2 * math.pi)
