"""Training targets at output stride 4 (NumPy only).

Per image, for up to ``max_objects`` vehicles:

- ``heatmap (C, h, w)``: a Gaussian splat per object at its centroid cell in
  its class channel (overlaps merged by maximum), peak exactly 1;
- ``ind (K,)``: flattened cell index ``y * w + x``; ``mask (K,)``: 1 for real objects;
- ``offset (K, 2)``: centroid / stride minus its cell (in cells, [0, 1));
- ``vertex (K, 16)``: the 8 vertices in input pixels divided by the input size (``(W, H)``);
- ``size (K, 3)``: l, w, h in metres; ``cls (K,)``;
- ``base_point (K, 2)`` input pixels (vertex 1) and ``perspective (K,)`` signs, for the reprojection loss;
- ``base (K, 2)``: the projection of the bottom face's centre minus the centroid, in cells (the optional
  ``base`` head's target): the crossing of the projected bottom face's diagonals, exact under perspective
  (a projective map keeps the crossing of a rectangle's diagonals, its centre);
- ``visibility (K,)``: the fraction of the object's pixels not hidden (the label's ``visibility``; 1 where the
  labels carry none), for the loss's ``occlusion_weight``;
- ``ignore (h, w)``: 1 in the cells that the sample's ignore regions (``Sample.ignore2d``, mapped to the input
  by ``A``) touch, else 0: the heatmap loss counts no negative there, in any class (a pseudo-labelled frame's
  doubtful detections: vehicles perhaps, to be neither learned nor unlearned).

Gaussian radius. CenterNet's ``gaussian_radius`` is meant to give the
largest centre displacement ``r`` for which a box of the object's size still
overlaps the truth by ``min_overlap`` in CornerNet's three cases, but its
code divides the quadratic roots wrongly (it is known to over-estimate
for two of the cases). The roots are solved here as derived:

1. one corner inside, one outside: ``r^2 - (h + w) r + h w (1 - o) / (1 + o) = 0``;
2. both corners inside (smaller box): ``4 r^2 - 2 (h + w) r + (1 - o) h w = 0``;
3. both corners outside (larger box): ``4 o r^2 + 2 o (h + w) r + (o - 1) h w = 0``;

and the radius is the smallest admissible root (floored, at least 0), with
CenterNet's ``sigma = (2 r + 1) / 6``. ``h, w`` are the object's 2D box
(the enclosing rectangle of its 8 vertices) in output cells.
"""
from __future__ import annotations

import math

import numpy as np

from ..constants import OUTPUT_STRIDE
from ..geometry import bottom_center_2d
from .sample import Sample
from .transforms import apply_homography

STRIDE = OUTPUT_STRIDE  # the name this module has always exported


def gaussian_radius(height: float, width: float, min_overlap: float = 0.7) -> float:
    """Largest centre displacement (cells) keeping IoU >= ``min_overlap`` (see the module doc)."""
    h, w, o = float(height), float(width), float(min_overlap)
    s = h + w
    r1 = (s - math.sqrt(max(s * s - 4 * h * w * (1 - o) / (1 + o), 0.0))) / 2
    r2 = (2 * s - math.sqrt(max(4 * s * s - 16 * (1 - o) * h * w, 0.0))) / 8
    r3 = (-2 * o * s + math.sqrt(max(4 * o * o * s * s - 16 * o * (o - 1) * h * w, 0.0))) / (8 * o)
    return max(0.0, min(r1, r2, r3))


def draw_gaussian(heatmap: np.ndarray, center: tuple[int, int], radius: int) -> None:
    """Max-merge a Gaussian of ``radius`` cells (sigma = (2r + 1) / 6) at integer ``center (x, y)`` into ``heatmap (h, w)``."""
    d = 2 * radius + 1
    sigma = d / 6.0
    ys, xs = np.ogrid[-radius:radius + 1, -radius:radius + 1]
    g = np.exp(-(xs * xs + ys * ys) / (2 * sigma * sigma))
    x, y = center
    h, w = heatmap.shape
    left, right = min(x, radius), min(w - x, radius + 1)
    top, bottom = min(y, radius), min(h - y, radius + 1)
    if right <= -left or bottom <= -top:
        return
    region = heatmap[y - top:y + bottom, x - left:x + right]
    patch = g[radius - top:radius + bottom, radius - left:radius + right]
    np.maximum(region, patch, out=region)


def ignore_cells(sample: Sample, cells_size) -> np.ndarray:
    """``(h, w)`` float32: 1 in every output cell that an ignore region of ``sample`` touches (see the module doc).

    Each region's corners (original px) go through ``sample.A`` to the input's pixels and the cells of their
    enclosing rectangle, clipped to the map, are marked (the whole quadrilateral when ``A`` is projective).
    """
    w, h = cells_size
    out = np.zeros((h, w), dtype=np.float32)
    if sample.ignore2d is None or not len(sample.ignore2d):
        return out
    r = np.asarray(sample.ignore2d, dtype=np.float64).reshape(-1, 4)
    corners = np.stack([r[:, [0, 1]], r[:, [2, 1]], r[:, [2, 3]], r[:, [0, 3]]], axis=1)    # (M, 4, 2)
    mapped = apply_homography(sample.A, corners) / STRIDE                                   # (M, 4, 2) cells
    lo = np.clip(np.floor(mapped.min(1)), 0, [w, h]).astype(np.int64)
    hi = np.clip(np.ceil(mapped.max(1)), 0, [w, h]).astype(np.int64)                       # exclusive
    for (x0, y0), (x1, y1) in zip(lo, hi):
        out[y0:y1, x0:x1] = 1.0
    return out


def encode_targets(sample: Sample, num_classes: int = 3, max_objects: int = 128, min_overlap: float = 0.7) -> dict:
    """Targets of a sample already at the network's input size (see the module doc).

    Objects whose centroid falls outside the output map are left out; the
    number of objects kept is ``mask.sum()``.
    """
    W, H = sample.size
    if W % STRIDE or H % STRIDE:
        raise ValueError(f"input size {W}x{H} must be divisible by the stride {STRIDE}")
    w, h = W // STRIDE, H // STRIDE
    t = {
        "heatmap": np.zeros((num_classes, h, w), dtype=np.float32),
        "ind": np.zeros(max_objects, dtype=np.int64),
        "mask": np.zeros(max_objects, dtype=np.float32),
        "cls": np.zeros(max_objects, dtype=np.int64),
        "offset": np.zeros((max_objects, 2), dtype=np.float32),
        "vertex": np.zeros((max_objects, 16), dtype=np.float32),
        "size": np.zeros((max_objects, 3), dtype=np.float32),
        "base_point": np.zeros((max_objects, 2), dtype=np.float32),
        "perspective": np.ones(max_objects, dtype=np.float32),
        "base": np.zeros((max_objects, 2), dtype=np.float32),
        "visibility": np.ones(max_objects, dtype=np.float32),
        "ignore": ignore_cells(sample, (w, h)),
    }
    c = sample.centroid2d / STRIDE
    cells = np.floor(c).astype(np.int64)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h) & (sample.cls < num_classes)
    base = (bottom_center_2d(sample.vertex2d) - sample.centroid2d) / STRIDE
    k = 0
    for i in np.flatnonzero(inside):
        if k >= max_objects:
            break
        lo, hi = sample.vertex2d[i].min(0) / STRIDE, sample.vertex2d[i].max(0) / STRIDE
        radius = int(gaussian_radius(hi[1] - lo[1], hi[0] - lo[0], min_overlap))
        cx, cy = int(cells[i, 0]), int(cells[i, 1])
        draw_gaussian(t["heatmap"][sample.cls[i]], (cx, cy), radius)
        t["ind"][k] = cy * w + cx
        t["mask"][k] = 1.0
        t["cls"][k] = sample.cls[i]
        t["offset"][k] = c[i] - cells[i]
        t["vertex"][k] = (sample.vertex2d[i] / np.array([W, H])).reshape(16)
        t["size"][k] = sample.dims[i]
        t["base_point"][k] = sample.vertex2d[i, 1]
        t["perspective"][k] = sample.perspective[i]
        t["base"][k] = base[i]
        if sample.visibility is not None:
            t["visibility"][k] = sample.visibility[i]
        k += 1
    return t
