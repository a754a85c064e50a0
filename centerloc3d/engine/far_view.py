"""A second, zoomed view of the far part of the image (``eval.far_view``; not the paper's).

At 100-120 m along scene A's road one row of the 640x320 input spans about
1.2 m of road, and the network places the cars it finds there about 0.7-0.9 m
off (0.2-0.3 m at 40-80 m): too coarse for 3D IoU 0.5 with a 4 m car. The
far view runs the same network a second time on a window of the ORIGINAL
frame around the far part of the road (``crop``, fractions of the image,
resized to the same input size: a window 1 / 1.5 of the main view's width
and height sees the far cars 1.5x larger), decodes it with that
window's own camera matrix (exact: a crop and a resize are a pixel map, see
:func:`~centerloc3d.data.transforms.input_matrix`), and merges:

- the main view keeps its detections nearer than ``from_m`` + ``margin_m``;
- the far view keeps its detections at ``from_m`` - ``margin_m`` or farther whose
  3D box projects wholly inside its window (a vehicle its window cuts is the
  main view's);
- where a kept detection of one view overlaps one of the other on the road
  (bird's-eye IoU above ``overlap_iou``), the one whose view owns the distance
  of the pair's mean centre (the far view from ``from_m`` on) stays.

On scene A's synthetic validation frames a 1.5x window from 90 m finds 75 %
of the cars at 100-120 m at 3D IoU 0.5 instead of 51 % (a 2x window, outside
the scales the network was trained on, puts boxes on nothing); on its real
frames it places the three cars there 1-2 m too near (docs/synthetic_to_real.md,
"A zoomed second view of the far road").

Distances are those of the detection's centre from the camera's foot, read off
``P`` (:func:`~centerloc3d.geometry.road_frame.distance_from_foot`), so the rule holds for any calibration's world frame.

The far view's ``vertex2d`` are the projections of its decoded 3D boxes, not
the vertex head's output: that head regresses absolute input positions
(normalised by the input size), which it learned on the main view's framing,
and in a zoomed window they come out shifted off the vehicles (by 20-90 px
of a 1920x1080 frame at 80-120 m on scene A; the decoded centroid and box
stay on them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..decode import Detections
from ..geometry.road_frame import distance_from_foot
from ..metrics.iou import iou_bev

KEYS = ("crop", "from_m", "margin_m", "overlap_iou")


@dataclass(frozen=True)
class FarView:
    """Where the far view looks and from which distance its detections replace the main view's.

    Attributes:
        crop: ``(left, top, right, bottom)`` fractions of the original image (see
            :func:`~centerloc3d.data.transforms.crop_box`).
        from_m: distance from the camera's foot (m) at and beyond which the far view's detections are kept.
        margin_m: both views keep their detections this far (m) across ``from_m``; pairs there are resolved
            by the overlap rule.
        overlap_iou: a detection of one view whose bird's-eye IoU with one of the other is above this is the
            same vehicle.
    """

    crop: tuple[float, float, float, float]
    from_m: float
    margin_m: float = 5.0
    overlap_iou: float = 0.1

    def __post_init__(self):
        crop = tuple(float(v) for v in self.crop)
        if len(crop) != 4 or not (0.0 <= crop[0] < crop[2] <= 1.0 and 0.0 <= crop[1] < crop[3] <= 1.0):
            raise ValueError(f"eval.far_view.crop must be (left, top, right, bottom) fractions with "
                             f"0 <= left < right <= 1 and 0 <= top < bottom <= 1, got {self.crop}")
        object.__setattr__(self, "crop", crop)
        for name, low in (("from_m", 0.0), ("margin_m", 0.0), ("overlap_iou", 0.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < low:
                raise ValueError(f"eval.far_view.{name} must be a finite number >= {low}, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.overlap_iou >= 1.0:
            raise ValueError(f"eval.far_view.overlap_iou must be below 1, got {self.overlap_iou}")

    @classmethod
    def from_config(cls, cfg) -> "FarView | None":
        """The far view of an ``eval.far_view`` mapping, or None for None / absent."""
        if cfg is None:
            return None
        if not isinstance(cfg, dict):
            raise ValueError(f"eval.far_view must be a mapping with {', '.join(KEYS)}, got {cfg!r}")
        unknown = sorted(set(cfg) - set(KEYS))
        if unknown:
            raise ValueError(f"eval.far_view: unknown key(s) {', '.join(unknown)} (keys: {', '.join(KEYS)})")
        for key in ("crop", "from_m"):
            if key not in cfg:
                raise ValueError(f"eval.far_view: missing key {key!r}")
        if not isinstance(cfg["crop"], (list, tuple)):
            raise ValueError(f"eval.far_view.crop must be a list of 4 fractions, got {cfg['crop']!r}")
        return cls(**cfg)

    def to_config(self) -> dict:
        return {"crop": list(self.crop), "from_m": self.from_m, "margin_m": self.margin_m,
                "overlap_iou": self.overlap_iou}


def with_projected_boxes(det: Detections, P) -> Detections:
    """``det`` with ``vertex2d`` replaced by its 3D boxes projected through ``P (3, 4)`` (original pixels)."""
    out = det.select(np.arange(len(det)))
    out.vertex2d = det.projected_vertices(P)  # (0, 8, 2) when there are none
    return out


def inside_window(det: Detections, window) -> np.ndarray:
    """``(N,)`` whether all 8 ``vertex2d`` of each detection lie in ``window`` ``(x0, y0, x1, y1)`` (original pixels)."""
    uv = det.vertex2d.reshape(-1, 8, 2)
    x0, y0, x1, y1 = window
    return ((uv[..., 0] >= x0) & (uv[..., 0] <= x1) & (uv[..., 1] >= y0) & (uv[..., 1] <= y1)).all(axis=1)


def _concat(parts: list[Detections]) -> Detections:
    names = parts[0].class_names
    fields = ("cls", "score", "centroid2d", "vertex2d", "dims", "center3d", "box3d")
    return Detections(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields}, class_names=names)


def merge_views(main: Detections, far: Detections, P, window, view: FarView) -> Detections:
    """One image's detections from its main view and its far view, by the rule of this module.

    Args:
        main, far: the two views' detections of the same image (original pixels, world metres).
        P: ``(3, 4)`` the original image's camera.
        window: ``(x0, y0, x1, y1)`` the far view's window in original pixels.
        view: the far view's settings.

    Returns:
        The merged detections, sorted by descending score.
    """
    dist = lambda d: distance_from_foot(P, d.center3d)
    near_kept = main.select(dist(main) < view.from_m + view.margin_m)
    far = with_projected_boxes(far, P)  # once: the window test and the output both use them
    far_kept = far.select((dist(far) >= view.from_m - view.margin_m) & inside_window(far, window))
    if len(near_kept) and len(far_kept):
        iou = iou_bev(near_kept.box3d, far_kept.box3d)
        mid = distance_from_foot(P, (near_kept.center3d[:, None, :2] + far_kept.center3d[None, :, :2]) / 2)
        same = iou > view.overlap_iou
        far_owns = mid >= view.from_m
        drop_near = (same & far_owns).any(axis=1)
        drop_far = (same & ~far_owns).any(axis=0)
        near_kept, far_kept = near_kept.select(~drop_near), far_kept.select(~drop_far)
    merged = _concat([near_kept, far_kept])
    return merged.select(np.argsort(-merged.score, kind="stable"))
