"""What a model finds at its operating point: recall by distance and detections on nothing, at one score threshold.

AP integrates over every score; a user of a deployed model sees one threshold (the checkpoint's
``eval.predict_threshold``) and asks how many of the vehicles it finds, how well placed, at which distance,
and how many boxes stand on nothing. Issue 12's target is of this kind ("5 of the 6 cars within 120 m at
3D IoU >= 0.5, at most 1 false positive").

Per image, the detections with ``score >= threshold`` are matched to the truths of their class, VOC greedy
one-to-one by score (:func:`~centerloc3d.metrics.ap.match_detections`, IoU *above* the IoU threshold, as every
figure of the report), three times: by 2D IoU 0.5, by 3D IoU 0.5 and by 3D IoU 0.7. A truth is *found* at
one of them when a detection is matched to it. Distances are ``hypot(x, y)`` of the truth's centre (m; the
road frame's origin is the camera's foot). A detection is *on nothing* when its 2D IoU with every truth, of
any class, is at most 0.5 (as our hand-box counts of real frames, :mod:`.hand_boxes`); a second box on an
already found vehicle is not on nothing, though VOC counts it a false positive (``unmatched_3d`` counts the
detections not matched at 3D IoU 0.5, duplicates and misplaced boxes included).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .ap import match_detections

MATCHES = (("found_2d@0.5", "boxes2d", 0.5), ("found_3d@0.5", "boxes3d", 0.5), ("found_3d@0.7", "boxes3d", 0.7))
BAND_WIDTH_M = 20.0


def distance_bands(distances, width: float = BAND_WIDTH_M) -> list[tuple[float, float]]:
    """Consecutive ``[lo, hi)`` bands of ``width`` m from 0 that cover ``distances`` (at least one band)."""
    top = float(np.max(distances)) if len(distances) else 0.0
    n = max(1, int(math.floor(top / width)) + 1)
    return [(k * width, (k + 1) * width) for k in range(n)]


def _image_matches(dets: dict, gts: dict, ious: dict, threshold: float) -> tuple[dict, np.ndarray]:
    """One image: ``({match name: (M,) bool}, (K,) bool)``: which truths a kept detection of their class is matched
    to, per match of :data:`MATCHES`, and which of the ``K`` kept detections (in their order) are matched at 3D IoU 0.5."""
    kept = np.flatnonzero(dets["scores"] >= threshold)
    found = {name: np.zeros(len(gts["cls"]), dtype=bool) for name, _, _ in MATCHES}
    tp3 = np.zeros(len(kept), dtype=bool)
    for c in np.unique(np.concatenate([gts["cls"], dets["cls"][kept]])):
        sel = np.flatnonzero(dets["cls"][kept] == c)
        d, g = kept[sel], np.flatnonzero(gts["cls"] == c)
        if len(d) == 0 or len(g) == 0:
            continue
        for name, key, iou_thr in MATCHES:
            tp, matched = match_detections(dets["scores"][d], ious[key][np.ix_(d, g)], iou_thr)
            found[name][g[matched[tp]]] = True
            if name == "found_3d@0.5":
                tp3[sel] = tp
    return found, tp3


def operating_point(dets: Sequence[dict], gts: Sequence[dict], ious: dict, threshold: float, classes,
                    names, band_width: float = BAND_WIDTH_M) -> dict:
    """Recall by distance band and detections on nothing at the score ``threshold``.

    Args:
        dets, gts: per-image parsed dicts (see :mod:`.report`): ``boxes3d (N, 7)``, ``boxes2d (N, 4)``, ``cls (N,)``
            and ``scores (N,)`` for detections.
        ious: ``{"boxes3d": [(N_i, M_i)], "boxes2d": [(N_i, M_i)]}`` IoU of each image's detections with its truths.
        threshold: the score threshold (the operating point).
        classes: class ids to report; names: id -> class name.
        band_width: width of the distance bands (m).

    Returns:
        ``{"threshold", "n_images", "n_det", "on_nothing", "unmatched_3d@0.5", "per_image_on_nothing" [n_images],
        "bands": [[lo, hi], ...], "classes": {name: rows}, "all": rows}`` where rows is a list, one per band, of
        ``{"n_gt", "found_2d@0.5", "found_3d@0.5", "found_3d@0.7"}`` (counts) plus the same four keys prefixed
        ``within_`` (counts over every truth nearer than the band's upper edge).
    """
    threshold = float(threshold)
    if not math.isfinite(threshold):
        raise ValueError(f"operating-point threshold must be a finite score, got {threshold}")
    all_dist = np.concatenate([np.hypot(g["boxes3d"][:, 0], g["boxes3d"][:, 1]) for g in gts]) if gts else np.zeros(0)
    bands = distance_bands(all_dist, band_width)
    found, per_image, n_det, unmatched = [], [], 0, 0
    for i, (d, g) in enumerate(zip(dets, gts)):
        image_ious = {k: v[i] for k, v in ious.items()}
        f, tp3 = _image_matches(d, g, image_ious, threshold)
        found.append(f)
        iou2 = image_ious["boxes2d"][d["scores"] >= threshold]
        per_image.append(int((iou2.max(axis=1) <= 0.5).sum()) if iou2.shape[1] else len(iou2))
        n_det += len(tp3)
        unmatched += int((~tp3).sum())
    all_cls = np.concatenate([g["cls"] for g in gts]) if gts else np.zeros(0, int)
    all_found = {name: np.concatenate([f[name] for f in found]) if found else np.zeros(0, bool) for name, _, _ in MATCHES}

    def rows(mask) -> list[dict]:
        out = []
        for lo, hi in bands:
            band, near = mask & (all_dist >= lo) & (all_dist < hi), mask & (all_dist < hi)
            row = {"n_gt": int(band.sum()), "within_n_gt": int(near.sum())}
            for name, _, _ in MATCHES:
                row[name] = int((all_found[name] & band).sum())
                row[f"within_{name}"] = int((all_found[name] & near).sum())
            out.append(row)
        return out

    return {"threshold": threshold, "n_images": len(gts), "n_det": n_det, "on_nothing": int(sum(per_image)),
            "unmatched_3d@0.5": unmatched, "per_image_on_nothing": per_image, "band_width": float(band_width),
            "bands": [[lo, hi] for lo, hi in bands],
            "classes": {names(c): rows(all_cls == c) for c in classes}, "all": rows(np.ones(len(all_cls), bool))}


def _count(k: int, n: int, sep: str = " / ") -> str:
    """``k`` of ``n`` with its percentage (``-`` when ``n`` is 0)."""
    return f"{k}{sep}{n} ({100.0 * k / n:.0f} %)" if n else "-"


def markdown_operating_point(op: dict) -> list[str]:
    """Lines of the report's section on the operating point (counts and percentages per distance band)."""
    lines = [f"## At the operating point (score >= {op['threshold']:g})", "",
             f"{op['n_det']} detections in {op['n_images']} images; {op['on_nothing']} on nothing (2D IoU <= 0.5 "
             f"with every truth), {op['unmatched_3d@0.5']} not matched at 3D IoU 0.5 (misplaced or duplicates). "
             "Truths found by a detection of their class (VOC one-to-one), per distance band (hypot(x, y) of the "
             "truth, m) and within its upper edge:", "",
             "| class | distance (m) | n | found 2D@0.5 | found 3D@0.5 | found 3D@0.7 | within: n | found 3D@0.5 | found 3D@0.7 |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, rows in list(op["classes"].items()) + [("all", op["all"])]:
        for (lo, hi), r in zip(op["bands"], rows):
            if not r["n_gt"] and not r["within_n_gt"]:
                continue
            lines.append(f"| {name} | {lo:g}-{hi:g} | {r['n_gt']} | {_count(r['found_2d@0.5'], r['n_gt'])} | "
                         f"{_count(r['found_3d@0.5'], r['n_gt'])} | {_count(r['found_3d@0.7'], r['n_gt'])} | "
                         f"{r['within_n_gt']} | {_count(r['within_found_3d@0.5'], r['within_n_gt'])} | "
                         f"{_count(r['within_found_3d@0.7'], r['within_n_gt'])} |")
    return lines + [""]


def summary_line(op: dict, within: float = 120.0, class_name: str | None = None) -> str:
    """One line: truths found at 3D IoU 0.5 / 0.7 and 2D IoU 0.5, overall and within ``within`` m (rounded up to a
    band edge), and the detections on nothing, at the operating point; ``class_name``: that class's truths only."""
    rows = op["all"] if class_name is None else op["classes"][class_name]
    k = next((i for i, (_, hi) in enumerate(op["bands"]) if hi >= within), len(rows) - 1)
    last, near, edge = rows[-1], rows[k], op["bands"][k][1]
    what = "truths" if class_name is None else f"{class_name} truths"
    frac = lambda k, n: _count(k, n, " of ") if n else f"{k} of {n}"  # noqa: E731
    per_image = op["per_image_on_nothing"]
    return (f"at score >= {op['threshold']:g}: {what} found at 3D IoU 0.5 {frac(last['within_found_3d@0.5'], last['within_n_gt'])}, "
            f"within {edge:g} m {frac(near['within_found_3d@0.5'], near['within_n_gt'])} "
            f"(3D IoU 0.7 {near['within_found_3d@0.7']}, 2D IoU 0.5 {near['within_found_2d@0.5']}); "
            f"{op['n_det']} detections{'' if class_name is None else ' of any class'}, {op['on_nothing']} on nothing "
            f"(at most {max(per_image, default=0)} in one of {op['n_images']} images)")
