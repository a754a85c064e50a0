"""Detections against hand-drawn 2D boxes with ignore regions: vehicles found, detections on nothing.

For real frames labelled only roughly (boxes drawn by eye around each moving
vehicle, parked or unsure ones marked ``ignore``; e.g.
``scenes/labels/A_real_frames_2d.yaml``). Per frame, detections are taken by
decreasing score: one whose rectangle has IoU >= ``iou`` with a vehicle not
yet found finds it; otherwise one overlapping an ignore box (IoU >= ``ignore_iou``)
or a vehicle already found (IoU >= ``iou``, a duplicate) is not counted, and
any other is a false positive. Rectangles are ``(x1, y1, x2, y2)`` pixels.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .iou import iou2d


def _xywh(rects) -> np.ndarray:
    r = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    if np.any(r[:, 2] < r[:, 0]) or np.any(r[:, 3] < r[:, 1]):
        raise ValueError(f"rectangles must be (x1, y1, x2, y2) with x2 >= x1 and y2 >= y1, got {r.tolist()[:3]}")
    return np.concatenate([r[:, :2], r[:, 2:] - r[:, :2]], 1)


def match_hand_boxes(detections, scores, vehicles, ignore=(), iou: float = 0.5, ignore_iou: float = 0.3) -> dict:
    """``{"vehicles", "found", "false_positives", "found_index", "pairs"}`` of one frame; ``pairs``: ``(vehicle,
    detection)`` indices of each vehicle found, in the order found.

    Args:
        detections: ``(N, 4)`` detection rectangles (px).
        scores: ``(N,)`` their scores (higher first).
        vehicles: ``(M, 4)`` hand-drawn vehicle rectangles.
        ignore: ``(K, 4)`` rectangles where a detection counts neither way.
        iou, ignore_iou: the IoU that finds a vehicle, and the IoU with an ignore box that excuses a detection.
    """
    det, veh, ign = _xywh(detections), _xywh(vehicles), _xywh(ignore)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(scores) != len(det):
        raise ValueError(f"{len(scores)} scores for {len(det)} detections")
    with_vehicles = iou2d(det, veh) if len(veh) and len(det) else np.zeros((len(det), len(veh)))
    with_ignore = iou2d(det, ign) if len(ign) and len(det) else np.zeros((len(det), len(ign)))
    pairs: list[tuple[int, int]] = []  # (vehicle, detection) as found
    false_positives = 0
    for i in np.argsort(-scores, kind="stable"):
        found = [k for k, _ in pairs]
        free = [k for k in range(len(veh)) if k not in found]
        best = max(free, key=lambda k: with_vehicles[i, k], default=None)
        if best is not None and with_vehicles[i, best] >= iou:
            pairs.append((int(best), int(i)))
        elif not (np.any(with_ignore[i] >= ignore_iou) or any(with_vehicles[i, k] >= iou for k in found)):
            false_positives += 1
    return {"vehicles": len(veh), "found": len(pairs), "false_positives": false_positives,
            "found_index": sorted(k for k, _ in pairs), "pairs": pairs}


def read_hand_boxes(path) -> dict:
    """``{frame: {"vehicles": (M, 4), "types": [M], "ignore": (K, 4)}}`` from a YAML of hand-drawn boxes.

    Layout: ``frame: {vehicles: [[x1, y1, x2, y2, type], ...], ignore: [[x1, y1, x2, y2], ...]}``.
    """
    import yaml

    path = Path(path)
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping frame -> boxes")
    out = {}
    for frame, boxes in data.items():
        try:
            vehicles = [list(v) for v in boxes.get("vehicles", [])]
            rects = np.array([v[:4] for v in vehicles], dtype=np.float64).reshape(-1, 4)
            ignore = np.array(boxes.get("ignore", []), dtype=np.float64).reshape(-1, 4)
            _xywh(rects), _xywh(ignore)
        except (AttributeError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: field '{frame}': {exc}") from None
        out[str(frame)] = {"vehicles": rects, "types": [str(v[4]) if len(v) > 4 else "" for v in vehicles], "ignore": ignore}
    return out
