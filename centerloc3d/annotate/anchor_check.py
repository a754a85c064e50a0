"""Which size-calibration anchor puts image-sized boxes where a camera's official labels are: a label-only check.

An official SVLD-3D label holds two things drawn on the same car: the rectangle
around it (``bbox2d``) and the 3D box LabelImg-3D fitted to it (its centroid,
vertices and size). On scene A's camera the fitted boxes are bigger than the
cars look under the calibration (docs/synthetic_to_real.md, "Sizes calibrated
to the camera"), and a network trained on synthetic frames decodes a real car
about as big as it looks: as big as its rectangle lifted with ``fit_scale``
(:func:`centerloc3d.annotate.lift.lift_frame`). ``centerloc3d calibrate-sizes``
maps the decoded sizes to the labels' mean; where the calibrated box then
stands is ``eval.size_anchor`` (:func:`centerloc3d.geometry.scale_boxes`).

:func:`anchor_check` runs that chain on the labels alone, no image and no
network: each car's rectangle lifted (the stand-in for a decoded box), its
size calibrated with the factors ``mean(labels) / mean(lifted)``, placed by
each anchor, and compared with the car's own label (3D IoU, offset along the
road). ``scripts/size_anchor.py`` prints it for an official list.
"""
from __future__ import annotations

import numpy as np

from ..constants import SIZE_ANCHORS


def label_boxes(camera, objects) -> np.ndarray:
    """``(N, 7)`` boxes ``(x, y, z, l, w, h, yaw)`` of labels, as the evaluation takes them
    (:func:`centerloc3d.engine.evaluate.truth_of`): their ``vertex3d`` where they have it, else (official lists) the
    box built on their base point (:func:`~centerloc3d.geometry.box_from_base_point`)."""
    from ..geometry import box_from_base_point, boxes_from_vertices

    vertices = [np.asarray(o.vertex3d, dtype=np.float64) if o.vertex3d is not None
                else box_from_base_point(camera, o.base_point, o.dims, o.perspective) for o in objects]
    return boxes_from_vertices(np.stack(vertices)).reshape(-1, 7) if vertices else np.zeros((0, 7))


def calibrated_boxes(camera, boxes: np.ndarray, factors, anchor: str) -> np.ndarray:
    """``(N, 7)`` road-aligned ``boxes (N, 7)`` sized by ``factors (3,)`` (l, w, h) and placed by ``anchor``
    (:func:`~centerloc3d.geometry.scale_boxes`: ``'bottom'`` keeps the bottom face's centre, ``'centroid'`` the 2D
    centroid, back-projected at the new half height): what ``calibrate-sizes`` does to a decoded box."""
    from ..geometry import project_points, scale_boxes

    centre, dims, _, _ = scale_boxes(camera.P, project_points(camera.P, boxes[:, :3]), boxes[:, :3], boxes[:, 3:6],
                                     np.broadcast_to(np.asarray(factors, dtype=np.float64), boxes[:, 3:6].shape), anchor)
    return np.concatenate([centre, dims, boxes[:, 6:]], 1)


def anchor_check(camera, objects, vehicle_type: str = "Car") -> dict:
    """The calibration chain on the labels of ``objects`` (one camera's :class:`~centerloc3d.io.svld3d.ObjectLabel`)
    of ``vehicle_type``.

    Returns ``{"range_m": (N,) distance of each label from the camera's foot (m), "labels": (N, 7) their boxes,
    "lifted": (N, 7) their rectangles lifted with fit_scale, "factors": (3,) (l, w, h) mean(labels) / mean(lifted),
    "raw" and each anchor of SIZE_ANCHORS: {"boxes": (N, 7), "iou": (N,) 3D IoU with the label, "along_m": (N,)
    centre minus the label's along the road (y, m)}}``. Raises ValueError without a label of the type.
    """
    from ..geometry import boxes_from_vertices
    from ..metrics.iou import iou3d
    from .lift import lift_frame

    chosen = [o for o in objects if o.type == vehicle_type]
    if not chosen:
        raise ValueError(f"no {vehicle_type} label to check")
    labels = label_boxes(camera, chosen)
    rects = [(x, y, x + w, y + h) for x, y, w, h in (np.asarray(o.bbox2d, dtype=np.float64) for o in chosen)]
    lifted_labels = lift_frame(camera, rects, [vehicle_type] * len(rects), fit_scale=True)
    lifted = boxes_from_vertices(np.stack([o.vertex3d for o in lifted_labels]))
    factors = labels[:, 3:6].mean(0) / lifted[:, 3:6].mean(0)

    def scored(boxes):
        return {"boxes": boxes, "iou": np.diag(iou3d(boxes, labels)), "along_m": boxes[:, 1] - labels[:, 1]}

    foot = camera.center[:2]
    out = {"range_m": np.hypot(*(labels[:, :2] - foot).T), "labels": labels, "lifted": lifted, "factors": factors,
           "raw": scored(lifted)}
    for anchor in SIZE_ANCHORS:
        out[anchor] = scored(calibrated_boxes(camera, lifted, factors, anchor))
    return out
