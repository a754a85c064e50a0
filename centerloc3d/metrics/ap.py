"""VOC-style average precision: matching detections to truths, precision/recall curves, AP.

Dataset input (:func:`evaluate_ap`): two lists of the same length, one entry
per image, each a dict of NumPy arrays:

- detections[i]: ``box_key`` -> ``(N_i, D)`` boxes, ``'scores'`` -> ``(N_i,)``,
  ``'cls'`` -> ``(N_i,)`` int class ids;
- truths[i]: ``box_key`` -> ``(M_i, D)``, ``'cls'`` -> ``(M_i,)`` (scores ignored).

``D`` is whatever ``iou_fn`` takes (7 for :func:`~.iou.iou3d`, 4 for
:func:`~.iou.iou2d`). A detection can only match a truth of its own class.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ._checks import as_vector

METHODS = ("11point", "all")


def average_precision(recall, precision, method: str = "11point") -> float:
    """Area under a precision/recall curve, VOC style.

    Args:
        recall: ``(N,)`` cumulative recall, detections sorted by descending score.
        precision: ``(N,)`` cumulative precision, same order.
        method: ``'11point'`` (VOC2007): mean over ``t in {0, 0.1, ..., 1}`` of
            the highest precision at recall >= t (0 where none); the thresholds
            are ``k / 10`` so that a recall of exactly ``3/10`` reaches ``t = 0.3``.
            ``'all'`` (VOC2010+): the precision envelope (running maximum from
            the right) summed over the recall steps.

    Returns:
        AP in [0, 1] (0 for empty curves).
    """
    rec = as_vector(recall, "recall").astype(np.float64)
    prec = as_vector(precision, "precision", len(rec)).astype(np.float64)
    if method == "11point":
        ap = 0.0
        for t in np.arange(11) / 10.0:
            sel = rec >= t
            ap += float(prec[sel].max()) if np.any(sel) else 0.0
        return ap / 11.0
    if method == "all":
        mrec = np.concatenate([[0.0], rec, [1.0]])
        mpre = np.concatenate([[0.0], prec, [0.0]])
        mpre = np.maximum.accumulate(mpre[::-1])[::-1]
        i = np.flatnonzero(mrec[1:] != mrec[:-1])
        return float(np.sum((mrec[i + 1] - mrec[i]) * mpre[i + 1]))
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def match_detections(scores, iou, threshold: float, one_to_one: bool = True):
    """Greedy matching of one image's detections to its truths.

    A detection is a candidate for the truth it overlaps most when that IoU
    *exceeds* ``threshold`` (strictly, as VOC's ``ovmax > ovthresh``).

    - ``one_to_one=True`` (VOC): detections in descending score (stable for
      ties); a detection whose best truth is still free takes it (TP), one
      whose best truth is taken is a duplicate (FP; VOC does not fall back to
      the second-best truth).
    - ``one_to_one=False`` (the official CenterLoc3D code's P_loc counting):
      every candidate is a TP matched to its best truth; truths may be reused.

    Args:
        scores: ``(N,)`` detection scores.
        iou: ``(N, M)`` IoU of detections (rows) with truths (columns).
        threshold: IoU threshold.
        one_to_one: see above.

    Returns:
        ``(tp (N,) bool, matched_gt (N,) int)`` in the input order; ``matched_gt`` is -1 for false positives.
    """
    s = as_vector(scores, "scores")
    ov = np.asarray(iou, dtype=np.float64)
    if ov.size == 0 and ov.ndim != 2:
        ov = ov.reshape(len(s), 0)
    if ov.ndim != 2 or ov.shape[0] != len(s):
        raise ValueError(f"iou must have shape ({len(s)}, M) for {len(s)} scores, got {ov.shape}")
    n, m = ov.shape
    tp = np.zeros(n, dtype=bool)
    matched = np.full(n, -1, dtype=np.int64)
    if n == 0 or m == 0:
        return tp, matched
    best = ov.argmax(1)
    cand = ov[np.arange(n), best] > threshold
    if not one_to_one:
        return cand, np.where(cand, best, -1)
    taken = np.zeros(m, dtype=bool)
    for i in np.argsort(-s, kind="stable"):
        if cand[i] and not taken[best[i]]:
            taken[best[i]] = True
            tp[i], matched[i] = True, best[i]
    return tp, matched


def _image_arrays(entry, box_key: str, with_scores: bool, name: str):
    try:
        boxes = np.asarray(entry[box_key], dtype=np.float64)
        cls = as_vector(entry["cls"], f"{name}['cls']").astype(np.int64)
        scores = as_vector(entry["scores"], f"{name}['scores']", len(cls)).astype(np.float64) if with_scores else None
    except KeyError as e:
        raise KeyError(f"{name} lacks key {e}; expected {box_key!r}, 'cls'" + (", 'scores'" if with_scores else "")) from None
    if boxes.size == 0:
        boxes = boxes.reshape(0, boxes.shape[-1] if boxes.ndim == 2 else 0)
    if boxes.ndim != 2 or len(boxes) != len(cls):
        raise ValueError(f"{name}[{box_key!r}] must have shape ({len(cls)}, D) to match 'cls', got {boxes.shape}")
    return boxes, scores, cls


def evaluate_ap(detections: Sequence[dict], truths: Sequence[dict], iou_fn: Callable | None = None,
                threshold: float = 0.5, method: str = "11point", *, box_key: str = "boxes",
                classes=None, ious: Sequence[np.ndarray] | None = None, one_to_one: bool = True) -> dict:
    """Per-class VOC AP over a dataset (see the module docstring for the input structure).

    Matching (:func:`match_detections`) is per image and per class; the
    detections of all images are then ranked together by descending score
    (stable: ties keep image order).

    Args:
        detections, truths: per-image dicts (same length).
        iou_fn: ``(boxes_det (N, D), boxes_gt (M, D)) -> (N, M)``, e.g. :func:`~.iou.iou3d`.
        threshold: IoU threshold (a match needs IoU > threshold).
        method: ``'11point'`` or ``'all'`` (:func:`average_precision`).
        box_key: key of the boxes in the dicts.
        classes: class ids to report; default every id in detections or truths.
        ious: optional precomputed per-image ``(N_i, M_i)`` IoU matrices (all
            classes), used instead of ``iou_fn``.
        one_to_one: VOC matching (True) or the official many-to-many counting.

    Returns:
        ``{cls: dict}`` with ``ap`` (float; NaN when the class has no truth),
        ``precision``, ``recall`` (``(K,)`` curves), ``tp``, ``fp`` (``(K,)``
        cumulative counts), ``scores`` (``(K,)`` sorted), ``det_index``
        (``(K, 2)`` image index and detection index in that image),
        ``matched_gt`` (``(K,)`` truth index in that image or -1), ``n_gt``, ``n_det``.
    """
    if len(detections) != len(truths):
        raise ValueError(f"detections and truths must have one entry per image, got {len(detections)} and {len(truths)}")
    if ious is None and iou_fn is None:
        raise ValueError("evaluate_ap needs iou_fn or precomputed ious")
    if ious is not None and len(ious) != len(truths):
        raise ValueError(f"ious must have one matrix per image ({len(truths)}), got {len(ious)}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    images = []
    for i, (det, gt) in enumerate(zip(detections, truths)):
        db, ds, dc = _image_arrays(det, box_key, True, f"detections[{i}]")
        gb, _, gc = _image_arrays(gt, box_key, False, f"truths[{i}]")
        if ious is not None:
            ov = np.asarray(ious[i], dtype=np.float64).reshape(len(dc), len(gc))
        elif len(dc) and len(gc):
            ov = np.asarray(iou_fn(db, gb), dtype=np.float64)
        else:
            ov = np.zeros((len(dc), len(gc)))
        images.append((ds, dc, gc, ov))
    if classes is None:
        found = [dc for _, dc, _, _ in images] + [gc for _, _, gc, _ in images]
        classes = np.unique(np.concatenate(found)) if found else np.zeros(0, np.int64)
    out = {}
    for c in (int(c) for c in classes):
        scores, det_index, matched, tps, n_gt = [], [], [], [], 0
        for i, (ds, dc, gc, ov) in enumerate(images):
            di, gi = np.flatnonzero(dc == c), np.flatnonzero(gc == c)
            n_gt += len(gi)
            if len(di) == 0:
                continue
            tp, mg = match_detections(ds[di], ov[np.ix_(di, gi)], threshold, one_to_one)
            scores.append(ds[di])
            det_index.append(np.stack([np.full(len(di), i), di], 1))
            matched.append(np.where(mg >= 0, gi[np.maximum(mg, 0)] if len(gi) else -1, -1))
            tps.append(tp)
        scores = np.concatenate(scores) if scores else np.zeros(0)
        order = np.argsort(-scores, kind="stable")
        tp = (np.concatenate(tps) if tps else np.zeros(0, bool))[order]
        ctp, cfp = np.cumsum(tp), np.cumsum(~tp)
        precision = ctp / np.maximum(ctp + cfp, 1)
        recall = ctp / n_gt if n_gt else np.zeros(len(tp))
        out[c] = dict(
            ap=average_precision(recall, precision, method) if n_gt else float("nan"),
            precision=precision, recall=recall, tp=ctp, fp=cfp, scores=scores[order],
            det_index=(np.concatenate(det_index) if det_index else np.zeros((0, 2), np.int64))[order],
            matched_gt=(np.concatenate(matched) if matched else np.zeros(0, np.int64))[order],
            n_gt=n_gt, n_det=len(tp),
        )
    return out
