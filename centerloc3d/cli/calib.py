"""``centerloc3d calib``: VWL calibration, refinement with road marks, showing a calibration."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..calibration import calibrate_vwl, refine_with_marks
from ..calibration.marks import mark_errors
from ..io.calib_files import read_camera_file
from ..io.svld3d import write_calibration


def add_parser(sub) -> None:
    p = sub.add_parser("calib", help="calibrate a camera, refine it with road marks, show a calibration")
    cs = p.add_subparsers(dest="calib_command", required=True)

    v = cs.add_parser("vwl", help="VWL: one vanishing point, a known width and a known length")
    v.add_argument("--lane1", nargs=4, type=float, required=True, metavar=("U1", "V1", "U2", "V2"), help="first road-parallel line (two image points)")
    v.add_argument("--lane2", nargs=4, type=float, required=True, metavar=("U1", "V1", "U2", "V2"), help="second road-parallel line")
    v.add_argument("--lane-width", type=float, required=True, help="distance between the two lines (m)")
    v.add_argument("--length-points", nargs=4, type=float, required=True, metavar=("U1", "V1", "U2", "V2"), help="two points on one road-parallel line")
    v.add_argument("--length", type=float, required=True, help="distance between the length points (m)")
    v.add_argument("--image-size", nargs=2, type=int, required=True, metavar=("W", "H"))
    v.add_argument("--vp", nargs=2, type=float, metavar=("U", "V"), help="road vanishing point (default: the lines' intersection)")
    v.add_argument("--choice", type=int, default=0, help="which root to write when two are admissible (0 = the documented best)")
    v.add_argument("--out", required=True, help="calibration XML to write (official format)")
    v.set_defaults(func=run_vwl)

    r = cs.add_parser("refine", help="refine a calibration with road marks of known length")
    r.add_argument("--calib", required=True, help="starting calibration (official XML or BrnoCompSpeed JSON)")
    r.add_argument("--image-size", nargs=2, type=int, required=True, metavar=("W", "H"))
    r.add_argument("--marks", required=True, help="CSV with u1,v1,u2,v2,metres per line (header optional)")
    r.add_argument("--keep-vp", action="store_true", help="keep the road vanishing point")
    r.add_argument("--fit-roll", action="store_true", help="also fit the roll")
    r.add_argument("--out", required=True, help="refined calibration XML")
    r.set_defaults(func=run_refine)

    from .calib_auto import add_parser as add_auto

    add_auto(cs)

    s = cs.add_parser("show", help="print a calibration: parameters, vanishing points, horizon")
    s.add_argument("file", help="official calibration XML or BrnoCompSpeed JSON")
    s.add_argument("--image-size", nargs=2, type=int, default=(1920, 1080), metavar=("W", "H"))
    s.set_defaults(func=run_show)


def describe(camera) -> str:
    """Human-readable summary of a camera."""
    lines = []
    if camera.has_parameters:
        lines += [f"focal      {camera.focal:.3f} px  (horizontal field of view {math.degrees(2 * math.atan(camera.image_size[0] / (2 * camera.focal))):.1f} deg)",
                  f"tilt       {camera.tilt:.6f} rad ({math.degrees(camera.tilt):.3f} deg)",
                  f"pan        {camera.pan:.6f} rad ({math.degrees(camera.pan):.3f} deg)",
                  f"roll       {camera.roll:.6f} rad",
                  f"height     {camera.height:.4f} m"]
    else:
        lines.append("general 3x4 matrix (no paper parameters)")
    cx, cy = camera.principal_point
    vp1 = camera.vanishing_point((0.0, 1.0, 0.0))
    vp2 = camera.vanishing_point((1.0, 0.0, 0.0))
    a, b, c = camera.horizon()
    lines += [f"image      {camera.image_size[0]} x {camera.image_size[1]} px, principal point ({cx:.2f}, {cy:.2f})",
              f"road vanishing point (vp1)   ({vp1[0]:.2f}, {vp1[1]:.2f})",
              f"perpendicular vanishing point (vp2)   ({vp2[0]:.2f}, {vp2[1]:.2f})",
              f"horizon    {a:.6f} u + {b:.6f} v + {c:.3f} = 0" + (f"  (row {-(c + a * cx) / b:.1f} at the centre column)" if abs(b) > 1e-12 else "")]
    return "\n".join(lines)


def run_vwl(args) -> int:
    lines = (np.reshape(args.lane1, (2, 2)), np.reshape(args.lane2, (2, 2)))
    cams = calibrate_vwl(lines, args.lane_width, np.reshape(args.length_points, (2, 2)), args.length,
                         args.image_size, vanishing_point=args.vp)
    for i, cam in enumerate(cams):
        print(f"solution {i}{' (written)' if i == args.choice else ''}:\n{describe(cam)}\n")
    if not 0 <= args.choice < len(cams):
        raise ValueError(f"--choice {args.choice}: only {len(cams)} admissible solution(s)")
    write_calibration(cams[args.choice], args.out)
    print(f"wrote {args.out}")
    return 0


def read_marks(path) -> list:
    """Marks from a CSV file: ``u1,v1,u2,v2,metres`` per line; a header line is skipped."""
    marks = []
    with open(path, newline="", encoding="utf-8") as fh:
        for lineno, row in enumerate(csv.reader(fh), 1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                u1, v1, u2, v2, metres = (float(x) for x in row)
            except ValueError:
                if lineno == 1:
                    continue
                raise ValueError(f"{path}: line {lineno}: expected u1,v1,u2,v2,metres, got {row}") from None
            marks.append(((u1, v1), (u2, v2), metres))
    return marks


def run_refine(args) -> int:
    start = read_camera_file(args.calib, args.image_size)
    marks = read_marks(args.marks)
    before = mark_errors(start, marks)
    cam, residuals, report = refine_with_marks(start, marks, keep_vanishing_point=args.keep_vp,
                                               fit_roll=args.fit_roll, return_report=True)
    print(f"{len(marks)} marks; model chosen by leave-one-out: {report['model']}")
    print(f"mean |relative error|: start {100 * np.nanmean(np.abs(before)):.2f} %  ->  refined {100 * np.nanmean(np.abs(residuals)):.2f} %")
    print(describe(cam))
    write_calibration(cam, args.out)
    print(f"wrote {args.out}")
    return 0


def run_show(args) -> int:
    if not Path(args.file).exists():
        raise FileNotFoundError(f"{args.file}: calibration file not found")
    print(describe(read_camera_file(args.file, args.image_size)))
    return 0
