"""Robust joint fit of a camera to road marks and road-parallel / road-perpendicular image lines.

Everything a BrnoCompSpeed session holds constrains the camera:

* marks ``((u1, v1), (u2, v2), metres)`` (distances of both directions):
  residual the relative length error, divided by ``sigma_mark``;
* road-parallel image lines (lane dividing lines), ``(N, 3)`` with
  ``a u + b v + c = 0``: each must pass through the road vanishing point
  (vp1); residual the sine of the angle between the line and the direction
  from its anchor (the foot of the principal point on it) to vp1, divided by
  ``sigma_parallel`` (rad);
* road-perpendicular lines (measurement lines): the same with the
  perpendicular vanishing point vp2 and ``sigma_perpendicular``;
* a known lane width (``lane_width``, m) gives the scale from the
  road-parallel lines alone: each line is back-projected at one image row
  (``lane_row``; default the mean row of the marks' ends, else 3/4 of the
  image height) and the mean spacing of neighbouring lines, (x_max - x_min)
  / (N - 1), must equal it; residual the relative width error divided by
  ``sigma_lane_width`` (one residual: a lane standard fixes the mean width,
  not each lane's, and the lines are drawn on a marking's edge or middle).

``scipy.optimize.least_squares`` with a robust loss (``soft_l1`` by default,
``f_scale`` 1 on the normalised residuals): a residual beyond its sigma
counts linearly, so one bad mark or line cannot drag the fit. The principal
point is fixed (the start's) unless ``pp_u`` / ``pp_v`` are free; the free
parameters are chosen among ``focal, tilt, pan, height, roll, pp_u, pp_v``
(log focal and log height internally), bounded (focal and height within a
factor e^1.5 of the start, roll within 0.3 rad of it, the principal point
within 300 px of it, tilt and pan inside +-(pi/2 - 0.02)). A weak prior
toward the start keeps every fit well-posed.

A free principal point is observable only in part: one plane (the road)
fixes two of focal, ``pp_u`` and ``pp_v`` (two constraints per plane view);
the fit then measures distances on the road as well as any camera can, but
the weak prior, not the data, settles the rest (and with it heights above
the road). Hence fixed by default.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ..geometry import CameraModel
from .marks import as_marks, mark_lengths, mean_mark_row

PARAMETERS = ("focal", "tilt", "pan", "height", "roll", "pp_u", "pp_v")
# prior scales (internal units: log focal, rad, rad, log height, rad, px, px); the prior weight multiplies them
_PRIOR_SIGMA = np.array([0.5, 0.2, 0.2, 0.5, 0.1, 100.0, 100.0])
_BEHIND = 10.0  # normalised residual of a mark end beyond the horizon
# bounds around the start (log focal, tilt, pan, log height, roll, pp): factor e^1.5 on focal and height,
# roll +-0.3 rad, principal point +-300 px
_LOWER = np.array([-1.5, -np.inf, -np.inf, -1.5, -0.3, -300.0, -300.0])
_UPPER = np.array([1.5, np.inf, np.inf, 1.5, 0.3, 300.0, 300.0])
_ANGLE_LIMIT = math.pi / 2 - 0.02


def line_anchors(lines, principal_point) -> np.ndarray:
    """Feet ``(N, 2)`` (px) of the principal point on image lines ``(N, 3)`` (``a u + b v + c = 0``)."""
    L = np.asarray(lines, dtype=np.float64).reshape(-1, 3)
    n = L[:, :2] / np.linalg.norm(L[:, :2], axis=1, keepdims=True)
    c = L[:, 2] / np.linalg.norm(L[:, :2], axis=1)
    p = np.asarray(principal_point, dtype=np.float64).reshape(2)
    return p[None] - (n @ p + c)[:, None] * n


def line_vp_sines(lines, anchors, vp_h) -> np.ndarray:
    """Sines ``(N,)`` of the angles between lines ``(N, 3)`` and the rays from their anchors ``(N, 2)`` to a
    homogeneous vanishing point ``vp_h (3,)`` (finite or at infinity). 0 when the line passes through it."""
    L = np.asarray(lines, dtype=np.float64).reshape(-1, 3)
    L = L / np.linalg.norm(L[:, :2], axis=1, keepdims=True)
    vp_h = np.asarray(vp_h, dtype=np.float64).reshape(3)
    d = vp_h[None, :2] - np.asarray(anchors, dtype=np.float64) * vp_h[2]
    return (L @ vp_h) / np.maximum(np.linalg.norm(d, axis=1), 1e-300)


def lane_positions(camera: CameraModel, lines, row: float) -> np.ndarray:
    """Lateral road coordinates ``(N,)`` (m, world x) where image lines ``(N, 3)`` cross image row ``row`` (px).

    NaN for a line that is horizontal in the image or crosses the row above the horizon.
    """
    L = np.asarray(lines, dtype=np.float64).reshape(-1, 3)
    a, b, c = L[:, 0], L[:, 1], L[:, 2]
    steep = np.abs(a) > 1e-9 * np.linalg.norm(L[:, :2], axis=1)
    u = np.where(steep, -(b * row + c) / np.where(steep, a, 1.0), np.nan)
    uv = np.stack([u, np.full_like(u, row)], axis=1)
    ground = np.full(len(L), np.nan)
    ok = np.isfinite(u)
    if ok.any():
        xyz, front = camera.backproject(uv[ok], return_mask=True)
        ground[np.flatnonzero(ok)[front]] = xyz[front, 0]
    return ground


def mean_lane_width(camera: CameraModel, lines, row: float) -> float:
    """Mean spacing (m) of neighbouring road-parallel lines at image row ``row``: (x_max - x_min) / (N - 1)."""
    x = lane_positions(camera, lines, row)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return math.nan
    return float((x.max() - x.min()) / (x.size - 1))


def _camera(x: np.ndarray, start: CameraModel) -> CameraModel:
    return CameraModel(math.exp(x[0]), x[1], x[2], math.exp(x[3]), start.image_size, (x[5], x[6]), x[4])


def _x0(start: CameraModel) -> np.ndarray:
    u, v = start.principal_point
    return np.array([math.log(start.focal), start.tilt, start.pan, math.log(start.height), start.roll, u, v])


def fit_camera(start: CameraModel, marks=(), *, parallel_lines=None, perpendicular_lines=None,
               free=("focal", "tilt", "pan", "height"), sigma_mark: float = 0.02, sigma_parallel: float = 0.003,
               sigma_perpendicular: float = 0.03, lane_width: float | None = None, sigma_lane_width: float = 0.05,
               lane_row: float | None = None, loss: str = "soft_l1", prior_weight: float = 1e-4) -> CameraModel:
    """Fit the ``free`` parameters of ``start`` to marks and lines (module doc); the others are kept.

    Args:
        start: paper-form starting camera (its principal point and the non-free parameters are kept).
        marks: ``[((u1, v1), (u2, v2), metres)]`` (may be empty when lines are given).
        parallel_lines: ``(N, 3)`` road-parallel lines or None.
        perpendicular_lines: ``(M, 3)`` road-perpendicular lines or None.
        free: names out of :data:`PARAMETERS`.
        sigma_mark: relative length error that costs one unit (dimensionless).
        sigma_parallel, sigma_perpendicular: line misalignment (rad, as a sine) that costs one unit.
        lane_width: known mean lane width (m) between neighbouring ``parallel_lines`` (two or more), or None.
        sigma_lane_width: relative lane-width error that costs one unit.
        lane_row: image row (px) the lane width is measured at (default: module doc).
        loss: ``least_squares`` loss (``linear``, ``soft_l1``, ``huber``, ``cauchy``...).
        prior_weight: weight of the pull toward ``start``.

    Returns:
        The fitted :class:`CameraModel` (``start`` itself when nothing is free).
    """
    if not start.has_parameters:
        raise ValueError("fit_camera needs a paper-form camera (focal, tilt, pan, height)")
    unknown = sorted(set(free) - set(PARAMETERS))
    if unknown:
        raise ValueError(f"fit_camera: unknown free parameter(s) {unknown} (known: {', '.join(PARAMETERS)})")
    mask = np.array([p in free for p in PARAMETERS])
    if not mask.any():
        return start
    marks = list(marks)
    ends, lengths = as_marks(marks) if marks else (np.zeros((0, 2, 2)), np.zeros(0))
    groups = []
    for lines, sigma, direction in ((parallel_lines, sigma_parallel, (0.0, 1.0, 0.0)),
                                    (perpendicular_lines, sigma_perpendicular, (1.0, 0.0, 0.0))):
        if lines is not None and len(lines):
            L = np.asarray(lines, dtype=np.float64).reshape(-1, 3)
            groups.append((L, line_anchors(L, start.principal_point), sigma, np.asarray(direction)))
    if lengths.size == 0 and not groups:
        raise ValueError("fit_camera needs marks or lines")
    if lane_width is not None:
        if not (math.isfinite(lane_width) and lane_width > 0 and sigma_lane_width > 0):
            raise ValueError(f"fit_camera: lane_width and sigma_lane_width must be > 0, got {lane_width!r}, "
                             f"{sigma_lane_width!r}")
        if parallel_lines is None or len(parallel_lines) < 2:
            raise ValueError("fit_camera: a lane width needs two or more road-parallel lines")
        if lane_row is None:
            lane_row = mean_mark_row(marks) if marks else 0.75 * start.image_size[1]
    x0 = _x0(start)
    pp_free = bool(mask[5] or mask[6])
    sig = _PRIOR_SIGMA[mask]
    n_res = lengths.size + sum(len(g[0]) for g in groups) + (lane_width is not None)

    def residuals(xf):
        x = x0.copy()
        x[mask] = xf
        prior = math.sqrt(prior_weight) * (xf - x0[mask]) / sig
        try:
            cam = _camera(x, start)
        except ValueError:
            return np.concatenate([np.full(n_res, _BEHIND), prior])
        parts = []
        if lengths.size:
            rel = (mark_lengths(cam, ends) - lengths) / lengths / sigma_mark
            parts.append(np.where(np.isfinite(rel), rel, _BEHIND))
        M = cam.P[:, :3]
        for L, anchors, sigma, direction in groups:
            if pp_free:  # the anchors follow the principal point
                anchors = line_anchors(L, cam.principal_point)
            parts.append(line_vp_sines(L, anchors, M @ direction) / sigma)
        if lane_width is not None:
            w = mean_lane_width(cam, parallel_lines, lane_row)
            parts.append([(w - lane_width) / lane_width / sigma_lane_width if math.isfinite(w) else _BEHIND])
        return np.concatenate(parts + [prior])

    lo, hi = x0 + _LOWER, x0 + _UPPER
    lo[1:3], hi[1:3] = -_ANGLE_LIMIT, _ANGLE_LIMIT  # tilt and pan stay inside (-pi/2, pi/2)
    x0c = np.clip(x0, lo + 1e-9, hi - 1e-9)
    sol = least_squares(residuals, x0c[mask], method="trf", loss=loss, f_scale=1.0, x_scale=sig,
                        bounds=(lo[mask], hi[mask]), max_nfev=200 * int(mask.sum()))
    x = x0.copy()
    x[mask] = sol.x
    try:
        return _camera(x, start)
    except ValueError:  # pragma: no cover - the bounds keep the camera valid
        return start


def scale_to_marks(camera: CameraModel, marks) -> CameraModel:
    """``camera`` with the height that minimises ``sum_i ((s m_i) / L_i - 1)^2`` over the height factor ``s``.

    Lengths on the road scale with the height; the least-squares factor is
    ``sum(r) / sum(r^2)`` with ``r_i`` measured / known at the current height.
    """
    ends, lengths = as_marks(marks)
    r = mark_lengths(camera, ends) / lengths
    r = r[np.isfinite(r) & (r > 0)]
    if r.size == 0:
        raise ValueError("scale_to_marks: no mark is in front of the camera")
    return camera.replace(height=camera.height * float(np.sum(r) / np.sum(r * r)))
