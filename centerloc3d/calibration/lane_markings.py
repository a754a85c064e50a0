"""Lane markings in one road image: bright elongated blobs, the road vanishing point, the lane lines.

* :func:`detect_marking_segments`: white top-hat of the grey image (bright
  structures thinner than ``tophat_px``), thresholded, inside the road mask;
  each 8-connected blob that is elongated (length >= ``min_length_px`` and
  >= ``min_elongation`` times its width) becomes a segment (its principal
  axis, OpenCV connected components + SVD).
* :func:`road_vanishing_point`: RANSAC over pairs of segments (explicit
  seed), a segment is an inlier when it points at the hypothesis within
  ``angle_tol_deg``; the score is the inliers' summed length; the winner is
  refined by length-weighted least squares on its inliers.
* :func:`group_lane_lines`: the inliers grouped by their direction from the
  vanishing point (1-D clustering of angles): one group per lane line, with
  its segments (dashes, or pieces of a solid line).

OpenCV is used here only; the geometry that follows (:mod:`.auto`) is NumPy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Segments:
    """Marking segments: ``ends (N, 2, 2)`` px, ``widths (N,)`` px (blob width), ``areas (N,)`` px, ``clipped_ends
    (N, 2)`` bool: that end of the blob lies at the edge of the mask or of the image (it is not the marking's own
    end; default all False); ``clipped (N,)``: either end is."""

    ends: np.ndarray
    widths: np.ndarray
    areas: np.ndarray
    clipped_ends: np.ndarray | None = None

    def __post_init__(self):
        if self.clipped_ends is None:
            object.__setattr__(self, "clipped_ends", np.zeros((len(self.widths), 2), dtype=bool))

    @property
    def clipped(self) -> np.ndarray:
        return self.clipped_ends.any(axis=1)

    @property
    def centres(self) -> np.ndarray:
        return self.ends.mean(axis=1)

    @property
    def lengths(self) -> np.ndarray:
        return np.linalg.norm(self.ends[:, 1] - self.ends[:, 0], axis=1)

    def take(self, idx) -> "Segments":
        return Segments(self.ends[idx], self.widths[idx], self.areas[idx], self.clipped_ends[idx])

    def __len__(self) -> int:
        return len(self.widths)


def detect_marking_segments(image: np.ndarray, mask: np.ndarray | None = None, *, tophat_px: int = 21,
                            threshold: float = 35.0, min_length_px: float = 12.0, min_elongation: float = 4.0,
                            min_area_px: int = 15) -> Segments:
    """Bright elongated blobs of ``image`` (``(H, W)`` grey or ``(H, W, 3)`` BGR uint8) inside ``mask`` (``(H, W)`` bool).

    Blobs are cut at the mask's edge and flagged ``clipped`` there (as are blobs touching the image's edge).
    A blob's segment spans its pixels of at least half its own contrast (the 90th percentile of its top-hat
    values): the fixed threshold makes blurred blobs longer than they are.
    """
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim != 2:
        raise ValueError(f"detect_marking_segments: image must be (H, W) or (H, W, 3), got {img.shape}")
    top = cv2.morphologyEx(img, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (tophat_px, tophat_px)))
    bw = top > threshold
    if mask is not None:
        if mask.shape != img.shape:
            raise ValueError(f"detect_marking_segments: mask shape {mask.shape} differs from the image's {img.shape}")
        mask = mask.astype(bool)
        bw &= mask
    inside = np.ones(img.shape, np.uint8) if mask is None else mask.astype(np.uint8)
    inside[[0, -1], :] = 0
    inside[:, [0, -1]] = 0
    edge = cv2.erode(inside, np.ones((5, 5), np.uint8)) == 0  # within 2 px of the mask's (or the image's) edge
    n, labels, stats, _ = cv2.connectedComponentsWithStats(bw.astype(np.uint8), connectivity=8)
    ends, widths, areas, clipped = [], [], [], []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        if area < min_area_px:
            continue
        ys, xs = np.nonzero(labels[y:y + h, x:x + w] == i)
        pts = np.column_stack([xs + x, ys + y]).astype(np.float64)
        c = pts.mean(axis=0)
        _, s, vt = np.linalg.svd(pts - c, full_matrices=False)
        proj = (pts - c) @ vt[0]
        v = top[ys + y, xs + x].astype(np.float64)  # the blob's extent at half its own contrast: a blurred
        keep = v >= 0.5 * np.percentile(v, 90)  # end is at the true end there
        if keep.sum() >= 3:
            proj = proj[keep]
        length = float(proj.max() - proj.min())
        width = float(4.0 * s[1] / math.sqrt(len(pts))) if len(s) > 1 else 0.0
        if length < min_length_px or length < min_elongation * max(width, 1.0):
            continue
        ends.append([c + proj.min() * vt[0], c + proj.max() * vt[0]])
        widths.append(width)
        areas.append(float(area))
        at_edge = edge[ys + y, xs + x]
        if at_edge.any():  # which end: the blob's pixels at the edge lie near it along the axis
            pe = ((pts - c) @ vt[0])[at_edge]
            lo, hi = proj.min(), proj.max()
            near = max(3.0, 0.1 * (hi - lo))
            clipped.append([bool(np.any(pe <= lo + near)), bool(np.any(pe >= hi - near))])
        else:
            clipped.append([False, False])
    return Segments(np.asarray(ends, dtype=np.float64).reshape(-1, 2, 2), np.asarray(widths), np.asarray(areas),
                    np.asarray(clipped, dtype=bool).reshape(-1, 2))


def _sines_to(vp: np.ndarray, seg: Segments) -> np.ndarray:
    """|sin| of the angle between each segment ``(N,)`` and the ray from its centre to ``vp (2,)``."""
    d = seg.ends[:, 1] - seg.ends[:, 0]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    r = vp[None] - seg.centres
    r = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-9)
    return np.abs(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0])


def _lines(seg: Segments) -> np.ndarray:
    a = np.concatenate([seg.ends[:, 0], np.ones((len(seg), 1))], axis=1)
    b = np.concatenate([seg.ends[:, 1], np.ones((len(seg), 1))], axis=1)
    return np.cross(a, b)


def _pointing(vp: np.ndarray, seg: Segments, tol: float, end_px: float) -> np.ndarray:
    """Segments ``(N,)`` pointing at ``vp``: angle within ``tol`` (its sine) or, for short segments whose direction
    is uncertain, ends within ``end_px`` of the ray from the segment's centre to ``vp``."""
    s = _sines_to(vp, seg)
    return (s < tol) | (s * 0.5 * seg.lengths < end_px)


WCAP = 1e9


def road_vanishing_point(seg: Segments, *, seed: int = 0, iterations: int = 2000, angle_tol_deg: float = 1.0,
                         end_px: float = 1.5, cauchy_px: float = 3.0, above_row: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC road vanishing point ``(2,)`` px and the inlier mask ``(N,)`` of ``seg``.

    Hypotheses are scored, and the winner refined, with the segments that
    point at them within ``angle_tol_deg``; the refinement is least squares of
    the distances (px) of the vanishing point from the inliers' lines,
    length-weighted and robust (Cauchy, scale ``cauchy_px``: a guard rail
    bent by the lens or a curb off the road plane does not pull it); the returned inliers add the
    short segments whose ends lie within ``end_px`` of the ray from their
    centre to the vanishing point (the direction of a 30 px dash is
    uncertain by several degrees; it still belongs to its lane line).
    ``above_row``: keep only hypotheses above that image row (a camera
    looking down sees the road vanish above the principal point).
    Raises ValueError with fewer than two segments or no hypothesis.
    """
    n = len(seg)
    if n < 2:
        raise ValueError(f"road_vanishing_point: {n} marking segment(s) found, at least 2 are needed")
    rng = np.random.default_rng(seed)
    L = _lines(seg)
    weights = seg.lengths
    tol = math.sin(math.radians(angle_tol_deg))
    p = weights / weights.sum()
    best, best_score = None, -1.0
    for _ in range(iterations):
        i, j = rng.choice(n, size=2, replace=False, p=p)
        x = np.cross(L[i], L[j])
        norm = float(np.linalg.norm(x))
        if norm == 0.0 or abs(x[2]) < 1e-12 * norm:  # the same line twice, or parallel lines
            continue
        vp = x[:2] / x[2]
        if above_row is not None and vp[1] >= above_row:
            continue
        inl = _sines_to(vp, seg) < tol
        score = float(weights[inl].sum())
        if score > best_score:
            best, best_score = vp, score
    if best is None:
        raise ValueError("road_vanishing_point: no admissible intersection of the marking segments")
    inl = _sines_to(best, seg) < tol
    for _ in range(3):  # robust length-weighted least squares on the inliers, then re-select them
        if inl.sum() < 2:
            break
        Ln = L[inl] / np.linalg.norm(L[inl, :2], axis=1, keepdims=True)
        vp = best
        for _ in range(20):  # Cauchy weights on the distance (px) of the vanishing point from each line
            d = Ln[:, :2] @ vp + Ln[:, 2]
            w = np.sqrt(np.minimum(weights[inl], WCAP) / (1.0 + (d / cauchy_px) ** 2))[:, None]
            new = np.linalg.lstsq(Ln[:, :2] * w, -Ln[:, 2:] * w, rcond=None)[0].ravel()
            if not np.all(np.isfinite(new)):
                break
            done = np.linalg.norm(new - vp) < 1e-3
            vp = new
            if done:
                break
        if np.all(np.isfinite(vp)):
            best = vp
        inl = _sines_to(best, seg) < tol
    return best, _pointing(best, seg, tol, end_px)


@dataclass(frozen=True)
class LaneLine:
    """A lane line through the vanishing point: its angle (rad, direction from the vp), line ``(3,)``, its segments."""

    angle: float
    line: np.ndarray
    segments: Segments

    @property
    def dashed(self) -> bool:
        """Three or more pieces: a dashed line (a solid line is found in one or two long pieces)."""
        return len(self.segments) >= 3


def group_lane_lines(seg: Segments, vp, *, gap_deg: float = 0.6, min_total_px: float = 60.0) -> list[LaneLine]:
    """Group segments pointing at ``vp`` (``(2,)`` px) into lane lines, ordered by angle (left to right at the bottom)."""
    vp = np.asarray(vp, dtype=np.float64).reshape(2)
    r = seg.centres - vp[None]
    ang = np.arctan2(r[:, 0], r[:, 1])  # 0 straight down from the vp, positive toward +u
    order = np.argsort(ang)
    groups, current = [], [order[0]] if len(order) else []
    for a, b in zip(order[:-1], order[1:]):
        if ang[b] - ang[a] > math.radians(gap_deg):
            groups.append(current)
            current = []
        current.append(b)
    if current:
        groups.append(current)
    lines = []
    for g in groups:
        g = np.asarray(g)
        part = seg.take(g)
        if part.lengths.sum() < min_total_px:
            continue
        a = float(np.average(ang[g], weights=part.lengths))
        far = vp + np.array([math.sin(a), math.cos(a)]) * 1000.0
        lines.append(LaneLine(a, np.cross(np.append(vp, 1.0), np.append(far, 1.0)), part))
    return lines


def dash_comb(line: LaneLine, vp, *, period_ratio: float = 3.0, ratio_tol: float = 0.2, span_tol: float = 0.35,
              phase_tol: float = 0.15, return_steps: bool = False):
    """Indices of the pieces of ``line`` that form a regular dash pattern (empty when none of 2 or more does).

    Along a road-parallel line the inverse image distance to the vanishing
    point, ``t = 1 / |p - vp|``, is affine in the road distance: dashes of one
    length have equal ``t``-spans and start at equal ``t``-steps. A pattern is
    a span ``sigma`` and a step ``p`` with ``p / sigma`` within ``ratio_tol``
    (relative) of ``period_ratio`` = (LENGTH + GAP) / LENGTH; a piece belongs
    to it when its span is within ``span_tol`` of ``sigma`` and its start
    within ``phase_tol * p`` of a whole number of steps. Hypotheses from every
    pair of pieces (steps of 1-3 periods); the longest pieces in all (pixels:
    real dashes, not the small fragments of posts and reflectors) win, then
    the least phase error. A pattern with pieces of its span between its
    steps (half as many as its gaps, or more) is refused: a line of equal
    dashes and gaps, e.g. 1.5 m + 1.5 m, seen every other dash.

    With ``return_steps`` returns ``(indices, steps)``: the whole number of
    periods of each piece from the first one.
    """
    vp = np.asarray(vp, dtype=np.float64).reshape(2)
    s = np.linalg.norm(line.segments.ends - vp[None, None], axis=2)
    t = np.sort(1.0 / np.maximum(s, 1e-9), axis=1)
    spans, starts = t[:, 1] - t[:, 0], t[:, 0]
    px = line.segments.lengths
    n = len(spans)
    best, best_steps, best_key = np.zeros(0, dtype=int), np.zeros(0, dtype=int), (0.0, 0.0)
    for i in range(n):
        for j in range(n):
            if j == i or starts[j] <= starts[i] or not (1 - span_tol < spans[j] / spans[i] < 1 / (1 - span_tol)):
                continue
            sigma = 0.5 * (spans[i] + spans[j])
            for m in (1, 2, 3):
                p = (starts[j] - starts[i]) / m
                if abs(p / sigma / period_ratio - 1.0) > ratio_tol:
                    continue
                k = (starts - starts[i]) / p
                phase = np.abs(k - np.round(k))
                same = np.abs(spans / sigma - 1.0) < span_tol
                ok = (phase < phase_tol) & same
                # one piece per step
                steps = np.round(k[ok]).astype(int)
                if ok.sum() < 2 or len(np.unique(steps)) != len(steps):
                    continue
                inside = same & ~ok & (starts > starts[ok].min()) & (starts < starts[ok].max())
                if inside.sum() >= max(1.0, 0.5 * (ok.sum() - 1)):
                    continue  # dashes like these between the steps: the pattern is not this one (a finer one)
                key = (float(px[ok].sum()), -float(phase[ok].sum()))
                if key > best_key:
                    best, best_steps, best_key = np.flatnonzero(ok), steps - steps.min(), key
    return (best, best_steps) if return_steps else best
