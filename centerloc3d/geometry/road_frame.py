"""The road-plane world frame of a camera given in camera coordinates (KITTI / Rope3D), and back.

Camera coordinates (KITTI): x right, y down, z forward (m); a pixel is
``P2 (x, y, z, 1)``. A ground plane is ``a x + b y + c z + d = 0`` in those
coordinates (Rope3D's ``denorm``).

The world frame is the project's (docs/architecture.md, "One camera model"):
z up (the plane's normal on the camera's side), y along the camera's viewing
direction (camera +z) projected onto the road, x = y cross z (to the right),
origin at the foot of the camera's projection centre on the plane, so the
centre is at ``(0, 0, h)``. A camera point is ``X_cam = R X_world + origin``
with ``R = [e_x e_y e_z]`` (the world axes, as columns, in camera
coordinates), and the world-to-image matrix is ``P = P2 [[R, origin], [0, 1]]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: cosine above which the viewing direction counts as along the plane normal (no road direction)
_STRAIGHT_DOWN_COS = 1.0 - 1e-9


@dataclass(frozen=True)
class RoadFrame:
    """World frame of a camera: ``X_cam = R @ X_world + origin`` (m).

    Attributes:
        R: ``(3, 3)`` rotation, columns = world x, y, z axes in camera coordinates.
        origin: ``(3,)`` world origin in camera coordinates (m).
        height: height of the projection centre above the plane (m, > 0).
    """

    R: np.ndarray
    origin: np.ndarray
    height: float

    @property
    def up(self) -> np.ndarray:
        """``(3,)`` unit road normal toward the camera, in camera coordinates."""
        return self.R[:, 2]

    def to_world(self, points) -> np.ndarray:
        """Camera points ``(..., 3)`` (m) -> world points ``(..., 3)`` (m)."""
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.R

    def to_camera(self, points) -> np.ndarray:
        """World points ``(..., 3)`` (m) -> camera points ``(..., 3)`` (m)."""
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.origin

    def directions_to_world(self, vectors) -> np.ndarray:
        """Camera directions ``(..., 3)`` -> world directions (rotation only)."""
        return np.asarray(vectors, dtype=np.float64) @ self.R

    def directions_to_camera(self, vectors) -> np.ndarray:
        """World directions ``(..., 3)`` -> camera directions (rotation only)."""
        return np.asarray(vectors, dtype=np.float64) @ self.R.T

    def world_matrix(self, P_cam) -> np.ndarray:
        """``(3, 4)`` world-to-image matrix from the ``(3, 4)`` camera-to-image matrix ``P_cam``."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R, self.origin
        return np.asarray(P_cam, dtype=np.float64) @ T

    def plane(self) -> np.ndarray:
        """The road plane ``(a, b, c, d)`` in camera coordinates, unit normal toward the camera (``d`` = its distance)."""
        return np.append(self.up, -float(self.up @ self.origin))


def projection_centre(P_cam) -> np.ndarray:
    """``(3,)`` projection centre of a ``(3, 4)`` matrix (its null vector; for KITTI's P2, ``-M^-1 p4``)."""
    P = np.asarray(P_cam, dtype=np.float64)
    return -np.linalg.solve(P[:, :3], P[:, 3])


def distance_from_foot(P_cam, xy) -> np.ndarray:
    """Ground distance (m) of world points ``xy (..., 2)`` (or more columns, x and y first) from the foot of the
    projection centre of the ``(3, 4)`` matrix ``P_cam`` (world-to-image): ``hypot(x - cx, y - cy)``, shape ``(...)``.

    In the paper's road frame the camera stands over the origin, so this is ``hypot(x, y)``; measured from the
    matrix, it holds for any calibration's world frame.
    """
    foot = projection_centre(P_cam)[:2]
    xy = np.asarray(xy, dtype=np.float64)
    return np.hypot(xy[..., 0] - foot[0], xy[..., 1] - foot[1])


def oriented_plane(plane, point) -> tuple[np.ndarray, float]:
    """``(n, d)`` of ``plane = (a, b, c, d)`` scaled to a unit normal ``n`` pointing to ``point``'s side.

    ``d' = n . point + d`` after scaling is then the (positive) distance of
    ``point`` from the plane. Raises ValueError for a zero normal, a
    non-finite plane or a point on the plane.
    """
    p = np.asarray(plane, dtype=np.float64).reshape(-1)
    if p.shape != (4,) or not np.all(np.isfinite(p)):
        raise ValueError(f"a ground plane is 4 finite numbers a b c d, got {p.tolist()}")
    norm = float(np.linalg.norm(p[:3]))
    if norm == 0.0:
        raise ValueError(f"ground plane {p.tolist()} has a zero normal")
    n, d = p[:3] / norm, p[3] / norm
    side = float(n @ np.asarray(point, dtype=np.float64) + d)
    if side == 0.0:
        raise ValueError(f"ground plane {p.tolist()} passes through the camera")
    return (n, d) if side > 0 else (-n, -d)


def road_frame(plane, P_cam) -> RoadFrame:
    """The road-plane world frame (module docstring) of the camera ``P_cam`` ``(3, 4)`` over ``plane`` ``(4,)``.

    Raises ValueError when the camera looks along the plane's normal (no road
    direction), or looks up from under its own horizon (the road normal and
    the image's up direction, camera -y, point to opposite sides).
    """
    centre = projection_centre(P_cam)
    up, d = oriented_plane(plane, centre)
    height = float(up @ centre + d)
    if up[1] >= 0:
        raise ValueError(f"ground plane {np.asarray(plane).tolist()}: its upward normal {up.round(4).tolist()} points "
                         "down the image (camera +y); the camera would be upside down")
    view = np.array([0.0, 0.0, 1.0])
    if abs(float(up @ view)) > _STRAIGHT_DOWN_COS:
        raise ValueError("the camera looks along the ground plane's normal: no road direction to align y with")
    ey = view - (up @ view) * up
    ey /= np.linalg.norm(ey)
    ex = np.cross(ey, up)
    R = np.stack([ex, ey, up], axis=1)
    R.setflags(write=False)
    origin = centre - height * up
    origin.setflags(write=False)
    return RoadFrame(R=R, origin=origin, height=height)


def ground_alignment(up) -> np.ndarray:
    """Rope3D's box tilt: the ``(3, 3)`` smallest rotation taking camera ``-y`` = ``(0, -1, 0)`` onto ``up``.

    A Rope3D / KITTI box is built upright along camera ``-y`` and turned by
    this rotation, so that it stands on the ground plane; for ``up = (0, -1, 0)``
    (plain KITTI) it is the identity. Rodrigues' formula about ``(0, -1, 0) x up``.
    """
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    o = np.array([0.0, -1.0, 0.0])
    axis = np.cross(o, u)
    s, c = float(np.linalg.norm(axis)), float(o @ u)
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        raise ValueError("ground plane normal is camera +y: the camera is upside down")
    k = axis / s
    Kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * Kx + (1.0 - c) * (Kx @ Kx)


def decompose_camera(P) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K, R, t)`` with ``P ∝ K [R | t]``: intrinsics (``K[2, 2] = 1``, positive diagonal), rotation (det +1), translation.

    Camera coordinates ``X_cam = R X_world + t`` are KITTI's (x right, y down,
    z forward: visible points have ``z > 0``) whatever the scale and sign of ``P``.
    """
    from scipy.linalg import rq

    P = np.asarray(P, dtype=np.float64)
    K, R = rq(P[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    if np.linalg.det(R) < 0:
        K, R = -K, -R
    scale = K[2, 2]
    K = K / scale
    t = np.linalg.solve(K, P[:, 3] / scale)
    return K, R, t
