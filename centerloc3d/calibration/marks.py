"""Refining a calibration with road marks of known length (least squares).

A mark is a ground segment of known length: ``((u1, v1), (u2, v2), metres)``
(a lane dash, a lane width, a surveyed distance). The residual of a mark is
its relative length error ``(measured - known) / known``, measured by
back-projecting both ends to the road.

Over-fitting guard: few marks cannot pin down five parameters. The function
fits nested parameter sets (height only; focal and height with the road
vanishing point kept; every parameter) plus "keep the start", and takes the
one with the lowest leave-one-out error on the marks themselves. With fewer
than 3 marks it frees the height only. A mild prior toward the starting
camera keeps each fit well-posed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..geometry import CameraModel, backproject_points

# prior scales: how far the refined camera may move before the prior costs as much as a 100 % mark error
_PRIOR_SIGMA = {"log_focal": 0.5, "tilt": 0.2, "pan": 0.2, "log_height": 0.5, "roll": 0.1}
_BEHIND = 10.0  # residual for a mark end beyond the horizon


def mean_mark_row(marks) -> float:
    """The mean image row (px) of the marks' end points: where a lane width is measured (``fit_camera``)."""
    ends, _ = as_marks(marks)
    if len(ends) == 0:
        raise ValueError("mean_mark_row: no mark")
    return float(ends[..., 1].mean())


def as_marks(marks) -> tuple[np.ndarray, np.ndarray]:
    """Validate marks -> ``(N, 2, 2)`` end points (px) and ``(N,)`` lengths (m)."""
    ends, lengths = [], []
    for i, mark in enumerate(marks):
        try:
            p, q, metres = mark
            p, q = np.asarray(p, dtype=np.float64).reshape(2), np.asarray(q, dtype=np.float64).reshape(2)
            metres = float(metres)
        except (TypeError, ValueError):
            raise ValueError(f"mark {i} must be ((u1, v1), (u2, v2), metres), got {mark!r}") from None
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and math.isfinite(metres)):
            raise ValueError(f"mark {i} has non-finite values: {mark!r}")
        if metres <= 0:
            raise ValueError(f"mark {i}: its length must be > 0 m, got {metres}")
        if np.allclose(p, q, atol=1e-9):
            raise ValueError(f"mark {i}: its two end points coincide (zero-length segment)")
        ends.append((p, q))
        lengths.append(metres)
    if not ends:
        raise ValueError("refine_with_marks needs at least one mark")
    return np.asarray(ends), np.asarray(lengths)


def mark_lengths(camera_or_P, ends: np.ndarray) -> np.ndarray:
    """Measured ground lengths ``(N,)`` (m) of mark end points ``(N, 2, 2)``; NaN where an end is beyond the horizon."""
    P = getattr(camera_or_P, "P", camera_or_P)
    with np.errstate(divide="ignore", invalid="ignore"):
        world, depth = backproject_points(P, ends.reshape(-1, 2), 0.0, return_depth=True)
    world = world.reshape(-1, 2, 3)
    ok = (depth.reshape(-1, 2) * np.sign(np.linalg.det(P[:, :3])) > 0).all(-1)
    lengths = np.linalg.norm(world[:, 0] - world[:, 1], axis=-1)
    return np.where(ok, lengths, np.nan)


def mark_errors(camera, marks) -> np.ndarray:
    """Signed relative length errors ``(N,)`` of ``camera`` on ``marks`` (NaN beyond the horizon)."""
    ends, lengths = as_marks(marks)
    return (mark_lengths(camera, ends) - lengths) / lengths


@dataclass(frozen=True)
class _Parametrisation:
    """Which parameters move; the others stay at the start (or follow the vanishing point)."""

    name: str
    free: tuple[str, ...]
    keep_vanishing_point: bool


def _camera_from(q: dict, start: CameraModel, keep_vp: bool) -> CameraModel:
    f, height, roll = math.exp(q["log_focal"]), math.exp(q["log_height"]), q["roll"]
    if keep_vp:
        return CameraModel.from_road_vanishing_point(start.vanishing_point(), f, height, start.image_size,
                                                     start.principal_point, roll)
    return start.replace(focal=f, tilt=q["tilt"], pan=q["pan"], height=height, roll=roll)


def _fit(start: CameraModel, ends, lengths, param: _Parametrisation, prior_weight: float) -> CameraModel:
    q0 = {"log_focal": math.log(start.focal), "tilt": start.tilt, "pan": start.pan,
          "log_height": math.log(start.height), "roll": start.roll}
    if not param.free:
        return start
    sig = np.array([_PRIOR_SIGMA[k] for k in param.free])
    x0 = np.array([q0[k] for k in param.free])

    def residuals(x):
        q = dict(q0, **dict(zip(param.free, x)))
        try:
            cam = _camera_from(q, start, param.keep_vanishing_point)
        except ValueError:
            return np.full(len(lengths) + len(x), _BEHIND)
        rel = (mark_lengths(cam, ends) - lengths) / lengths
        rel = np.where(np.isfinite(rel), rel, _BEHIND)
        return np.concatenate([rel, math.sqrt(prior_weight) * (x - x0) / sig])

    sol = least_squares(residuals, x0, method="trf", x_scale=sig, max_nfev=200 * len(x0))
    q = dict(q0, **dict(zip(param.free, sol.x)))
    return _camera_from(q, start, param.keep_vanishing_point)


def _candidates(n_marks: int, keep_vanishing_point: bool, fit_roll: bool) -> list[_Parametrisation]:
    roll = ("roll",) if fit_roll else ()
    cands = [_Parametrisation("start", (), False), _Parametrisation("height", ("log_height",), False)]
    if n_marks >= 3:
        cands.append(_Parametrisation("focal+height (vanishing point kept)", ("log_focal", "log_height") + roll, True))
        if not keep_vanishing_point and n_marks >= 5:
            cands.append(_Parametrisation("all", ("log_focal", "tilt", "pan", "log_height") + roll, False))
    return cands


def refine_with_marks(camera: CameraModel, marks, *, keep_vanishing_point: bool = False, fit_roll: bool = False,
                      prior_weight: float = 1e-4, return_report: bool = False):
    """Refine a paper-form camera so that road marks measure their known lengths.

    Args:
        camera: starting camera (VWL, an automatic calibration, ...).
        marks: ``[((u1, v1), (u2, v2), metres), ...]`` ground segments.
        keep_vanishing_point: never move the road vanishing point.
        fit_roll: also fit the roll about the optical axis.
        prior_weight: weight of the pull toward the starting camera.
        return_report: also return ``{"model": name, "cv_error": {...}}``.

    Returns:
        ``(camera, residuals)`` with ``residuals (N,)`` the signed relative
        length errors of the refined camera on the marks (and the report).
    """
    if not camera.has_parameters:
        raise ValueError("refine_with_marks needs a paper-form camera (focal, tilt, pan, height)")
    ends, lengths = as_marks(marks)
    n = len(lengths)
    cands = _candidates(n, keep_vanishing_point, fit_roll)
    cv = {}
    if len(cands) > 1 and n >= 3:
        for param in cands:
            errs = []
            for i in range(n):
                keep = np.arange(n) != i
                cam = _fit(camera, ends[keep], lengths[keep], param, prior_weight)
                e = (mark_lengths(cam, ends[i:i + 1]) - lengths[i:i + 1]) / lengths[i:i + 1]
                errs.append(abs(e[0]) if np.isfinite(e[0]) else _BEHIND)
            cv[param.name] = float(np.mean(errs))
        best = min(cands, key=lambda p: (cv[p.name], len(p.free)))
    else:
        best = cands[-1]
    refined = _fit(camera, ends, lengths, best, prior_weight)
    residuals = (mark_lengths(refined, ends) - lengths) / lengths
    if return_report:
        return refined, residuals, {"model": best.name, "cv_error": cv}
    return refined, residuals
