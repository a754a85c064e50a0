"""``centerloc3d data``: validate a dataset (synthetic or real) and print its statistics."""
from __future__ import annotations

import json

import numpy as np

MAX_ERRORS_SHOWN = 50
VISIBILITY_BINS = (0.0, 0.25, 0.5, 0.75, 0.999, 1.0)


def add_parser(sub) -> None:
    p = sub.add_parser("data", help="validate an SVLD-3D dataset and print its statistics")
    ds = p.add_subparsers(dest="data_command", required=True)
    c = ds.add_parser("check", help="validate a dataset (files, labels, calibrations) and print statistics",
                      description="Validate an SVLD-3D root (synthetic or real): every annotation parses, its image and "
                                  "calibration exist inside the root, vertex3d reprojects onto vertex2d, base_point is "
                                  "vertex 1, the official vertex order holds; with --flat-list the official DATA2021_*.txt "
                                  "list is checked instead. Bad files are reported and the others still counted. "
                                  "Exit code 1 when there are problems, 0 otherwise.")
    c.add_argument("root", help="dataset root (JPEGImages, Annotations, Calib, ImageSets/Main)")
    c.add_argument("--flat-list", help="official flat list (DATA2021_*.txt) to check instead of Annotations/*.xml")
    c.add_argument("--tolerance-px", type=float, default=1.5,
                   help="largest reprojection error of vertex3d accepted (px; default 1.5: real labels are whole pixels, "
                        "synthetic ones are exact, use 0.01 to hold them to it)")
    c.add_argument("--tolerance-m", type=float, default=1e-3, help="largest vertex-order error accepted (m)")
    c.add_argument("--no-images", action="store_true", help="do not read the image headers (size, readability)")
    c.add_argument("--max-errors", type=int, default=MAX_ERRORS_SHOWN, help="problems printed (all are counted)")
    c.add_argument("--json", help="also write the statistics and problems as JSON here")
    c.set_defaults(func=run_check)
    e = ds.add_parser("export", help="copy a dataset into files the official CenterLoc3D scripts and LabelImg-3D read",
                      description="Write a copy of an SVLD-3D root that the official CenterLoc3D scripts (data2script.py, "
                                  "get_gt_txt_2d3d.py) and LabelImg-3D read without edits: 2D values rounded to whole "
                                  "pixels (the source keeps the exact ones), veh_angle on every object, all split lists "
                                  "(empty where absent), paper-form calibrations with a finite second vanishing point on "
                                  "the horizon. A camera with roll or an off-centre principal point is refused unless "
                                  "--nearest-paper-camera. Re-running skips what is already up to date.")
    e.add_argument("root", help="source dataset root (JPEGImages, Annotations, Calib, ImageSets/Main)")
    e.add_argument("--to", dest="target", choices=["official"], default="official", help="target format (official)")
    e.add_argument("out", help="export folder (official layout: use it as DATAdevkit/DATA2021)")
    e.add_argument("--layout", choices=["official", "labelimg3d"], default="official",
                   help="official: JPEGImages/Annotations/Calib/ImageSets; labelimg3d: OUT/{calib}/ with each image "
                        "beside its XML and the calibration in calib/ (LabelImg-3D's folder)")
    e.add_argument("--nearest-paper-camera", action="store_true",
                   help="for a camera the paper-form file cannot hold (roll, principal point off centre, general "
                        "matrix), write the nearest paper-form camera and report its reprojection error")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=run_export)
    from .data_convert import add_convert_parser
    from .data_lift import add_lift_parser

    add_convert_parser(ds)
    add_lift_parser(ds)


def _spread(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return {"n": 0}
    p5, p95 = np.percentile(v, [5.0, 95.0])
    return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
            "p5": float(p5), "p95": float(p95), "max": float(v.max())}


def statistics(report) -> dict:
    """Statistics of a :class:`centerloc3d.io.check.CheckReport` as plain numbers (JSON-ready)."""
    sizes = {}
    for vtype in sorted(report.dims):
        d = np.asarray(report.dims[vtype], dtype=np.float64).reshape(-1, 3)
        sizes[vtype] = {name: _spread(d[:, j]) for j, name in enumerate(("l", "w", "h"))}
    stats = {"images": report.images, "objects": dict(sorted(report.objects.items())),
             "objects_total": int(sum(report.objects.values())),
             "objects_per_image": _spread(report.objects_per_image), "sizes_m": sizes,
             "max_reprojection_px": report.max_reprojection_px, "max_order_error_m": report.max_order_error_m}
    if report.visibility:
        vis = np.asarray(report.visibility)
        counts, _ = np.histogram(vis, bins=VISIBILITY_BINS)
        stats["visibility"] = dict(_spread(vis), bins=[
            {"range": [lo, hi], "count": int(c)} for lo, hi, c in zip(VISIBILITY_BINS[:-1], VISIBILITY_BINS[1:], counts)])
    if report.truncation:
        tr = np.asarray(report.truncation)
        stats["truncation"] = dict(_spread(tr), truncated=int(np.count_nonzero(tr > 0)))
    return stats


def _fmt(s: dict, digits: int = 2) -> str:
    if not s.get("n"):
        return "-"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f} [{s['p5']:.{digits}f}, {s['p95']:.{digits}f}]"


def format_statistics(stats: dict, source: str) -> str:
    lines = [f"{source}: {stats['images']} images, {stats['objects_total']} objects"]
    types = ", ".join(f"{k} {v}" for k, v in stats["objects"].items()) or "none"
    lines.append(f"objects per type: {types}")
    opi = stats["objects_per_image"]
    if opi.get("n"):
        lines.append(f"objects per image: mean {opi['mean']:.2f} ± {opi['std']:.2f}, min {opi['min']:.0f}, "
                     f"5-95 % [{opi['p5']:.1f}, {opi['p95']:.1f}], max {opi['max']:.0f}")
    if stats["sizes_m"]:
        lines.append("size (m): mean ± std [5 %, 95 %]")
        lines.append(f"  {'type':<6} {'n':>6}  {'l':<30} {'w':<30} {'h'}")
        for vtype, s in stats["sizes_m"].items():
            lines.append(f"  {vtype:<6} {s['l']['n']:>6}  {_fmt(s['l']):<30} {_fmt(s['w']):<30} {_fmt(s['h'])}")
    vis = stats.get("visibility")
    if vis:
        bins = ", ".join(f"[{b['range'][0]:g}, {b['range'][1]:g}{']' if b['range'][1] == 1.0 else ')'}: {b['count']}"
                         for b in vis["bins"])
        lines.append(f"visibility ({vis['n']} objects): {_fmt(vis)}; {bins}")
    else:
        lines.append("visibility: not in the labels")
    tr = stats.get("truncation")
    if tr:
        lines.append(f"truncation: {tr['truncated']} of {tr['n']} objects cut by the image border (max {tr['max']:.2f})")
    if stats.get("reprojection_checked", True):
        lines.append(f"max reprojection error {stats['max_reprojection_px']:.4f} px, "
                     f"max vertex-order error {stats['max_order_error_m']:.2e} m")
    return "\n".join(lines)


def run_check(args) -> int:
    from ..io.check import check_dataset

    report = check_dataset(args.root, tolerance_px=args.tolerance_px, tolerance_m=args.tolerance_m,
                           flat_list=args.flat_list, check_images=not args.no_images)
    stats = dict(statistics(report), reprojection_checked=args.flat_list is None)
    print(format_statistics(stats, args.flat_list or args.root))
    for note in report.notes:
        print("note:", note)
    for err in report.errors[:max(args.max_errors, 0)]:
        print("ERROR", err)
    if len(report.errors) > max(args.max_errors, 0):
        print(f"... and {len(report.errors) - max(args.max_errors, 0)} more problems")
    print("OK" if report.ok else f"{len(report.errors)} problems")
    if args.json:
        from ..io.files import write_text_atomic

        write_text_atomic(args.json, json.dumps(dict(stats, errors=report.errors, notes=report.notes), indent=1) + "\n")
    return 0 if report.ok else 1


def run_export(args) -> int:
    import sys

    from ..io.files import DataFormatError
    from ..io.official_export import export_official, format_report

    try:
        report = export_official(args.root, args.out, layout=args.layout,
                                 approximate_cameras=args.nearest_paper_camera, progress=not args.no_progress)
    except (DataFormatError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_report(report))
    return 0
