"""Dataset evaluation with the paper's metrics (section 5.2) and its report files.

Input: per-image lists ``detections`` and ``truths`` of dicts of NumPy arrays,

- ``'boxes3d'`` ``(N, 7)`` ``(x, y, z_centre, l, w, h, yaw)`` (m, rad; docs/architecture.md "One box"),
- ``'boxes2d'`` ``(N, 4)`` ``(left, top, width, height)`` (px, the enclosing rectangle),
- ``'scores'`` ``(N,)`` (detections only), ``'cls'`` ``(N,)`` int (0 Car, 1 Truck, 2 Bus),

plus ``scene_of[i]`` (the scene of image i) and ``regions[scene] = (D_ry, D_rx)`` (m).

Choices (the paper does not spell them out):

- AP3D / AP2D use VOC matching (one-to-one, greedy by score, IoU > threshold,
  class-aware) whatever ``one_to_one`` says; both 11-point and all-point AP
  are reported. "all" rows hold the mean over classes that have truths (mAP).
- P_loc, E_loc, P_dim, E_dim and the per-axis errors are means over the
  detection/truth pairs matched at 3D IoU > ``match_threshold`` (0.5), class-aware,
  one-to-one (VOC greedy) by default; ``one_to_one=False`` counts every
  detection above the threshold against its best truth (truths reused), as the
  official CenterLoc3D code did. "all" rows pool the pairs of every class.
  Unmatched detections and missed truths do not enter these means (they are
  what AP measures).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..constants import CLASS_NAMES
from .ap import average_precision, evaluate_ap
from .iou import iou2d, iou3d
from .localization import (
    region_array,
    dimension_precision,
    localization_precision,
)
from .operating_point import operating_point

DEFAULT_CLASS_NAMES = dict(enumerate(CLASS_NAMES))  # {0: "Car", 1: "Truck", 2: "Bus"}
AP_METHODS = ("11point", "all")
LOC_DIM_KEYS = ("P_loc", "E_loc", "P_dim", "E_dim", "err_x", "err_y", "err_z", "err_l", "err_w", "err_h")


def _parse(entries, with_scores: bool, name: str):
    out = []
    for i, e in enumerate(entries):
        try:
            cls = np.asarray(e["cls"]).reshape(-1).astype(np.int64)
            b3 = np.asarray(e["boxes3d"], dtype=np.float64)
            b2 = np.asarray(e["boxes2d"], dtype=np.float64)
            sc = np.asarray(e["scores"], dtype=np.float64).reshape(-1) if with_scores else np.ones(len(cls))
        except KeyError as err:
            keys = "'boxes3d', 'boxes2d', 'cls'" + (", 'scores'" if with_scores else "")
            raise KeyError(f"{name}[{i}] lacks key {err}; expected {keys}") from None
        b3 = b3.reshape(0, 7) if b3.size == 0 else b3
        b2 = b2.reshape(0, 4) if b2.size == 0 else b2
        n = len(cls)
        for key, arr, shape in (("boxes3d", b3, (n, 7)), ("boxes2d", b2, (n, 4)), ("scores", sc, (n,))):
            if arr.shape != shape:
                raise ValueError(f"{name}[{i}][{key!r}] must have shape {shape} ({n} classes), got {arr.shape}")
        out.append({"boxes3d": b3, "boxes2d": b2, "scores": sc, "cls": cls})
    return out


def _metric_name(kind: str, thr: float) -> str:
    return f"{kind}@{thr:g}"


def _matched_rows(dets, gts, ious3d, scene_of, regions, classes, names, threshold, one_to_one):
    """Per matched pair: errors and precisions (one dict per pair, sorted by image then detection)."""
    res = evaluate_ap(dets, gts, threshold=threshold, method="all", box_key="boxes3d", classes=classes,
                      ious=ious3d, one_to_one=one_to_one)
    idx = [np.column_stack([r["det_index"], r["matched_gt"], r["scores"]])[r["matched_gt"] >= 0] for r in res.values()]
    idx = np.concatenate(idx) if idx else np.zeros((0, 4))
    idx = idx[np.lexsort((idx[:, 1], idx[:, 0]))] if len(idx) else idx
    img, di, gi = idx[:, 0].astype(int), idx[:, 1].astype(int), idx[:, 2].astype(int)
    pred = np.array([dets[i]["boxes3d"][d] for i, d in zip(img, di)]).reshape(-1, 7)
    true = np.array([gts[i]["boxes3d"][g] for i, g in zip(img, gi)]).reshape(-1, 7)
    region = np.array([regions[scene_of[i]] for i in img], dtype=np.float64).reshape(-1, 2)
    p_loc = localization_precision(pred[:, :3], true[:, :3], region)
    p_dim = dimension_precision(pred[:, 3:6], true[:, 3:6])
    d = pred[:, :6] - true[:, :6]
    rows = []
    for k in range(len(idx)):
        c = int(gts[img[k]]["cls"][gi[k]])
        rows.append(dict(
            image=int(img[k]), scene=scene_of[img[k]], cls=c, cls_name=names(c), det=int(di[k]), gt=int(gi[k]),
            score=float(idx[k, 3]), iou3d=float(ious3d[img[k]][di[k], gi[k]]),
            distance=float(np.hypot(true[k, 0], true[k, 1])),
            x_gt=float(true[k, 0]), y_gt=float(true[k, 1]), z_gt=float(true[k, 2]),
            dx=float(d[k, 0]), dy=float(d[k, 1]), dz=float(d[k, 2]),
            e_loc=float(abs(d[k, 0]) + abs(d[k, 1])), p_loc=float(p_loc[k]),
            dl=float(d[k, 3]), dw=float(d[k, 4]), dh=float(d[k, 5]),
            e_dim=float(np.abs(d[k, 3:6]).sum()), p_dim=float(p_dim[k]),
        ))
    return rows


def _loc_dim_summary(rows) -> dict:
    out = {"n_matched": len(rows)}
    if not rows:
        out.update({k: float("nan") for k in LOC_DIM_KEYS})
        return out
    col = {k: np.array([r[k] for r in rows]) for k in ("p_loc", "e_loc", "p_dim", "e_dim", "dx", "dy", "dz", "dl", "dw", "dh")}
    out.update(P_loc=col["p_loc"].mean(), E_loc=col["e_loc"].mean(), P_dim=col["p_dim"].mean(), E_dim=col["e_dim"].mean())
    for axis in "xyzlwh":
        out[f"err_{axis}"] = np.abs(col[f"d{axis}"]).mean()
    return {k: (float(v) if k != "n_matched" else v) for k, v in out.items()}


def _block(images, dets, gts, ious, rows, classes, names, ap_specs, want_curves=False):
    """Metrics over the images ``images``: per class and "all"."""
    sub_d, sub_t = [dets[i] for i in images], [gts[i] for i in images]
    block = {"n_images": len(images), "n_gt": int(sum(len(g["cls"]) for g in sub_t)),
             "n_det": int(sum(len(d["cls"]) for d in sub_d)), "classes": {}, "all": {}}
    curves = {}
    per_class = {names(c): {} for c in classes}
    for metric, key, thr in ap_specs:
        res = evaluate_ap(sub_d, sub_t, threshold=thr, method="all", box_key=key, classes=classes,
                          ious=[ious[key][i] for i in images])
        curves[metric] = {}
        for c in classes:
            r = res[c]
            ap11 = average_precision(r["recall"], r["precision"], "11point") if r["n_gt"] else float("nan")
            per_class[names(c)][metric] = {"11point": ap11, "all": r["ap"]}
            per_class[names(c)].update(n_gt=r["n_gt"], n_det=r["n_det"])
            curves[metric][names(c)] = {"recall": r["recall"], "precision": r["precision"]}
        block["all"][metric] = {
            m: float(np.mean([v[metric][m] for v in per_class.values() if v["n_gt"] > 0]))
            if any(v["n_gt"] > 0 for v in per_class.values()) else float("nan") for m in AP_METHODS}
    chosen = set(images)
    rows = [r for r in rows if r["image"] in chosen]
    for c in classes:
        per_class[names(c)].update(_loc_dim_summary([r for r in rows if r["cls"] == c]))
    block["all"].update(_loc_dim_summary(rows))
    block["classes"] = per_class
    return (block, curves) if want_curves else block


def evaluate(detections: Sequence[dict], truths: Sequence[dict], regions: dict, scene_of: Sequence,
             one_to_one: bool = True, *, classes=None, class_names: dict | None = None,
             ap3d_thresholds=(0.5, 0.7), ap2d_thresholds=(0.5, 0.7), match_threshold: float = 0.5,
             bev_image: int | None = None, operating_threshold: float | None = None) -> dict:
    """The paper's metrics over a dataset (see the module docstring for inputs and choices).

    Args:
        detections, truths: per-image dicts (``'boxes3d'``, ``'boxes2d'``, ``'cls'``, and ``'scores'`` for detections).
        regions: ``{scene: (D_ry, D_rx)}`` in metres (along, across the road).
        scene_of: ``scene_of[i]`` is the scene of image ``i``.
        one_to_one: matching for P_loc/P_dim (False: the official many-to-many counting).
        classes: class ids to report; default those present. class_names: id -> name
            (default 0 Car, 1 Truck, 2 Bus).
        ap3d_thresholds, ap2d_thresholds: IoU thresholds of AP3D and AP2D.
        match_threshold: 3D IoU of the pairs entering P_loc / P_dim.
        bev_image: image drawn in the top view (default: the first one with truths).
        operating_threshold: a score threshold (the model's operating point): adds ``operating_point``, the truths
            found and the detections on nothing at that score, by distance (:mod:`.operating_point`); None: none.

    Returns:
        dict with ``settings``; ``overall`` and ``scenes[scene]`` blocks, each
        ``{n_images, n_gt, n_det, classes: {name: {n_gt, n_det, 'AP3D@0.5':
        {'11point', 'all'}, ..., n_matched, P_loc, E_loc, P_dim, E_dim,
        err_x, err_y, err_z, err_l, err_w, err_h}}, all: {...}}`` (AP and
        precisions as fractions, errors mean absolute in m); ``curves``
        (overall precision/recall per AP metric and class); ``objects`` (one
        dict per matched pair: image, scene, cls, score, iou3d, distance =
        hypot(x, y) of the truth (m), signed errors dx, dy, dz, dl, dw, dh
        (pred - truth, m), e_loc, p_loc, e_dim, p_dim); ``bev`` (the boxes of one image); ``operating_point``
        (overall; None without ``operating_threshold``).
    """
    if len(detections) != len(truths) or len(scene_of) != len(truths):
        raise ValueError(f"detections, truths and scene_of need one entry per image, got "
                         f"{len(detections)}, {len(truths)}, {len(scene_of)}")
    missing = sorted({str(s) for s in scene_of if s not in regions})
    if missing:
        raise ValueError(f"regions lacks the scenes {missing}; it has {sorted(map(str, regions))}")
    for s in set(scene_of):
        region_array(regions[s], 1)
    dets, gts = _parse(detections, True, "detections"), _parse(truths, False, "truths")
    if classes is None:
        found = [e["cls"] for e in dets + gts]
        classes = np.unique(np.concatenate(found)).tolist() if found else []
    classes = [int(c) for c in classes]
    table = dict(DEFAULT_CLASS_NAMES if class_names is None else class_names)

    def names(c):
        return str(table.get(c, c))

    ious = {"boxes3d": [iou3d(d["boxes3d"], g["boxes3d"]) for d, g in zip(dets, gts)],
            "boxes2d": [iou2d(d["boxes2d"], g["boxes2d"]) for d, g in zip(dets, gts)]}
    ap_specs = [(_metric_name("AP3D", t), "boxes3d", float(t)) for t in ap3d_thresholds]
    ap_specs += [(_metric_name("AP2D", t), "boxes2d", float(t)) for t in ap2d_thresholds]
    rows = _matched_rows(dets, gts, ious["boxes3d"], list(scene_of), regions, classes, names, match_threshold, one_to_one)
    everything = list(range(len(gts)))
    overall, curves = _block(everything, dets, gts, ious, rows, classes, names, ap_specs, want_curves=True)
    scenes = {}
    for s in dict.fromkeys(scene_of):  # first-seen order
        scenes[str(s)] = _block([i for i in everything if scene_of[i] == s], dets, gts, ious, rows, classes, names, ap_specs)
    if bev_image is None:
        bev_image = next((i for i, g in enumerate(gts) if len(g["cls"])), 0)
    bev = None
    if gts:
        d, g = dets[bev_image], gts[bev_image]
        bev = {"image": int(bev_image), "scene": str(scene_of[bev_image]), "pred_boxes3d": d["boxes3d"],
               "pred_cls": d["cls"], "pred_scores": d["scores"], "true_boxes3d": g["boxes3d"], "true_cls": g["cls"]}
    settings = {"one_to_one": bool(one_to_one), "match_threshold": float(match_threshold),
                "ap3d_thresholds": [float(t) for t in ap3d_thresholds],
                "ap2d_thresholds": [float(t) for t in ap2d_thresholds], "ap_methods": list(AP_METHODS),
                "classes": {names(c): c for c in classes},
                "regions": {str(s): [float(v) for v in regions[s]] for s in dict.fromkeys(scene_of)},
                "matching": "VOC greedy, class-aware, IoU > threshold" + ("" if one_to_one else
                            "; P_loc/P_dim pairs many-to-many (official code)")}
    op = None if operating_threshold is None else operating_point(dets, gts, ious, operating_threshold, classes, names)
    return {"settings": settings, "overall": overall, "scenes": scenes, "curves": curves, "objects": rows, "bev": bev,
            "operating_point": op}


def write_report(result: dict, out_dir) -> dict:
    """Write ``metrics.json``, ``report.md``, ``objects.csv`` and PNG plots of an :func:`evaluate` result.

    Returns:
        ``{name: Path}`` of the files written.
    """
    from .report_files import write_report_files

    return write_report_files(result, out_dir)
