"""KITTI / Rope3D boxes (camera coordinates) <-> the project's boxes (road-plane world frame).

A KITTI box: dimensions ``(h, w, l)`` (m), ``location`` = bottom centre in
camera coordinates (m), ``rotation_y`` (rad) about camera +y (down); its
heading (the length axis) is ``(cos ry, 0, -sin ry)``. Rope3D builds the same
box and then turns it by :func:`~centerloc3d.geometry.road_frame.ground_alignment`
(camera -y onto the ground normal ``up``) about the bottom centre, so that it
stands on the ground: heading ``G (cos ry, 0, -sin ry)``, up axis ``up``. With
``up = (0, -1, 0)`` (plain KITTI) ``G`` is the identity.

A project box: centre ``(x, y, z)`` (z at half height), ``(l, w, h)``, yaw
(rad) with heading ``(-sin yaw, cos yaw, 0)`` (centerloc3d.geometry.boxes).
"""
from __future__ import annotations

import numpy as np

from .road_frame import RoadFrame, ground_alignment


def kitti_to_world(frame: RoadFrame, location, dims_hwl, rotation_y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World boxes of KITTI / Rope3D boxes standing on ``frame``'s plane (tilted by its ground alignment).

    Args:
        frame: the road frame (its ``up`` fixes the ground alignment).
        location: ``(N, 3)`` bottom centres, camera coordinates (m).
        dims_hwl: ``(N, 3)`` KITTI ``h, w, l`` (m).
        rotation_y: ``(N,)`` (rad).

    Returns:
        ``centre (N, 3)`` (m, z at half height), ``dims (N, 3)`` ``l, w, h`` (m), ``yaw (N,)`` in ``(-pi, pi]``.
    """
    loc = np.atleast_2d(np.asarray(location, dtype=np.float64))
    hwl = np.atleast_2d(np.asarray(dims_hwl, dtype=np.float64))
    ry = np.atleast_1d(np.asarray(rotation_y, dtype=np.float64))
    G = ground_alignment(frame.up)
    heading_cam = np.stack([np.cos(ry), np.zeros_like(ry), -np.sin(ry)], -1) @ G.T
    heading = frame.directions_to_world(heading_cam)
    yaw = np.arctan2(-heading[:, 0], heading[:, 1])
    bottom = frame.to_world(loc)
    centre = bottom + np.stack([np.zeros_like(ry), np.zeros_like(ry), 0.5 * hwl[:, 0]], -1)
    return centre, hwl[:, [2, 1, 0]], yaw


def world_to_kitti(frame: RoadFrame, centre, dims_lwh, yaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`kitti_to_world`: ``location (N, 3)``, ``dims_hwl (N, 3)``, ``rotation_y (N,)`` in ``(-pi, pi]``.

    The world boxes are upright (the project's boxes always are); their
    bottom centre is ``centre - (0, 0, h / 2)``.
    """
    c = np.atleast_2d(np.asarray(centre, dtype=np.float64))
    lwh = np.atleast_2d(np.asarray(dims_lwh, dtype=np.float64))
    yaw = np.atleast_1d(np.asarray(yaw, dtype=np.float64))
    G = ground_alignment(frame.up)
    heading = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)
    local = frame.directions_to_camera(heading) @ G  # G^T applied: back in the untilted KITTI box frame
    ry = np.arctan2(-local[:, 2], local[:, 0])
    bottom = c - np.stack([np.zeros_like(yaw), np.zeros_like(yaw), 0.5 * lwh[:, 2]], -1)
    return frame.to_camera(bottom), lwh[:, [2, 1, 0]], ry


def observation_angle(location, rotation_y) -> np.ndarray:
    """KITTI's ``alpha`` (rad, ``[-pi, pi)``): ``rotation_y - atan2(x, z)`` of the bottom centre ``(N, 3)``."""
    loc = np.atleast_2d(np.asarray(location, dtype=np.float64))
    a = np.asarray(rotation_y, dtype=np.float64) - np.arctan2(loc[:, 0], loc[:, 2])
    return np.mod(a + np.pi, 2 * np.pi) - np.pi


def kitti_corners(location, dims_hwl, rotation_y, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """``(N, 8, 3)`` corners (camera coordinates, m) of KITTI boxes, tilted onto the ground normal ``up`` (Rope3D).

    Built independently of the world frame: the KITTI object frame (x along
    the length, y down from the bottom face, z across), turned by
    ``rotation_y`` about +y, then by the ground alignment, then moved to
    ``location``. The corner order is KITTI's, not the official one.
    """
    loc = np.atleast_2d(np.asarray(location, dtype=np.float64))
    hwl = np.atleast_2d(np.asarray(dims_hwl, dtype=np.float64))
    ry = np.atleast_1d(np.asarray(rotation_y, dtype=np.float64))
    h, w, l = hwl[:, 0:1], hwl[:, 1:2], hwl[:, 2:3]
    sx = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * 0.5
    sy = np.array([0, 0, 0, 0, -1, -1, -1, -1])
    sz = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * 0.5
    obj = np.stack([l * sx, h * sy, w * sz], -1)  # (N, 8, 3)
    c, s = np.cos(ry), np.sin(ry)
    Ry = np.zeros((len(ry), 3, 3))
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 1, 1], Ry[:, 2, 0], Ry[:, 2, 2] = c, s, 1.0, -s, c
    G = ground_alignment(up)
    return np.einsum("ij,njk,nmk->nmi", G, Ry, obj) + loc[:, None, :]
