"""Calibrating a session jointly from its marks, lane dividing lines and measurement lines (held-out safeguard).

The default of ``centerloc3d brno calibrate``. The session's distances are
split as :func:`~centerloc3d.calibration.session.split_marks` does; the
start is refined by :func:`~centerloc3d.calibration.robust.fit_camera` on

* the fit distances (relative length errors, sigma 2 %),
* the lane dividing lines (road-parallel: through vp1, sigma 0.003 rad),
* the measurement lines (drawn across the road: through vp2, sigma 0.01 rad),
* optionally a known lane width (``lane_width``: the mean spacing of the
  lane dividing lines, sigma 5 %), a scale that needs no mark,

with a ``soft_l1`` loss and the principal point fixed (``free_principal_point``
frees it). Focal, tilt, pan and
height are free, the roll too when measurement lines are used (without
them the roll is not observable enough from four marks: it over-fits).
Then the safeguard: the refined camera is written only if its mean relative
error on the held-out distances is not worse than the start's.

Measured on the 7 development videos (session0_left and sessions 5-6 of
BrnoCompSpeed, seeds 0-4, halves): held-out mean 1.26 % (worst run 2.31 %)
for the refined candidate, 0.95 % for the written camera; the start
1.76 % (worst 8.40 %). The sigmas were chosen on those same videos
(``scripts/bench_calib.py`` prints the figures).
"""
from __future__ import annotations

import numpy as np

from ..geometry import CameraModel
from .marks import mark_errors
from .robust import fit_camera
from .session import SessionCalibration, _mean_abs, split_marks

SIGMA_MARK = 0.02
SIGMA_PARALLEL = 0.003
SIGMA_PERPENDICULAR = 0.01
SIGMA_LANE_WIDTH = 0.05


def decide(start: CameraModel, refined: CameraModel, fit_marks, held_marks) -> tuple[bool, str]:
    """The safeguard: ``(kept_start, message)``; the refined camera wins ties, judged on held-out (else fit) marks."""
    judge, judged_on = (held_marks, "held-out") if held_marks else (fit_marks, "fit")
    e_start, e_refined = _mean_abs(start, judge), _mean_abs(refined, judge)
    if not (e_refined <= e_start):
        return True, (f"the refined camera is worse on the {judged_on} marks ({100 * e_refined:.2f} % > "
                      f"{100 * e_start:.2f} % mean relative error): keeping the starting camera")
    return False, f"refined camera kept: {judged_on} mean relative error {100 * e_start:.2f} % -> {100 * e_refined:.2f} %"


def calibrate_jointly(start: CameraModel, marks, to_vp1, *, fit_fraction: float = 0.5, seed: int = 0,
                      lane_lines=None, measurement_lines=None, fit_roll: bool | None = None,
                      lane_width: float | None = None, sigma_lane_width: float = SIGMA_LANE_WIDTH,
                      free_principal_point: bool = False, loss: str = "soft_l1") -> SessionCalibration:
    """Refine ``start`` on the fit marks and the session's lines, keep it only if not worse on the held-out marks.

    Args:
        start: paper-form starting camera (its principal point is kept).
        marks: ``[((u1, v1), (u2, v2), metres)]``; ``to_vp1`` ``(N,)`` bools (split strata).
        fit_fraction, seed: the split.
        lane_lines: ``(N, 3)`` road-parallel image lines (``laneDivLines``) or None.
        measurement_lines: ``(M, 3)`` road-perpendicular image lines (``measurementLines``) or None.
        fit_roll: free the roll; default: when measurement lines are given.
        lane_width: known mean lane width (m) between neighbouring ``lane_lines`` (a scale), or None.
        sigma_lane_width: its relative uncertainty.
        free_principal_point: also fit the principal point (``pp_u``, ``pp_v``).
        loss: the ``least_squares`` loss.
    """
    marks = list(marks)
    fit, held = split_marks(to_vp1, fit_fraction, seed)
    fit_marks, held_marks = [marks[i] for i in fit], [marks[i] for i in held]
    use_ml = measurement_lines is not None and len(measurement_lines) > 0
    roll = use_ml if fit_roll is None else bool(fit_roll)
    free = ("focal", "tilt", "pan", "height") + (("roll",) if roll else ()) \
        + (("pp_u", "pp_v") if free_principal_point else ())
    refined = fit_camera(start, fit_marks, parallel_lines=lane_lines, perpendicular_lines=measurement_lines if use_ml else None,
                         free=free, sigma_mark=SIGMA_MARK, sigma_parallel=SIGMA_PARALLEL,
                         sigma_perpendicular=SIGMA_PERPENDICULAR, lane_width=lane_width,
                         sigma_lane_width=sigma_lane_width, loss=loss)
    used = ["fit distances"] + (["lane dividing lines"] if lane_lines is not None and len(lane_lines) else []) \
        + ([f"lane width {lane_width:g} m"] if lane_width is not None else []) + (["measurement lines"] if use_ml else [])
    pp = "principal point free" if free_principal_point else "principal point fixed"
    model = f"joint {loss} fit of {', '.join(free)} to the {', '.join(used)} ({pp})"
    kept_start, message = decide(start, refined, fit_marks, held_marks)
    errors = {name: {"fit": _errors(cam, fit_marks), "held_out": _errors(cam, held_marks)}
              for name, cam in (("start", start), ("refined", refined))}
    return SessionCalibration(start=start, initial=start, refined=refined, chosen=start if kept_start else refined,
                              kept_start=kept_start, fit=fit, held_out=held, model=model, errors=errors, message=message)


def _errors(camera, marks) -> np.ndarray:
    return mark_errors(camera, marks) if marks else np.zeros(0)
