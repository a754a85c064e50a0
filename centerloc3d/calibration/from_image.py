"""Calibration from one road image: markings -> vanishing point -> lane lines and dashes -> VWL (``calib auto``).

Steps (each in its module): :func:`.lane_markings.detect_marking_segments`
(inside the road mask, white top-hat of ``TOPHAT_PX``), :func:`.lane_markings.road_vanishing_point`
(RANSAC, seeded, above the principal point, robust refinement), :func:`.lane_markings.group_lane_lines`,
:func:`classify_line` (a regular comb of dashes with the prior ratio (LENGTH + GAP) / LENGTH,
:func:`.lane_markings.dash_comb`, plus the dashes cut by the mask's edge whose free end falls on it;
solid lines; lines of equal dashes and gaps; lines of one dash), then
:func:`.auto.calibrate_from_lane_lines` with the lane width and dash priors.

Priors. With a stated dash pattern (``dash``), that one. Otherwise each of
``ROAD_STANDARDS`` is tried (Czech lane dividers: 3 m + 6 m with 3.5 m lanes;
motorways: 6 m + 12 m with 3.75 m lanes; every standard here has gaps twice
the dash, so the image alone cannot tell them apart: they differ by a factor
2 along the road, i.e. in the focal). Each gives a camera, its focal chosen
with the camera-height prior in the cost (log-normal, median
``HEIGHT_PRIOR_M`` = 8 m, log-sigma 0.4: a camera above the traffic on an
overpass or a pole); its likelihood is ``exp(-cost / 2)``. The first
standard is kept unless another is ``SWITCH_RATIO`` = 3 times more likely;
the confidence is multiplied by the height prior of the camera found and by
the chosen standard's share of the summed likelihood (an ambiguous choice,
50 %, halves it). On a steep view the wrong standard puts the camera 2-4 m
high and is refused; on a flat view both give plausible heights and the
first is kept: a motorway seen flat needs ``--dash 6 12 --lane-width 3.75``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .auto import AutoCalibration, calibrate_from_lane_lines
from .lane_markings import LaneLine, Segments, dash_comb, detect_marking_segments, group_lane_lines, road_vanishing_point

SOLID_MIN_PX = 300.0  # a piece this long (px at 1080 rows) is a solid line
DASH_MIN_PX = 40.0  # the longest dash of a dashed line is at least this long (px at 1080 rows)
COMB_SHARE = 0.5  # a dashed line's comb holds at least this share of the line's pixel length
SINGLE_SHARE = 0.8  # a line of one dash: that piece holds this share of the line's pixel length
EQUAL_RATIO = 2.0  # lines of equal dashes and gaps (1.5 m + 1.5 m beside merging lanes): lane lines of no known period
TOPHAT_PX = 41  # the markings are thinner than this (px at 1080 rows); near dashes seen obliquely reach 30 px


ROAD_STANDARDS = (  # (name, lane width m, (dash m, gap m)): Czech lane dividers (BrnoCompSpeed's roads)
    ("road", 3.5, (3.0, 6.0)),
    ("motorway", 3.75, (6.0, 12.0)),
)
HEIGHT_PRIOR_M = 8.0  # camera height prior (m): a camera on an overpass or a pole above the traffic ...
HEIGHT_PRIOR_LOG_SIGMA = 0.4  # ... within a factor 1.5 (one sigma)
SWITCH_RATIO = 3.0  # another road standard is chosen only when it is this many times more likely than the first


@dataclass(frozen=True)
class Candidate:
    """One road standard tried: its priors, the calibration, its likelihood (of the fit with the height prior),
    the lines used."""

    name: str
    lane_width: float
    dash: tuple
    result: AutoCalibration
    likelihood: float
    lines: list
    dashed: list


@dataclass(frozen=True)
class ImageCalibration:
    """Everything found: the segments, the vanishing point and its inliers, the lane lines used, the calibration."""

    segments: Segments
    vanishing_point: np.ndarray
    inliers: np.ndarray
    lines: list  # [LaneLine] used (pieces reduced to the dashes for dashed lines)
    dashed: list  # [bool] per line
    result: AutoCalibration
    lane_width: float = 3.5  # the priors used
    dash: tuple = (3.0, 6.0)
    candidates: tuple = ()  # [Candidate] every road standard tried (one when the dash pattern was stated)


def classify_line(line: LaneLine, vp, period_ratio: float, px: float = 1.0):
    """``(kind, piece indices, steps)`` of a lane line: ``"dashed"`` (a regular comb of 2 dashes or more,
    :func:`.lane_markings.dash_comb`, its longest dash at least ``DASH_MIN_PX``, holding ``COMB_SHARE`` of the
    line's pixel length: not the fragments beside a solid line, of posts or reflectors), ``"solid"`` (pieces of
    ``SOLID_MIN_PX`` or more), ``"marking"`` (a regular comb of 3 equal dashes and gaps or more: a lane line
    whose period is not the prior's), ``"single"`` (one dash holding ``SINGLE_SHARE`` of the line), else ``None``.
    ``px`` scales the pixel thresholds (image rows / 1080)."""
    lengths = line.segments.lengths
    whole = np.flatnonzero(~line.segments.clipped)  # pieces cut by the mask's edge have no length of their own
    total = float(lengths[whole].sum())
    comb, k = dash_comb(LaneLine(line.angle, line.line, line.segments.take(whole)), vp, period_ratio=period_ratio,
                        return_steps=True)
    comb = whole[comb]
    if len(comb) >= 2 and lengths[comb].max() >= DASH_MIN_PX * px and lengths[comb].sum() >= COMB_SHARE * total:
        comb, k = _with_cut_dashes(line.segments, vp, comb, k, period_ratio)
        return "dashed", comb, k
    if lengths.max() >= SOLID_MIN_PX * px:
        long = np.flatnonzero(lengths >= SOLID_MIN_PX * px)
        return "solid", long, np.zeros(len(long), dtype=int)
    other, k = dash_comb(LaneLine(line.angle, line.line, line.segments.take(whole)), vp, period_ratio=EQUAL_RATIO,
                         return_steps=True)
    other = whole[other]
    if len(other) >= 3 and lengths[other].max() >= DASH_MIN_PX * px and lengths[other].sum() >= COMB_SHARE * total:
        return "marking", other, k
    if whole.size == 0:
        return None, None, None
    i = int(whole[np.argmax(lengths[whole])])
    if lengths[i] >= DASH_MIN_PX * px and lengths[i] >= SINGLE_SHARE * total:
        comb, k = _with_cut_dashes(line.segments, vp, np.array([i]), np.zeros(1, dtype=int), period_ratio)
        return ("dashed" if len(comb) >= 2 else "single"), comb, k
    return None, None, None


def _t_ends(seg: Segments, vp) -> tuple[np.ndarray, np.ndarray]:
    """Inverse image distances to ``vp`` of both ends ``(N, 2)`` (image-end order) and the index ``(N,)`` of the
    end with the smaller one (the end nearer the camera)."""
    t = 1.0 / np.maximum(np.linalg.norm(seg.ends - np.asarray(vp, dtype=np.float64)[None, None], axis=2), 1e-9)
    return t, np.argmin(t, axis=1)


def _with_cut_dashes(seg: Segments, vp, comb: np.ndarray, steps: np.ndarray, period_ratio: float,
                     phase_tol: float = 0.15, ratio_tol: float = 0.2):
    """``comb`` (indices into ``seg``, whole dashes) and its ``steps``, with the dashes cut at one end by the
    mask's edge added where their free end falls on the comb (within ``phase_tol`` of a step not yet taken).

    In ``t`` (:func:`.lane_markings.dash_comb`) the comb's near ends are ``a + k p`` and far ends
    ``a + sigma + k p``. With one whole dash only, ``p`` is unknown: a cut dash is taken when some ``m`` in 1-3
    gives ``p / sigma`` within ``ratio_tol`` of ``period_ratio`` (the prior's ratio), the closest wins.
    """
    t, near = _t_ends(seg, vp)
    cut = np.flatnonzero(seg.clipped_ends.sum(axis=1) == 1)
    cut = cut[~np.isin(cut, comb)]
    if cut.size == 0:
        return comb, steps
    t_near = t[comb, near[comb]]
    t_far = t[comb, 1 - near[comb]]
    sigma = float(np.median(t_far - t_near))
    free_is_near = ~seg.clipped_ends[cut, near[cut]]
    t_free = np.where(free_is_near, t[cut, near[cut]], t[cut, 1 - near[cut]])
    if len(comb) >= 2:
        A = np.column_stack([np.ones(len(comb)), steps.astype(np.float64)])
        a, p = np.linalg.lstsq(A, t_near, rcond=None)[0]
    else:
        a, p = float(t_near[0]), None
    taken = set(int(v) for v in steps)
    add, add_k = [], []
    for j, tf, is_near in zip(cut, t_free, free_is_near):
        d = tf - a - (0.0 if is_near else sigma)
        if p is None:
            best = None
            for m in (1, 2, 3):
                pm = abs(d) / m
                err = abs(pm / max(sigma, 1e-12) / period_ratio - 1.0)
                if err < ratio_tol and (best is None or err < best[0]):
                    best = (err, int(np.sign(d)) * m)
            if best is None or best[1] in taken:
                continue
            add.append(j)
            add_k.append(best[1])
            taken.add(best[1])
            continue
        kf = d / p
        kr = int(np.round(kf))
        if abs(kf - kr) < phase_tol and kr not in taken:
            add.append(j)
            add_k.append(kr)
            taken.add(kr)
    if not add:
        return comb, steps
    idx = np.concatenate([comb, np.asarray(add, dtype=int)])
    k = np.concatenate([steps, np.asarray(add_k, dtype=int)])
    return idx, k - k.min()


def find_lane_lines(segments: Segments, vp, inliers, period_ratio: float, px: float = 1.0):
    """``(lines, dashed, steps)``: the lane lines through ``vp`` used by :func:`.auto.calibrate_from_lane_lines`
    (:func:`classify_line` on each group of inliers; each long piece of a solid group its own line; a line of one
    dash only where no line of several dashes is seen whose dashes are longer in all, in pixels)."""
    grouped = group_lane_lines(segments.take(np.flatnonzero(inliers)), vp)
    lines, dashed, steps, kinds = [], [], [], []
    for line in grouped:
        kind, idx, k = classify_line(line, vp, period_ratio, px)
        if kind is None:
            continue
        if kind == "solid":  # each long piece on its own: two solid lines close together are one group
            for i in idx:
                lines.append(LaneLine(line.angle, line.line, line.segments.take([i])))
                dashed.append(False)
                steps.append(np.zeros(1, dtype=int))
                kinds.append(kind)
            continue
        lines.append(LaneLine(line.angle, line.line, line.segments.take(idx)))
        dashed.append(kind in ("dashed", "single"))
        steps.append(k)
        kinds.append(kind)
    combs = [float(ln.segments.lengths.sum()) for ln, kd in zip(lines, kinds) if kd == "dashed"]
    if combs:  # a line of one dash only where no line of several dashes is seen that is longer (px) than it
        keep = [i for i, kd in enumerate(kinds) if kd != "single" or lines[i].segments.lengths.sum() > max(combs)]
        lines, dashed, steps = [lines[i] for i in keep], [dashed[i] for i in keep], [steps[i] for i in keep]
    return lines, dashed, steps


def height_plausibility(height: float) -> float:
    """The camera-height prior, in (0, 1]: ``exp(-z^2 / 2)`` with ``z = ln(h / HEIGHT_PRIOR_M) / HEIGHT_PRIOR_LOG_SIGMA``."""
    if not (math.isfinite(height) and height > 0):
        return 0.0
    z = math.log(height / HEIGHT_PRIOR_M) / HEIGHT_PRIOR_LOG_SIGMA
    return math.exp(-0.5 * z * z)


def calibrate_image(image: np.ndarray, mask: np.ndarray | None = None, *, lane_width: float | None = None,
                    dash=None, seed: int = 0, principal_point=None) -> ImageCalibration:
    """Calibrate from ``image`` (``(H, W, 3)`` BGR or ``(H, W)`` uint8) and an optional road ``mask`` (``(H, W)`` bool).

    ``dash`` ``(LENGTH, GAP)`` (m) states the dash pattern; ``None`` (default) tries the
    ``ROAD_STANDARDS`` and keeps the first unless another one is ``SWITCH_RATIO`` times more
    likely (module doc). ``lane_width`` (m) overrides the standards' lane widths (3.5 m with a
    stated ``dash``).

    Raises ValueError when too few markings are found (the message says what is missing).
    """
    if dash is None:
        standards = [(name, lane_width if lane_width is not None else w, d) for name, w, d in ROAD_STANDARDS]
    else:
        if len(dash) != 2:
            raise ValueError(f"dash must be (LENGTH, GAP), got {dash}")
        standards = [("stated", 3.5 if lane_width is None else lane_width, (float(dash[0]), float(dash[1])))]
    for _, lw, d in standards:
        if not (math.isfinite(lw) and lw > 0) or not all(math.isfinite(v) and v > 0 for v in d):
            raise ValueError(f"lane width must be > 0 m and dash (LENGTH, GAP) both > 0 m, got {lw} and {d}")
    h, w = np.asarray(image).shape[:2]
    pp = np.array([w / 2.0, h / 2.0]) if principal_point is None else np.asarray(principal_point, dtype=np.float64)
    px = h / 1080.0
    seg = detect_marking_segments(image, mask, tophat_px=int(round(TOPHAT_PX * px)) | 1)
    vp, inl = road_vanishing_point(seg, seed=seed, above_row=float(pp[1]))
    found, errors = {}, []
    candidates = []
    for name, lw, d in standards:
        ratio = (d[0] + d[1]) / d[0]
        if ratio not in found:
            found[ratio] = find_lane_lines(seg, vp, inl, ratio, px)
        lines, dashed, steps = found[ratio]
        if not any(dashed):
            errors.append(f"no dashed lane line found among {len(seg)} marking segments "
                          f"({int(inl.sum())} pointing at the vanishing point ({vp[0]:.1f}, {vp[1]:.1f}))")
            continue
        try:
            result = calibrate_from_lane_lines(vp, [ln.segments.ends for ln in lines], dashed, (w, h), lane_width=lw,
                                               dash=d, principal_point=pp, steps=steps,
                                               valid_ends=[~ln.segments.clipped_ends for ln in lines],
                                               height_prior=(HEIGHT_PRIOR_M, HEIGHT_PRIOR_LOG_SIGMA))
        except ValueError as exc:
            errors.append(str(exc))
            continue
        like = math.exp(-0.5 * result.cost)  # the cost holds the height prior's term
        candidates.append(Candidate(name, lw, d, result, like, lines, dashed))
    if not candidates:
        raise ValueError(errors[0])
    best = candidates[0]
    for c in candidates[1:]:
        if c.likelihood > SWITCH_RATIO * max(best.likelihood, 1e-300):
            best = c
    total = sum(c.likelihood for c in candidates)
    share = best.likelihood / total if total > 0 else 1.0 / len(candidates)
    result = best.result
    plausible = height_plausibility(result.camera.height)  # an implausible camera height lowers the confidence
    result = replace(result, confidence=float(result.confidence * plausible * (share if len(candidates) > 1 else 1.0)),
                     message=f"{result.message}; height prior {plausible:.2f}"
                             + (f"; road standard {best.name} ({100 * share:.0f} % of the likelihood)"
                                if len(candidates) > 1 else ""))
    return ImageCalibration(seg, vp, inl, best.lines, best.dashed, result, best.lane_width, best.dash,
                            tuple(candidates))
