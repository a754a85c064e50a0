"""A camera from lane lines and dashes seen in one image (VWL over many measurements), with a confidence.

Input: the road vanishing point ``vp`` and lane lines through it (from
:mod:`.lane_markings`), each with its pieces (dashes). Priors (stated, not
measured in the image): the lane width ``W`` (m) and the dash pattern
``(LENGTH, GAP)`` (m) of the dashed lane dividers.

Model: roll 0, principal point fixed (default the image centre), road
vanishing point ``vp``; left free: the focal ``f`` and the height ``h``.
For a focal ``f`` the camera through ``vp`` at height 1 m back-projects
every piece to the road: a lane line has a lateral position ``x`` (median of
its pieces' ends), a dashed line has dash starts
``y_k`` along the road. Then (VWL, Kanhere & Birchfield 2010, with every
measurement instead of one):

* lane widths: for each dashed line the gap to its nearest line at least half
  a lane away (judged by its own dash length), ``s_j``;
* dash periods: consecutive starts ``d_k = y_{k+1} - y_k``, each a whole
  number ``m_k >= 1`` of periods ``LENGTH + GAP`` (a missed dash doubles it);
* the height: the median of ``W / s_j`` and ``m_k (LENGTH + GAP) / d_k``;
* the cost of ``f``: ``sum soft_l1(log(h s_j / W) / 0.05) + sum soft_l1(log(h d_k / (m_k P)) / 0.05)``.

``f`` is scanned over horizontal fields of view 10-100 degrees and the best
refined with ``scipy.optimize.minimize_scalar``. Confidence in [0, 1]: the
share of measurements within 10 % of their prior, times ``min(1, n / 8)``
for ``n`` measurements, times 0 when no lane width or no period was found.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..geometry import CameraModel

SIGMA_LOG = 0.05


@dataclass(frozen=True)
class AutoCalibration:
    """Outcome of :func:`calibrate_from_lane_lines`: the camera, its confidence, the measurements used."""

    camera: CameraModel
    confidence: float
    widths_m: np.ndarray  # (J,) lane widths measured by the camera (m)
    periods_m: np.ndarray  # (K,) dash periods measured by the camera, divided by their multiple m_k (m)
    message: str


def _measure(f: float, vp, pp, size, lines, dashed):
    """For the height-1 camera of focal ``f``: lateral positions ``(L,)``, per line its dash starts (sorted, along
    the road) and its pieces' lengths, and the indices of the dashed lines."""
    cam = CameraModel.from_road_vanishing_point(vp, f, 1.0, size, pp)
    xs, starts, pieces = [], [], []
    for ends in lines:
        world, ok = cam.backproject(ends.reshape(-1, 2), 0.0, return_mask=True)
        world = world.reshape(-1, 2, 3)
        good = ok.reshape(-1, 2).all(axis=1)
        xs.append(float(np.median(world[good][..., 0])) if good.any() else math.nan)
        y = np.sort(world[good][..., 1], axis=1) if good.any() else np.zeros((0, 2))
        order = np.argsort(y[:, 0])
        starts.append(y[order, 0])
        pieces.append(np.linalg.norm(world[good][:, 1, :2] - world[good][:, 0, :2], axis=1))
    return np.asarray(xs), starts, pieces, [i for i, d in enumerate(dashed) if d]


def _widths(xs: np.ndarray, dashed: list[int], pieces: list[np.ndarray], ratio: float) -> np.ndarray:
    """Per dashed line, the gap ``(J,)`` to its nearest line that is at least half a lane away, judged by the
    line's own dashes: ``gap >= 0.5 * ratio * median dash length`` with ``ratio`` = lane width / dash length
    (a line closer than that is the same marking seen twice, or a double line)."""
    out = []
    for i in dashed:
        others = np.delete(xs, i)
        gaps = np.abs(others[np.isfinite(others)] - xs[i])
        if pieces[i].size:
            gaps = gaps[gaps >= 0.5 * ratio * float(np.median(pieces[i]))]
        if gaps.size and math.isfinite(xs[i]):
            out.append(gaps.min())
    return np.asarray(out)


SIGMAS = {"width": 0.08, "length": 0.15, "period": 0.05}  # of log(measured / prior)
CAP = 3.0  # a residual beyond CAP sigmas costs CAP^2 (an outlier: a missed or spurious piece, a guard rail)


def _capped(r: np.ndarray) -> np.ndarray:
    return np.minimum(r * r, CAP * CAP)


def _cost_terms(log_h, widths, lengths, diffs, lane_width, dash, period):
    """Capped squared residuals of every measurement at heights ``log_h (H,)`` -> ``(H, J + I + K)``."""
    lh = np.asarray(log_h, dtype=np.float64)[:, None]
    rw = (lh + np.log(widths / lane_width)[None]) / SIGMAS["width"]
    rl = (lh + np.log(lengths / dash[0])[None]) / SIGMAS["length"]
    rp = np.minimum(_capped((lh + np.log(diffs / period)[None]) / SIGMAS["period"]),
                    _capped((lh + np.log(diffs / (2.0 * period))[None]) / SIGMAS["period"]))
    return np.concatenate([_capped(rw), _capped(rl), rp], axis=1)


def _evaluate(f, vp, pp, size, lines, dashed, lane_width, dash):
    """``(cost, height, widths (J,), lengths (I,), periods (K,))`` for focal ``f`` (measured per unit height)."""
    period = float(dash[0] + dash[1])
    xs, starts, pieces, dashed = _measure(f, vp, pp, size, lines, dashed)
    widths = _widths(xs, dashed, pieces, lane_width / dash[0])
    lengths = np.concatenate([pieces[i] for i in dashed]) if dashed else np.zeros(0)
    diffs = np.concatenate([np.diff(starts[i]) for i in dashed]) if dashed else np.zeros(0)
    lengths, diffs = lengths[lengths > 1e-9], diffs[diffs > 1e-9]
    if widths.size == 0 or diffs.size == 0:
        return math.inf, math.nan, widths, lengths, diffs
    cands = np.concatenate([np.log(lane_width / widths), np.log(dash[0] / lengths), np.log(period / diffs),
                            np.log(2.0 * period / diffs)])
    total = _cost_terms(cands, widths, lengths, diffs, lane_width, dash, period).sum(axis=1)
    k = int(np.argmin(total))
    return float(total[k]), float(math.exp(cands[k])), widths, lengths, diffs


def calibrate_from_lane_lines(vp, lines, dashed, image_size, *, lane_width: float = 3.5, dash=(3.0, 6.0),
                              principal_point=None) -> AutoCalibration:
    """Focal and height from lane lines through ``vp`` (module doc).

    Args:
        vp: ``(2,)`` road vanishing point (px), above the principal point.
        lines: per lane line, its pieces' end points ``(n_i, 2, 2)`` (px): the dashes of a dashed
            line (consecutive or with gaps of whole periods), any pieces of a solid one.
        dashed: per lane line, True for a dashed lane divider.
        image_size: ``(width, height)`` px.
        lane_width: the lane width prior (m), > 0.
        dash: ``(LENGTH, GAP)`` of the dashed lane dividers (m), both > 0.
        principal_point: default the image centre.

    Raises:
        ValueError: bad priors, a vanishing point below the principal point,
            or no focal for which a lane width and a dash period are measured.
    """
    if not (math.isfinite(lane_width) and lane_width > 0):
        raise ValueError(f"lane width must be a finite number > 0 m, got {lane_width}")
    if len(dash) != 2 or not all(math.isfinite(v) and v > 0 for v in dash):
        raise ValueError(f"dash must be (LENGTH, GAP) with both > 0 m, got {dash}")
    size = tuple(int(v) for v in image_size)
    pp = np.array([size[0] / 2.0, size[1] / 2.0]) if principal_point is None else np.asarray(principal_point, dtype=np.float64)
    vp = np.asarray(vp, dtype=np.float64).reshape(2)
    if vp[1] >= pp[1]:
        raise ValueError(f"road vanishing point {vp.tolist()} is not above the principal point {pp.tolist()}")
    lines = [np.asarray(e, dtype=np.float64).reshape(-1, 2, 2) for e in lines]
    dashed = [bool(d) for d in dashed]
    if len(dashed) != len(lines):
        raise ValueError(f"dashed has {len(dashed)} flags for {len(lines)} lane lines")
    period = float(dash[0] + dash[1])

    def cost(log_f):
        return _evaluate(math.exp(log_f), vp, pp, size, lines, dashed, lane_width, dash)[0]

    fovs = np.radians(np.linspace(10.0, 100.0, 91))
    log_fs = np.log(size[0] / (2.0 * np.tan(fovs / 2.0)))
    costs = np.array([cost(x) for x in log_fs])
    if not np.any(np.isfinite(costs)):
        raise ValueError("no lane width and dash period could be measured: a dashed lane line (3 dashes or more) "
                         "and a neighbouring lane line are needed")
    k = int(np.argmin(costs))
    lo, hi = log_fs[min(k + 1, len(log_fs) - 1)], log_fs[max(k - 1, 0)]
    best = minimize_scalar(cost, bounds=(min(lo, hi), max(lo, hi)), method="bounded", options={"xatol": 1e-4})
    log_f = best.x if best.fun <= costs[k] else log_fs[k]
    _, h, widths, lengths, diffs = _evaluate(math.exp(log_f), vp, pp, size, lines, dashed, lane_width, dash)
    cam = CameraModel.from_road_vanishing_point(vp, math.exp(log_f), h, size, tuple(pp))
    w_m = h * widths
    p_m = h * diffs / np.maximum(1.0, np.round(h * diffs / period))
    rel = np.concatenate([w_m / lane_width, p_m / period]) - 1.0
    n = rel.size
    confidence = float(np.mean(np.abs(rel) < 0.10) * min(1.0, n / 8.0))
    message = (f"{len(widths)} lane width(s) (median {np.median(w_m):.2f} m), {len(p_m)} dash period(s) "
               f"(median {np.median(p_m):.2f} m); {100 * np.mean(np.abs(rel) < 0.10):.0f} % within 10 % of the priors")
    return AutoCalibration(cam, confidence, w_m, p_m, message)
