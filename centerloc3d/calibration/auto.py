"""A camera from lane lines and dashes seen in one image (VWL over many measurements), with a confidence.

Input: the road vanishing point ``vp`` and lane lines through it (from
:mod:`.lane_markings`), each with its pieces (dashes). Priors (stated, not
measured in the image): the lane width ``W`` (m) and the dash pattern
``(LENGTH, GAP)`` (m) of the dashed lane dividers.

Model: roll 0, principal point fixed (default the image centre), road
vanishing point ``vp``; left free: the focal ``f`` and the height ``h``.
For a focal ``f`` the camera through ``vp`` at height 1 m back-projects
every piece to the road: a lane line has a lateral position ``x`` (median of
its pieces' ends); a dashed line has its pieces' near and far ends ``y``
along the road, each piece a whole number ``k`` of periods from the first
(:func:`.lane_markings.dash_comb`; a missed dash is a skipped ``k``; an end
cut by the mask's edge is not used). Then (VWL, Kanhere & Birchfield 2010,
with every measurement instead of one):

* dash period of each dashed line of 2 pieces or more: least squares of
  ``near = a + k P`` and ``far = a + L + k P`` (the blur lengthens ``L``,
  not ``P``); a line of one dash gives its length ``L`` only;
* lane width of each dashed line: the gap to its nearest line at least
  ``MIN_GAP`` lane widths away (at the height below);
* the height ``h``: the weighted median of ``PERIOD / P`` (and ``LENGTH / L``
  for the lines of one dash), each line weighted by its dashes' pixel length;
  a dashed line closer than ``BESIDE`` lane widths to another line at that
  height is dropped (fragments beside a marking), and ``h`` taken again;
* the cost of ``f``: the weighted sum of capped squared log residuals
  (``SIGMAS``, ``CAP``) of every lane width, period and single dash length
  against the priors at that height.

``f`` is scanned over horizontal fields of view 10-100 degrees and the best
refined with ``scipy.optimize.minimize_scalar``. Confidence in [0, 1]: the
weighted share of measurements within 10 % of their prior, times
``min(1, n / 4)`` (``n`` the summed weights), halved when no period was
measured (one dash only).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from ..geometry import CameraModel


@dataclass(frozen=True)
class AutoCalibration:
    """Outcome of :func:`calibrate_from_lane_lines`: the camera, its confidence, the measurements used."""

    camera: CameraModel
    confidence: float
    widths_m: np.ndarray  # (J,) lane widths measured by the camera (m)
    periods_m: np.ndarray  # (K,) dash periods measured by the camera (m)
    message: str
    cost: float = 0.0  # the weighted capped squared residuals at the chosen focal (+ the height prior's term)


SIGMAS = {"width": 0.06, "length": 0.12, "period": 0.04}  # of log(measured / prior)
CAP = 3.0  # a residual beyond CAP sigmas costs CAP^2 (an outlier: a missed or spurious piece, a guard rail)
MIN_GAP = 0.5  # a neighbouring line closer than MIN_GAP lane widths is the same marking seen twice, or a double line
BESIDE = 0.25  # a dashed line closer than BESIDE lane widths to another line is fragments beside it (reflectors, a curb)


def _capped(r: np.ndarray) -> np.ndarray:
    return np.minimum(r * r, CAP * CAP)


@dataclass(frozen=True)
class _Measures:
    """Everything measured by the height-1 camera of one focal (distances in units of the camera height)."""

    xs: np.ndarray  # (L,) lateral position of every line
    periods: np.ndarray  # (D,) dash period of each dashed line of 2 dashes or more (nan otherwise)
    lengths: np.ndarray  # (D,) median dash length of each dashed line
    weights: np.ndarray  # (D,) weight of each dashed line (its dashes' summed pixel length, the largest = 1)
    dashed: list  # (D,) indices of the dashed lines


def _along_fit(y: np.ndarray, valid: np.ndarray, k: np.ndarray) -> float:
    """Dash period from the along-road positions ``y (n, 2)`` of the pieces' near and far ends (sorted), the
    ends' validity ``valid (n, 2)`` and the pieces' steps ``k (n,)``: least squares of ``near = a + k P`` and
    ``far = a + L + k P`` over the valid ends (nan when the steps do not determine ``P``)."""
    rows, rhs = [], []
    for (yn, yf), (vn, vf), kk in zip(y, valid, k):
        if vn:
            rows.append([1.0, 0.0, kk])
            rhs.append(yn)
        if vf:
            rows.append([1.0, 1.0, kk])
            rhs.append(yf)
    A, b = np.asarray(rows, dtype=np.float64).reshape(-1, 3), np.asarray(rhs, dtype=np.float64)
    if len(b) < 2 or np.ptp(A[:, 2]) == 0:
        return math.nan
    if A[:, 1].min() == A[:, 1].max():  # only near ends or only far ends: no length
        A = A[:, [0, 2]]
    if np.linalg.matrix_rank(A) < A.shape[1] or len(b) < A.shape[1]:
        return math.nan
    return float(np.linalg.lstsq(A, b, rcond=None)[0][-1])


def _measure(f: float, vp, pp, size, lines, dashed, steps, pixel_lengths, valid_ends) -> _Measures:
    cam = CameraModel.from_road_vanishing_point(vp, f, 1.0, size, pp)
    xs, periods, lengths, weights, idx = [], [], [], [], []
    for i, ends in enumerate(lines):
        world, ok = cam.backproject(ends.reshape(-1, 2), 0.0, return_mask=True)
        world = world.reshape(-1, 2, 3)
        good = ok.reshape(-1, 2).all(axis=1)
        xs.append(float(np.median(world[good][..., 0])) if good.any() else math.nan)
        if not dashed[i]:
            continue
        idx.append(i)
        weights.append(float(pixel_lengths[i]))
        w, v = world[good], np.asarray(valid_ends[i], dtype=bool)[good]
        whole = v.all(axis=1)
        lengths.append(float(np.median(np.linalg.norm(w[whole, 1, :2] - w[whole, 0, :2], axis=1)))
                       if whole.any() else math.nan)
        if len(w) < 2:
            periods.append(math.nan)
            continue
        order = np.argsort(w[..., 1], axis=1)  # near end first
        y = np.take_along_axis(w[..., 1], order, axis=1)
        periods.append(_along_fit(y, np.take_along_axis(v, order, axis=1), np.asarray(steps[i], dtype=np.float64)[good]))
    weights = np.asarray(weights)
    if weights.size:
        weights = weights / max(weights.max(), 1e-9)
    return _Measures(np.asarray(xs), np.abs(np.asarray(periods)), np.asarray(lengths), weights, idx)


def _widths(m: _Measures, h: float, lane_width: float) -> np.ndarray:
    """Per dashed line ``(D,)``, the gap (m, at height ``h``) to its nearest line at least ``MIN_GAP`` lane widths
    away (nan when none)."""
    out = []
    for i in m.dashed:
        gaps = h * np.abs(np.delete(m.xs, i) - m.xs[i])
        gaps = gaps[np.isfinite(gaps) & (gaps >= MIN_GAP * lane_width)]
        out.append(gaps.min() if gaps.size and math.isfinite(m.xs[i]) else math.nan)
    return np.asarray(out)


def _evaluate(f, vp, pp, size, lines, dashed, steps, pixel_lengths, valid_ends, lane_width, dash):
    """``(cost, height, widths (D,), periods (D,), lengths (D,), weights (D,))`` for focal ``f``; widths, periods
    and lengths in metres at that height.

    The height is the weighted median of the along-road measurements (every dash period; the dash length of
    the lines with one dash), each line weighted by its dashes' pixel length; the cost sums the weighted capped
    squared residuals of the lane widths and of the along measurements at that height.
    """
    period = float(dash[0] + dash[1])
    m = _measure(f, vp, pp, size, lines, dashed, steps, pixel_lengths, valid_ends)
    has_p = np.isfinite(m.periods) & (m.periods > 1e-9)
    use_l = ~has_p & np.isfinite(m.lengths) & (m.lengths > 1e-9)
    cands = np.concatenate([np.log(period / m.periods[has_p]), np.log(dash[0] / m.lengths[use_l])])
    cw = np.concatenate([m.weights[has_p], 0.5 * m.weights[use_l]])
    if cands.size == 0 or cw.sum() <= 0:
        return math.inf, math.nan, np.zeros(0), m.periods, m.lengths, m.weights

    def height(weights):
        order = np.argsort(cands)
        cum = np.cumsum(weights[order])
        return math.exp(float(cands[order][np.searchsorted(cum, 0.5 * cum[-1])]))

    h = height(cw)
    # a "dashed line" with another line closer than BESIDE lane widths is fragments beside a marking: not used
    near = np.array([np.nanmin(np.abs(np.delete(m.xs, i) - m.xs[i])) if len(m.xs) > 1 else np.inf for i in m.dashed])
    beside = h * near < BESIDE * lane_width
    if beside.any() and not beside.all():
        w = m.weights * ~beside
        m = _Measures(m.xs, m.periods, m.lengths, w, m.dashed)
        cw = np.concatenate([w[has_p], 0.5 * w[use_l]])
        if cw.sum() > 0:
            h = height(cw)
    widths = _widths(m, h, lane_width)
    ok_w = np.isfinite(widths)
    if not ok_w.any():
        return math.inf, h, widths, h * m.periods, h * m.lengths, m.weights
    rp = _capped(np.log(h * m.periods[has_p] / period) / SIGMAS["period"])
    rl = _capped(np.log(h * m.lengths[use_l] / dash[0]) / SIGMAS["length"])
    rw = _capped(np.log(widths[ok_w] / lane_width) / SIGMAS["width"])
    total = float(np.sum(m.weights[has_p] * rp) + np.sum(m.weights[use_l] * rl) + np.sum(m.weights[ok_w] * rw))
    total += CAP * CAP * float(np.sum(m.weights[~ok_w]))
    return total, h, widths, h * m.periods, h * m.lengths, m.weights


def _steps_in_order(ends: np.ndarray, vp: np.ndarray) -> np.ndarray:
    """Consecutive steps ``0..n-1`` of pieces ``(n, 2, 2)`` ordered along their line (nearest to ``vp`` last)."""
    d = np.linalg.norm(ends.mean(axis=1) - vp[None], axis=1)
    steps = np.empty(len(d), dtype=int)
    steps[np.argsort(-d)] = np.arange(len(d))
    return steps


def calibrate_from_lane_lines(vp, lines, dashed, image_size, *, lane_width: float = 3.5, dash=(3.0, 6.0),
                              principal_point=None, steps=None, valid_ends=None,
                              height_prior=None) -> AutoCalibration:
    """Focal and height from lane lines through ``vp`` (module doc).

    Args:
        vp: ``(2,)`` road vanishing point (px), above the principal point.
        lines: per lane line, its pieces' end points ``(n_i, 2, 2)`` (px): the dashes of a dashed
            line (consecutive or with gaps of whole periods), any pieces of a solid one.
        dashed: per lane line, True for a dashed lane divider (one dash or more).
        image_size: ``(width, height)`` px.
        lane_width: the lane width prior (m), > 0.
        dash: ``(LENGTH, GAP)`` of the dashed lane dividers (m), both > 0.
        principal_point: default the image centre.
        steps: per line, the whole number of dash periods of each piece from the first
            (:func:`.lane_markings.dash_comb`); default: consecutive dashes.
        valid_ends: per line ``(n_i, 2)`` bool, False for an end that is not the marking's own (cut by
            the mask's edge); default all valid.
        height_prior: ``(median m, log-sigma)`` of the camera height: adds ``(ln(h / median) / sigma)^2``
            to the cost of every focal (default none).

    Raises:
        ValueError: bad priors, a vanishing point below the principal point,
            or no focal for which a lane width and a dash period (or length) are measured.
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
    if steps is None:
        steps = [_steps_in_order(e, vp) for e in lines]
    if valid_ends is None:
        valid_ends = [np.ones((len(e), 2), dtype=bool) for e in lines]
    pixel_lengths = [float(np.linalg.norm(e[:, 1] - e[:, 0], axis=1).sum()) for e in lines]
    period = float(dash[0] + dash[1])
    args = (vp, pp, size, lines, dashed, steps, pixel_lengths, valid_ends, lane_width, dash)

    def with_prior(c, h):
        if height_prior is None or not math.isfinite(c):
            return c
        return c + (math.log(h / height_prior[0]) / height_prior[1]) ** 2 if h > 0 else math.inf

    def cost(log_f):
        c, h = _evaluate(math.exp(log_f), *args)[:2]
        c = with_prior(c, h)
        return c if math.isfinite(c) else 1e12

    fovs = np.radians(np.linspace(10.0, 100.0, 181))
    log_fs = np.log(size[0] / (2.0 * np.tan(fovs / 2.0)))
    costs = np.array([cost(x) for x in log_fs])
    if not np.any(costs < 1e12):
        raise ValueError("no lane width and dash period could be measured: a dashed lane line "
                         "and a neighbouring lane line are needed")
    k = int(np.argmin(costs))
    lo, hi = log_fs[min(k + 1, len(log_fs) - 1)], log_fs[max(k - 1, 0)]
    best = minimize_scalar(cost, bounds=(min(lo, hi), max(lo, hi)), method="bounded", options={"xatol": 1e-4})
    log_f = best.x if best.fun <= costs[k] else log_fs[k]
    cost_f, h, widths, periods, lengths, weights = _evaluate(math.exp(log_f), *args)
    cost_f = with_prior(cost_f, h)
    cam = CameraModel.from_road_vanishing_point(vp, math.exp(log_f), h, size, tuple(pp))
    w_m = widths[np.isfinite(widths)]
    has_p = np.isfinite(periods)
    p_m = periods[has_p]
    l_m = lengths[~has_p & np.isfinite(lengths)]
    rel = np.concatenate([w_m / lane_width, p_m / period, l_m / dash[0]]) - 1.0
    wts = np.concatenate([weights[np.isfinite(widths)], weights[has_p], 0.5 * weights[~has_p & np.isfinite(lengths)]])
    n_eff = float(np.sum(wts))
    share = float(np.sum(wts * (np.abs(rel) < 0.10)) / max(n_eff, 1e-9))
    confidence = share * min(1.0, n_eff / 4.0) * (1.0 if p_m.size else 0.5)
    message = (f"{len(w_m)} lane width(s) (median {np.median(w_m) if w_m.size else math.nan:.2f} m), "
               f"{len(p_m)} dash period(s) (median {np.median(p_m) if p_m.size else math.nan:.2f} m), "
               f"{len(l_m)} single dash length(s); {100 * share:.0f} % (weighted) within 10 % of the priors")
    return AutoCalibration(cam, float(confidence), w_m, p_m, message, float(cost_f))
