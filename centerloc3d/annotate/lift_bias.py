"""How far :mod:`centerloc3d.annotate.lift`'s boxes are from the truth: the lift applied to exact silhouettes.

A lifted box assumes that the rectangle drawn around a vehicle is the rectangle
of its 3D box's projection. A real car is not its box: bumpers stand above the
road, the roof is shorter and narrower than the body, so the car's silhouette
is smaller than its box's projection, mostly at the top and bottom. The lift
then puts the box farther along the road and (``fit_scale``) makes it smaller
than the car's true (tight) box. This module measures that on generated
frames, where the truth is exact: each vehicle's silhouette rectangle (the
instance mask of ``simgen generate --masks``) is lifted as a hand-drawn box
would be and compared with its label. Vehicles cut by another vehicle or by
the image border are left out (the silhouette of a partly hidden vehicle is
not its rectangle).

For the box-shaped style the silhouette is the projected box, and the lift
comes back close to the label (what remains: the car's own proportions
against the scaled mean size's, and the 0.02 steps of ``fit_scale``); for
shaped vehicles the error is the proxy's own bias, the one a by-eye rectangle
of a real car of that shape carries. Instance ``k`` of a mask is the
annotation's object ``k - 1`` (as :mod:`simgen` writes them).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

# a silhouette whose rectangle's left or right edge is this far (px) inside the projected box's is taken as cut
# by an occluder; the sides of a car's box are its body's sides, so an uncut one is within a pixel or two
SIDE_TOLERANCE_PX = 3.0


def silhouette_rectangles(mask: np.ndarray, count: int) -> np.ndarray:
    """``(count, 4)`` rectangles ``(x1, y1, x2, y2)`` (px, x2 / y2 one past the last pixel) of instances 1..count of
    a 16-bit instance mask ``(H, W)``; NaN rows for instances with no pixel."""
    out = np.full((count, 4), np.nan)
    ys, xs = np.nonzero((mask > 0) & (mask <= count))
    ids = mask[ys, xs].astype(np.int64) - 1
    for k in np.unique(ids):
        sel = ids == k
        out[k] = (xs[sel].min(), ys[sel].min(), xs[sel].max() + 1, ys[sel].max() + 1)
    return out


def lift_errors(root, vehicle_type: str = "Car", fit_scale: bool = True, min_pixels: int = 50) -> np.ndarray:
    """The lift's error on the whole, uncut vehicles of ``vehicle_type`` in a generated SVLD-3D root with ``Masks/``.

    Returns ``(N, 5)`` rows ``(y_true, along_error, across_error, length_ratio, height_ratio)``: the label's
    distance along the road (m), the lifted box's centre minus the label's along (y) and across (x) the road
    (m), and the lifted box's length and height over the label's.
    """
    from PIL import Image

    from ..geometry import boxes_from_vertices
    from ..io.svld3d import annotation_cameras, read_annotation
    from .lift import lift_frame

    root = Path(root)
    masks = root / "Masks"
    if not masks.is_dir():
        raise FileNotFoundError(f"{masks}: no instance masks (generate the frames with `simgen generate --masks`)")
    rows, camera_of = [], annotation_cameras(root)
    for xml in sorted((root / "Annotations").glob("*.xml")):
        ann = read_annotation(xml)
        camera = camera_of(ann)
        mask = np.asarray(Image.open(masks / f"{xml.stem}.png"))
        rects = silhouette_rectangles(mask, len(ann.objects))
        w, h = ann.size[:2]
        for obj, rect in zip(ann.objects, rects):
            if obj.type != vehicle_type or np.isnan(rect).any():
                continue
            uv = camera.project(obj.vertex3d)
            box = np.array([*uv.min(0), *uv.max(0)])
            whole = box[0] >= 0 and box[1] >= 0 and box[2] <= w and box[3] <= h
            uncut = abs(rect[0] - box[0]) <= SIDE_TOLERANCE_PX and abs(rect[2] - box[2]) <= SIDE_TOLERANCE_PX
            if not (whole and uncut) or (rect[2] - rect[0]) * (rect[3] - rect[1]) < min_pixels:
                continue
            lifted = lift_frame(camera, [rect], [obj.type], fit_scale=fit_scale)[0]
            est, true = boxes_from_vertices(np.stack([lifted.vertex3d, obj.vertex3d]))
            rows.append((true[1], est[1] - true[1], est[0] - true[0], est[3] / true[3], est[5] / true[5]))
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def summarise(errors: np.ndarray, bands=((0, 50), (50, 80), (80, 120), (120, 250))) -> list[dict]:
    """Per distance band (m along the road): count and medians of :func:`lift_errors`' columns."""
    out = []
    for lo, hi in bands:
        sel = errors[(errors[:, 0] >= lo) & (errors[:, 0] < hi)]
        if len(sel):
            med = np.median(sel, axis=0)
            out.append({"band_m": (lo, hi), "n": int(len(sel)), "along_m": float(med[1]), "across_m": float(med[2]),
                        "length_ratio": float(med[3]), "height_ratio": float(med[4])})
    return out
