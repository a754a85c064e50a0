"""Calibrating a BrnoCompSpeed session from its measured distances, with held-out marks.

The session's ``distanceMeasurement`` entries are road marks of known length
(lane dashes toward the first vanishing point, lane widths across). They are
split deterministically into a fit part and a held-out part
(:func:`split_marks`); :func:`refine_with_marks` refines the starting camera on
the fit part; the result is kept only if its mean relative error on the
held-out marks is not worse than the starting camera's (otherwise the start
is kept, and the report says so). The output camera is therefore never worse
on held-out marks than the start.

Starting cameras: an automatic calibration (a system result's vp1, vp2, pp,
scale), or only the road vanishing point ``vp1`` (:func:`start_from_vp1`).

Road vanishing point from the lane lines: a session's ``laneDivLines`` are
road-parallel lines annotated by hand; their least-squares intersection
(:func:`lines_intersection`) is a better road vanishing point than an
automatic one (on session0_left it is 4 px from the 'optimal' calibration's
vp1, at 1330 px from the principal point). When it is given
(``road_vp``), the start is first turned to that vanishing point
(:func:`with_vanishing_point`, focal, roll and height kept) and refined with
the vanishing point kept (focal and height, plus roll with ``fit_roll``):
seven marks pin two or three parameters far better than five. Measured on
session0_left with ``scripts/calib_perturbation_sweep.py`` (12 perturbed
automatic starts: vp1 moved 15-45 px, vp2 up to 1500 px, scale set for a
10-12 % error; x 3 splits in halves, 36 runs): held-out mean relative error
1.68 % on average, 2.56 % worst with the lane lines; 2.03 % and 3.43 % without
(``--no-lane-vp``; the 'optimal' calibration: 1.04-1.21 % on the same
held-out halves).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import CameraModel, road_vanishing_point_angles
from .marks import mark_errors, refine_with_marks
from .vwl import calibrate_vwl

# horizontal fields of view scanned by start_from_vp1 when VWL gives nothing (deg)
_FOV_SCAN_DEG = np.linspace(8.0, 100.0, 93)


def split_marks(to_vp1, fit_fraction: float = 0.5, seed: int = 0) -> tuple[list[int], list[int]]:
    """Deterministic fit / held-out split of mark indices, stratified by direction.

    Args:
        to_vp1: ``(N,)`` booleans, True for a mark along the road (toward vp1).
        fit_fraction: share of each direction used for fitting, ``0 < f <= 1``.
        seed: the permutation seed (``numpy.random.default_rng``).

    Each direction (along, across) is permuted with ``seed`` and its first
    ``round(fit_fraction * n)`` marks go to the fit part, at least one (and,
    when ``fit_fraction < 1`` and the direction has two or more marks, at
    least one is held out). Returns two sorted index lists.
    """
    if not (isinstance(fit_fraction, (int, float)) and 0.0 < fit_fraction <= 1.0):
        raise ValueError(f"fit_fraction must be in (0, 1], got {fit_fraction!r}")
    flags = np.asarray(to_vp1, dtype=bool).reshape(-1)
    rng = np.random.default_rng(seed)
    fit, held = [], []
    for value in (True, False):
        idx = np.flatnonzero(flags == value)
        if idx.size == 0:
            continue
        perm = rng.permutation(idx)
        k = int(round(fit_fraction * idx.size))
        k = max(1, k)
        if fit_fraction < 1.0 and idx.size >= 2:
            k = min(k, idx.size - 1)
        fit += perm[:k].tolist()
        held += perm[k:].tolist()
    return sorted(fit), sorted(held)


def _mean_abs(camera: CameraModel, marks) -> float:
    if not marks:
        return math.nan
    e = np.abs(mark_errors(camera, marks))
    return float(np.mean(np.where(np.isfinite(e), e, np.inf)))


def _camera_through_vp(focal: float, vp1, pp, image_size) -> CameraModel:
    """The roll-free camera of focal ``focal`` whose road vanishing point is ``vp1``, height 1 m."""
    return CameraModel.from_road_vanishing_point(vp1, focal, 1.0, image_size, tuple(pp))


def _with_best_height(camera: CameraModel, marks) -> CameraModel:
    """Scale the height so that ``sum(((h m_i) / L_i - 1)^2)`` is least (lengths on the road scale with h)."""
    r = mark_errors(camera, marks) + 1.0  # measured / known at the current height
    r = r[np.isfinite(r)]
    if r.size == 0 or not np.any(r > 0):
        raise ValueError("no mark is in front of the camera")
    s = float(np.sum(r) / np.sum(r * r))
    return camera.replace(height=camera.height * s)


def start_from_vp1(vp1, marks, to_vp1, image_size, principal_point=None) -> tuple[CameraModel, str]:
    """A starting camera from the road vanishing point and the (fit) marks only. No roll.

    Candidates, the one with the lowest mean relative error on ``marks`` wins:

    * VWL (Kanhere & Birchfield) for every pair of an across mark (its two
      ends, joined to ``vp1``, give two road-parallel lines ``width`` apart; it
      assumes the mark is perpendicular to the road, as BrnoCompSpeed's lane
      widths are) and an along mark (the known length), every admissible root;
    * a scan of the horizontal field of view (8-100 deg) with the camera
      through ``vp1`` and the least-squares height for each focal (works with
      along marks alone).

    Returns ``(camera, description)``.
    """
    size = tuple(int(v) for v in image_size)
    pp = np.array([size[0] / 2.0, size[1] / 2.0]) if principal_point is None else np.asarray(principal_point, dtype=np.float64)
    vp1 = np.asarray(vp1, dtype=np.float64).reshape(2)
    if vp1[1] >= pp[1]:
        raise ValueError(f"--vp1 {vp1.tolist()} is not above the principal point {pp.tolist()}: "
                         "a camera looking down at the road sees it vanish above the image centre")
    flags = list(to_vp1)
    along = [m for m, t in zip(marks, flags) if t]
    across = [m for m, t in zip(marks, flags) if not t]
    candidates = []
    for a in across:
        for b in along:
            try:
                cams = calibrate_vwl(((vp1, a[0]), (vp1, a[1])), a[2], (b[0], b[1]), b[2], size,
                                     vanishing_point=vp1, principal_point=pp)
            except ValueError:
                continue
            candidates += [(cam, "VWL (vp1, one lane width, one length)") for cam in cams]
    best_scan = None
    for fov in _FOV_SCAN_DEG:
        focal = size[0] / (2.0 * math.tan(math.radians(fov) / 2.0))
        try:
            cam = _with_best_height(_camera_through_vp(focal, vp1, pp, size), marks)
        except ValueError:
            continue
        err = _mean_abs(cam, marks)
        if best_scan is None or err < best_scan[0]:
            best_scan = (err, cam)
    if best_scan is not None:
        candidates.append((best_scan[1], "focal scan through vp1 with least-squares height"))
    if not candidates:
        raise ValueError("no starting camera could be built from vp1 and the marks")
    cam, how = min(candidates, key=lambda c: _mean_abs(c[0], marks))
    return cam, how


def lines_intersection(lines) -> np.ndarray:
    """Least-squares intersection ``(2,)`` (px) of image lines ``(N, 3)`` (``a u + b v + c = 0``), N >= 2.

    Minimises the sum of squared pixel distances to the lines. Raises
    ValueError for fewer than two lines or (nearly) parallel ones.
    """
    L = np.asarray(lines, dtype=np.float64).reshape(-1, 3)
    if L.shape[0] < 2:
        raise ValueError(f"need at least two lines to intersect, got {L.shape[0]}")
    norm = np.linalg.norm(L[:, :2], axis=1)
    if np.any(norm < 1e-12) or not np.all(np.isfinite(L)):
        raise ValueError("a line has no direction (a = b = 0) or non-finite coefficients")
    L = L / norm[:, None]
    A, b = L[:, :2], -L[:, 2]
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        raise ValueError("the lines are (nearly) parallel: no finite intersection")
    return np.linalg.lstsq(A, b, rcond=None)[0]


def with_vanishing_point(camera: CameraModel, vp) -> CameraModel:
    """``camera`` turned so that its road vanishing point is ``vp`` (px); focal, roll, height, pp kept."""
    tilt, pan = road_vanishing_point_angles(vp, camera.focal, camera.principal_point, camera.roll)
    if tilt <= 0:  # v0 >= 0 (roll undone)
        raise ValueError(f"vanishing point {np.asarray(vp).tolist()} is not above the principal point: "
                         "the camera would not look down at the road")
    return camera.replace(tilt=tilt, pan=pan)


@dataclass
class SessionCalibration:
    """Outcome of :func:`calibrate_from_marks`.

    Attributes:
        start, refined, chosen: cameras (``chosen`` is ``refined`` or ``start``).
        initial: the camera the refinement started from (``start``, or turned to ``road_vp``).
        kept_start: True when the refined camera was worse on the held-out marks.
        fit, held_out: mark indices.
        model: the parametrisation ``refine_with_marks`` chose by leave-one-out.
        errors: ``{"start"|"refined": {"fit"|"held_out": signed relative errors (N,)}}``.
        message: one line explaining the choice.
    """

    start: CameraModel
    initial: CameraModel
    refined: CameraModel
    chosen: CameraModel
    kept_start: bool
    fit: list
    held_out: list
    model: str
    errors: dict = field(default_factory=dict)
    cv_error: dict = field(default_factory=dict)
    message: str = ""


def calibrate_from_marks(start: CameraModel, marks, to_vp1, *, fit_fraction: float = 0.5, seed: int = 0,
                         road_vp=None, keep_vanishing_point: bool = False, fit_roll: bool = False) -> SessionCalibration:
    """Refine ``start`` on a fit part of ``marks``, judge it on the held-out part, keep the better.

    Args:
        start: the starting camera (paper form; roll allowed).
        marks: ``[((u1, v1), (u2, v2), metres)]``; ``to_vp1`` their directions (``(N,)`` bools).
        fit_fraction, seed: the split (:func:`split_marks`).
        road_vp: a trusted road vanishing point (px), e.g. the lane lines'
            intersection: the start is turned to it, its height fitted, and the
            refinement keeps it. None: refine from ``start`` as it is.
        keep_vanishing_point, fit_roll: passed to :func:`refine_with_marks`.

    The comparison is the mean absolute relative error on the held-out marks
    (on the fit marks when ``fit_fraction`` is 1 and nothing is held out);
    a tie keeps the refined camera.
    """
    marks = list(marks)
    fit, held = split_marks(to_vp1, fit_fraction, seed)
    fit_marks = [marks[i] for i in fit]
    held_marks = [marks[i] for i in held]
    initial = start
    if road_vp is not None:
        initial = _with_best_height(with_vanishing_point(start, road_vp), fit_marks)
        keep_vanishing_point = True
    refined, _, report = refine_with_marks(initial, fit_marks, keep_vanishing_point=keep_vanishing_point,
                                           fit_roll=fit_roll, return_report=True)
    errors = {name: {"fit": mark_errors(cam, fit_marks),
                     "held_out": mark_errors(cam, held_marks) if held_marks else np.zeros(0)}
              for name, cam in (("start", start), ("refined", refined))}
    judge, judged_on = (held_marks, "held-out") if held_marks else (fit_marks, "fit")
    e_start, e_refined = _mean_abs(start, judge), _mean_abs(refined, judge)
    kept_start = not (e_refined <= e_start)
    if kept_start:
        message = (f"the refined camera is worse on the {judged_on} marks ({100 * e_refined:.2f} % > "
                   f"{100 * e_start:.2f} % mean relative error): keeping the starting camera")
    else:
        message = (f"refined camera kept: {judged_on} mean relative error {100 * e_start:.2f} % -> {100 * e_refined:.2f} %")
    return SessionCalibration(start=start, initial=initial, refined=refined, chosen=start if kept_start else refined, kept_start=kept_start,
                              fit=fit, held_out=held, model=report["model"], errors=errors,
                              cv_error=report.get("cv_error", {}), message=message)
