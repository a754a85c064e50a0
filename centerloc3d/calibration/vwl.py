"""VWL calibration: one vanishing point, a known road width and a known length.

Kanhere & Birchfield, "A taxonomy and analysis of camera calibration methods
for traffic monitoring applications", IEEE T-ITS 11(2), 2010. Coordinates are
taken relative to the principal point, with no roll. With the road vanishing
point ``(u0, v0)``, ``delta`` the image width at row ``v = 0`` of a known road
width ``w``, and ``v_f``, ``v_b`` the rows of the two ends of a known length
``l`` along the road::

    k   = (v_f - v0)(v_b - v0) / (v_f - v_b)
    k_V = delta k l / (w v0)
    f^4 + [2(u0^2 + v0^2) - k_V^2] f^2 + [(u0^2 + v0^2)^2 - k_V^2 v0^2] = 0
    tilt = atan(-v0 / f),  pan = atan(-u0 cos(tilt) / f),  h = f w sin(tilt) / (|delta| cos(pan))

The formulas use only the road vanishing point, so they stay exact at pan 0
(where the perpendicular vanishing point is at infinity).

Root choice (documented rule): the quartic can have two admissible positive
roots in ``f^2``; both reproduce the three inputs exactly, so the inputs
cannot choose. Both cameras are returned, ordered by the plausibility of
their horizontal field of view: the first is the root whose field of view is
closest to 50 degrees (the middle of the 10-90 degree range of traffic
cameras). Refine with road marks (:func:`refine_with_marks`) to decide when
it matters.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry import CameraModel, road_vanishing_point_angles

TYPICAL_FOV_DEG = 50.0


def _finite_array(name: str, value, shape) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"VWL input '{name}' must be numeric, got {value!r}") from None
    if a.shape != shape:
        raise ValueError(f"VWL input '{name}' must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"VWL input '{name}' has non-finite values: {a.tolist()}")
    return a


def line_through(p, q) -> np.ndarray:
    """Homogeneous line ``(3,)`` through image points ``p`` and ``q``."""
    return np.cross(np.append(p, 1.0), np.append(q, 1.0))


def intersect_lines(l1, l2, name: str = "lane_lines") -> np.ndarray:
    """Intersection ``(2,)`` of two homogeneous lines; parallel lines raise ValueError."""
    x = np.cross(l1, l2)
    scale = np.linalg.norm(l1[:2]) * np.linalg.norm(l2[:2])
    if abs(x[2]) <= 1e-12 * scale:
        raise ValueError(f"VWL input '{name}': the two lines are parallel in the image, they give no vanishing point")
    return x[:2] / x[2]


def _row_crossing(line, v: float, name: str) -> float:
    a, b, c = line
    if abs(a) < 1e-12 * max(abs(b), 1.0):
        raise ValueError(f"VWL input '{name}': a lane line is horizontal in the image, it does not cross the principal row")
    return -(b * v + c) / a


def vwl_focal_roots(u0: float, v0: float, delta: float, k: float, length: float, width: float) -> list[float]:
    """Positive real roots ``f`` (px) of the VWL quartic (coordinates relative to the principal point)."""
    kv = delta * k * length / (width * v0)
    r2 = u0 * u0 + v0 * v0
    b = 2.0 * r2 - kv * kv
    c = r2 * r2 - kv * kv * v0 * v0
    disc = b * b - 4.0 * c
    if disc < 0:
        if disc < -1e-9 * b * b:
            return []
        disc = 0.0
    sq = math.sqrt(disc)
    # numerically stable pair of roots of x^2 + b x + c = 0
    q = -0.5 * (b + math.copysign(sq, b)) if b != 0 else -0.5 * sq
    roots = [q, c / q] if q != 0 else [0.0]
    return sorted({math.sqrt(x) for x in roots if x > 0 and math.isfinite(x)}, reverse=True)


def calibrate_vwl(lane_lines, lane_width, length_points, length, image_size,
                  vanishing_point=None, principal_point=None) -> list[CameraModel]:
    """Calibrate a camera from two road-parallel lines, a known width and a known length.

    Args:
        lane_lines: two ground lines parallel to the road, each two image
            points: ``((u1, v1), (u2, v2))`` (pixels), ``lane_width`` apart.
        lane_width: distance between the two lines (m), > 0.
        length_points: two image points on one road-parallel line, ``length`` apart.
        length: that distance (m), > 0.
        image_size: ``(width, height)`` in pixels.
        vanishing_point: road vanishing point (pixels); default: the
            intersection of the two lane lines.
        principal_point: default the image centre.

    Returns:
        The admissible cameras, the better one first (rule in the module doc).

    Raises:
        ValueError: on non-finite input, parallel lines, zero-length
            segments, a vanishing point below the principal point (the
            camera would look up), or when no admissible root exists.
    """
    lines = _finite_array("lane_lines", lane_lines, (2, 2, 2))
    pts = _finite_array("length_points", length_points, (2, 2))
    for name, val in (("lane_width", lane_width), ("length", length)):
        if not (isinstance(val, (int, float, np.floating, np.integer)) and math.isfinite(val) and val > 0):
            raise ValueError(f"VWL input '{name}' must be a finite number > 0 m, got {val!r}")
    for i, (p, q) in enumerate(lines):
        if np.allclose(p, q, atol=1e-9):
            raise ValueError(f"VWL input 'lane_lines[{i}]': its two points coincide (zero-length segment)")
    if np.allclose(pts[0], pts[1], atol=1e-9):
        raise ValueError("VWL input 'length_points': the two points coincide (zero-length segment)")
    size = tuple(int(v) for v in image_size)
    pp = np.array([size[0] / 2.0, size[1] / 2.0]) if principal_point is None else _finite_array("principal_point", principal_point, (2,))

    l1, l2 = line_through(*lines[0]), line_through(*lines[1])
    vp = intersect_lines(l1, l2) if vanishing_point is None else _finite_array("vanishing_point", vanishing_point, (2,))
    u0, v0 = vp - pp
    if v0 >= 0:
        raise ValueError(f"VWL input 'vanishing_point' {vp.tolist()} is not above the principal point {pp.tolist()}: "
                         "a camera looking down at the road sees the road vanish above the image centre")
    # width at the principal row (v = 0 relative), measured on lines through the vanishing point
    ua = _row_crossing(l1, pp[1], "lane_lines") - pp[0]
    ub = _row_crossing(l2, pp[1], "lane_lines") - pp[0]
    delta = ub - ua
    if abs(delta) < 1e-9:
        raise ValueError("VWL input 'lane_lines': the two lines cross the principal row at the same point (zero width)")
    vf, vb = pts[:, 1] - pp[1]
    if abs(vf - vb) < 1e-9:
        raise ValueError("VWL input 'length_points': both points are on the same image row, they measure no length along the road")
    if max(vf, vb) <= v0:
        raise ValueError("VWL input 'length_points': the points are above the vanishing point (beyond the horizon)")
    k = (vf - v0) * (vb - v0) / (vf - vb)
    cameras = []
    for f in vwl_focal_roots(u0, v0, delta, k, float(length), float(lane_width)):
        tilt, pan = road_vanishing_point_angles(vp, f, pp)
        h = f * lane_width * math.sin(tilt) / (abs(delta) * math.cos(pan))
        try:
            cameras.append(CameraModel(f, tilt, pan, h, size, tuple(pp)))
        except ValueError:
            continue
    if not cameras:
        raise ValueError("VWL: no admissible camera (no positive real root of the focal quartic); check the inputs")
    cameras.sort(key=lambda cam: abs(_fov_deg(cam) - TYPICAL_FOV_DEG))
    return cameras


def _fov_deg(camera: CameraModel) -> float:
    return math.degrees(2.0 * math.atan(camera.image_size[0] / (2.0 * camera.focal)))
