"""Files of an evaluation report: metrics.json, report.md, objects.csv and the plots."""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from ..io.files import write_text_atomic
from .operating_point import markdown_operating_point
from .plots import plot_bev, plot_dimension_errors, plot_location_errors, plot_pr_curves

OBJECT_COLUMNS = ("image", "scene", "cls", "cls_name", "det", "gt", "score", "iou3d", "distance", "x_gt", "y_gt", "z_gt",
                  "dx", "dy", "dz", "e_loc", "p_loc", "dl", "dw", "dh", "e_dim", "p_dim")


def json_safe(x):
    """NumPy values to Python ones, NaN / inf to None (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (np.integer, np.bool_)):
        return x.item()
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _pct(v) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{100 * v:.2f}"


def _m(v) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{v:.3f}"


def _scopes(result):
    yield "all scenes", result["overall"]
    for name, block in result["scenes"].items():
        yield f"scene {name}", block


def markdown_report(result: dict) -> str:
    """Markdown tables: AP per scope and class (%), then localisation / dimension metrics."""
    s = result["settings"]
    metrics = [k for k in result["overall"]["all"] if k.startswith("AP")]
    lines = ["# CenterLoc3D evaluation", "",
             f"Matching: {s['matching']}. P_loc / P_dim over pairs at 3D IoU > {s['match_threshold']:g}. "
             "AP in %, 11-point (11pt, VOC2007, the paper) and all-point (all, VOC2010+, the official code). "
             "Rows 'all' hold the mean AP over classes with truths and loc/dim pooled over all matched pairs.", "",
             "## Average precision (%)", ""]
    head = ["scope", "class", "n_gt", "n_det"] + [f"{m} {'11pt' if k == '11point' else 'all'}" for m in metrics for k in ("11point", "all")]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scope, block in _scopes(result):
        rows = list(block["classes"].items()) + [("all", {**block["all"], "n_gt": block["n_gt"], "n_det": block["n_det"]})]
        for name, v in rows:
            cells = [scope, name, str(v["n_gt"]), str(v["n_det"])] + [_pct(v[m][k]) for m in metrics for k in ("11point", "all")]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Localisation and dimensions", "",
              "P in %, errors mean absolute in m (E_loc = |dx| + |dy|, E_dim = |dl| + |dw| + |dh|).", ""]
    head = ["scope", "class", "matched", "P_loc", "E_loc", "P_dim", "E_dim", "err x", "err y", "err z", "err l", "err w", "err h"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scope, block in _scopes(result):
        for name, v in list(block["classes"].items()) + [("all", block["all"])]:
            cells = [scope, name, str(v["n_matched"]), _pct(v["P_loc"]), _m(v["E_loc"]), _pct(v["P_dim"]), _m(v["E_dim"])]
            cells += [_m(v[f"err_{a}"]) for a in "xyzlwh"]
            lines.append("| " + " | ".join(cells) + " |")
    if result.get("operating_point") is not None:
        lines += [""] + markdown_operating_point(result["operating_point"])
    return "\n".join(lines) + "\n"


def objects_csv(rows) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=OBJECT_COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_report_files(result: dict, out_dir) -> dict:
    """See :func:`centerloc3d.metrics.report.write_report`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / name for name in ("metrics.json", "report.md", "objects.csv", "errors_vs_distance.png",
                                           "dimension_errors_vs_distance.png", "bev.png", "pr_curves.png")}
    summary = {k: result[k] for k in ("settings", "overall", "scenes")}
    if result.get("operating_point") is not None:
        summary["operating_point"] = result["operating_point"]
    write_text_atomic(paths["metrics.json"], json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    write_text_atomic(paths["report.md"], markdown_report(result))
    write_text_atomic(paths["objects.csv"], objects_csv(result["objects"]))
    plot_location_errors(result["objects"], paths["errors_vs_distance.png"])
    plot_dimension_errors(result["objects"], paths["dimension_errors_vs_distance.png"])
    plot_bev(result["bev"], result["objects"], paths["bev.png"])
    plot_pr_curves(result["curves"], paths["pr_curves.png"])
    return paths
