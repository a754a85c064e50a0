"""Calibration from one road image: markings -> vanishing point -> lane lines and dashes -> VWL (``calib auto``).

Steps (each in its module): :func:`.lane_markings.detect_marking_segments`
(inside the road mask), :func:`.lane_markings.road_vanishing_point`
(RANSAC, seeded, above the principal point), :func:`.lane_markings.group_lane_lines`,
:func:`.lane_markings.dash_comb` (the regular dashes of each line, with the
prior ratio (LENGTH + GAP) / LENGTH), then
:func:`.auto.calibrate_from_lane_lines` with the lane width and dash priors.
A line is *dashed* when its comb has ``MIN_DASHES`` dashes or more (two
when no line has that many); it is kept as *solid* when one of its pieces is at least
``SOLID_MIN_PX`` long; lines that are neither dashed nor solid (posts,
reflectors, guard rails seen end-on) are not used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .auto import AutoCalibration, calibrate_from_lane_lines
from .lane_markings import LaneLine, Segments, dash_comb, detect_marking_segments, group_lane_lines, road_vanishing_point

SOLID_MIN_PX = 300.0
MIN_DASHES = 3


@dataclass(frozen=True)
class ImageCalibration:
    """Everything found: the segments, the vanishing point and its inliers, the lane lines used, the calibration."""

    segments: Segments
    vanishing_point: np.ndarray
    inliers: np.ndarray
    lines: list  # [LaneLine] used (pieces reduced to the dashes for dashed lines)
    dashed: list  # [bool] per line
    result: AutoCalibration


def calibrate_image(image: np.ndarray, mask: np.ndarray | None = None, *, lane_width: float = 3.5, dash=(3.0, 6.0),
                    seed: int = 0, principal_point=None) -> ImageCalibration:
    """Calibrate from ``image`` (``(H, W, 3)`` BGR or ``(H, W)`` uint8) and an optional road ``mask`` (``(H, W)`` bool).

    Raises ValueError when too few markings are found (the message says what is missing).
    """
    h, w = np.asarray(image).shape[:2]
    pp = np.array([w / 2.0, h / 2.0]) if principal_point is None else np.asarray(principal_point, dtype=np.float64)
    seg = detect_marking_segments(image, mask)
    vp, inl = road_vanishing_point(seg, seed=seed, above_row=float(pp[1]))
    ratio = (dash[0] + dash[1]) / dash[0]
    grouped = group_lane_lines(seg.take(np.flatnonzero(inl)), vp)
    combs = [dash_comb(line, vp, period_ratio=ratio) for line in grouped]
    # dashed lines: combs of MIN_DASHES dashes or more; when there is none, of two (a short view of the road)
    need = MIN_DASHES if any(len(c) >= MIN_DASHES for c in combs) else 2
    lines, dashed = [], []
    for line, comb in zip(grouped, combs):
        if len(comb) >= need:
            lines.append(LaneLine(line.angle, line.line, line.segments.take(comb)))
            dashed.append(True)
        elif line.segments.lengths.max() >= SOLID_MIN_PX:
            long = np.flatnonzero(line.segments.lengths >= SOLID_MIN_PX)
            lines.append(LaneLine(line.angle, line.line, line.segments.take(long)))
            dashed.append(False)
    if not any(dashed):
        raise ValueError(f"no dashed lane line found among {len(seg)} marking segments "
                         f"({int(inl.sum())} pointing at the vanishing point ({vp[0]:.1f}, {vp[1]:.1f}))")
    result = calibrate_from_lane_lines(vp, [ln.segments.ends for ln in lines], dashed, (w, h), lane_width=lane_width,
                                       dash=dash, principal_point=pp)
    return ImageCalibration(seg, vp, inl, lines, dashed, result)
