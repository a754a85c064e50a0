"""``centerloc3d brno calibrate``: refine a session's start on part of its distances, report and write the safe camera.

The report says which camera was WRITTEN and its fit / held-out errors, next
to every candidate tried (the start and the refined camera) with why a
candidate was rejected.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..calibration.joint import calibrate_jointly
from ..calibration.marks import mark_errors, mean_mark_row
from ..calibration.robust import mean_lane_width
from ..calibration.session import calibrate_from_marks, lines_intersection, split_marks, start_from_vp1
from ..io.brnocompspeed import distance_marks, load_gt_data, load_system_result
from ..io.files import write_text_atomic
from ..io.svld3d import write_calibration
from .calib import describe


def _pct(x: float) -> str:
    return f"{100 * x:7.2f}" if math.isfinite(x) else "    inf"


def stats(errors) -> dict:
    """``{n, mean, median, p95, max}`` of the absolute values of relative errors ``(N,)`` (NaN counts as inf)."""
    e = np.abs(np.asarray(errors, dtype=np.float64))
    e = np.where(np.isfinite(e), e, np.inf)
    if e.size == 0:
        return {"n": 0, "mean": math.nan, "median": math.nan, "p95": math.nan, "max": math.nan}
    return {"n": int(e.size), "mean": float(np.mean(e)), "median": float(np.median(e)),
            "p95": float(np.percentile(e, 95.0)), "max": float(np.max(e))}


def _start(args, marks, to_vp1, fit, size):
    if args.result:
        print(f"start: camera_calibration of {args.result}")
        return load_system_result(args.result).camera(size), f"start ({Path(args.result).name})"
    if args.pp is not None and len(args.pp) != 2:
        raise ValueError("--pp needs two numbers")
    start, how = start_from_vp1(args.vp1, [marks[i] for i in fit], [to_vp1[i] for i in fit], size, args.pp)
    print(f"start: from --vp1 {tuple(args.vp1)} and the fit distances: {how} (roll 0)")
    return start, "start (from --vp1)"


def _legacy(args, gt, start, marks, to_vp1):
    if args.lane_width is not None or args.free_pp:
        raise ValueError("--lane-width and --free-pp need --method joint")
    road_vp = None
    if not args.no_lane_vp:
        try:
            road_vp = lines_intersection(gt["laneDivLines"])
            print(f"road vanishing point of the {len(gt['laneDivLines'])} lane dividing lines: ({road_vp[0]:.2f}, {road_vp[1]:.2f}), "
                  f"{float(np.linalg.norm(road_vp - start.vanishing_point())):.1f} px from the start's")
        except ValueError as exc:
            print(f"lane dividing lines not used ({exc})")
    try:
        return calibrate_from_marks(start, marks, to_vp1, fit_fraction=args.fit_fraction, seed=args.seed,
                                    road_vp=road_vp, fit_roll=args.fit_roll)
    except ValueError as exc:
        if road_vp is None:
            raise
        print(f"lane vanishing point not usable ({exc}); refining from the start as it is")
        return calibrate_from_marks(start, marks, to_vp1, fit_fraction=args.fit_fraction, seed=args.seed, fit_roll=args.fit_roll)


def _joint(args, gt, start, marks, to_vp1):
    lanes = None if args.no_lane_vp or len(gt["laneDivLines"]) == 0 else gt["laneDivLines"]
    ml = None if args.no_measurement_lines or len(gt["measurementLines"]) == 0 else gt["measurementLines"]
    print(f"lines used: {0 if lanes is None else len(lanes)} lane dividing (through vp1), "
          f"{0 if ml is None else len(ml)} measurement (through vp2)")
    if args.lane_width is not None:
        if lanes is None or len(lanes) < 2:
            raise ValueError(f"--lane-width needs two or more lane dividing lines; {args.gt} has "
                             f"{len(gt['laneDivLines'])} (laneDivLines){' and --no-lane-vp drops them' if args.no_lane_vp else ''}")
        if not (args.lane_width > 0 and args.lane_width_sigma > 0):
            raise ValueError(f"--lane-width and --lane-width-sigma must be > 0, got {args.lane_width}, {args.lane_width_sigma}")
        print(f"lane width {args.lane_width:g} m (+-{100 * args.lane_width_sigma:g} %) between neighbouring lane "
              f"dividing lines, at the fit distances' mean image row")
    return calibrate_jointly(start, marks, to_vp1, fit_fraction=args.fit_fraction, seed=args.seed, lane_lines=lanes,
                             measurement_lines=ml, fit_roll=True if args.fit_roll else None, lane_width=args.lane_width,
                             sigma_lane_width=args.lane_width_sigma, free_principal_point=args.free_pp)



def candidate_rows(result, start_name: str, refined_name: str, fit_marks, held_marks) -> list[dict]:
    """One row per candidate: ``{name, fit, held_out (stats), status 'written'|'rejected', reason}``."""
    rows = []
    for name, cam in ((start_name, result.start), (refined_name, result.refined)):
        written = cam is result.chosen
        is_start = cam is result.start
        if written:
            reason = "not worse than the start on the held-out distances" if not is_start else \
                ("the refined camera was worse on the held-out distances" if result.kept_start else "")
        else:
            reason = result.message if not is_start else "the refined camera is not worse on the held-out distances"
        rows.append({"name": name, "fit": stats(mark_errors(cam, fit_marks)),
                     "held_out": stats(mark_errors(cam, held_marks) if held_marks else []),
                     "status": "written" if written else "rejected", "reason": reason})
    return rows


def run_calibrate(args) -> int:
    gt = load_gt_data(args.gt)
    marks = distance_marks(gt)
    to_vp1 = [m["toVP1"] for m in gt["distanceMeasurement"]]
    size = tuple(args.image_size)
    fit, held = split_marks(to_vp1, args.fit_fraction, args.seed)
    print(f"session {args.gt}: {len(marks)} measured distances ({sum(to_vp1)} toward vp1, {len(marks) - sum(to_vp1)} across); "
          f"fit {len(fit)}, held out {len(held)} (fit fraction {args.fit_fraction}, seed {args.seed})")
    start, start_name = _start(args, marks, to_vp1, fit, size)
    result = (_legacy if args.method == "legacy" else _joint)(args, gt, start, marks, to_vp1)
    print(f"refinement ({args.method}): {result.model}")
    cam = result.chosen
    written_name = start_name if result.kept_start else f"refined ({args.method})"

    e_start, e_ref, e_out = (mark_errors(c, marks) for c in (result.start, result.refined, cam))
    held_set = set(result.held_out)
    print(f"\n{'#':>3} {'part':<8} {'kind':<6} {'known m':>8} {'start %':>8} {'refined %':>9} {'WRITTEN m':>9} {'WRITTEN %':>9}")
    for i, m in enumerate(marks):
        print(f"{i:>3} {'held-out' if i in held_set else 'fit':<8} {'toVP1' if to_vp1[i] else 'across':<6} {m[2]:>8.3f} "
              f"{100 * e_start[i]:>+8.2f} {100 * e_ref[i]:>+9.2f} {m[2] * (1 + e_out[i]):>9.3f} {100 * e_out[i]:>+9.2f}")
    fit_marks, held_marks = [marks[i] for i in result.fit], [marks[i] for i in result.held_out]
    rows = candidate_rows(result, start_name, f"refined ({args.method})", fit_marks, held_marks)
    print(f"\n{'candidates (mean |relative error| %)':<40} {'fit':>7} {'held-out':>8}  decision")
    for r in rows:
        print(f"  {r['name']:<40} {_pct(r['fit']['mean'])} {_pct(r['held_out']['mean']):>8}  "
              f"{r['status'].upper() if r['status'] == 'written' else 'rejected'}{': ' + r['reason'] if r['reason'] else ''}")
    table = {}
    print(f"\nWRITTEN camera = {written_name}")
    print(f"{'|relative error| %':<20} {'n':>3} {'mean':>7} {'median':>7} {'p95':>7} {'max':>7}")
    for part, idx in (("fit", result.fit), ("held-out", result.held_out), ("all", list(range(len(marks))))):
        s, r, w = stats(e_start[idx]), stats(e_ref[idx]), stats(e_out[idx])
        table[part] = {"start": s, "refined": r, "written": w}
        print(f"{part:<20} {w['n']:>3} {_pct(w['mean'])} {_pct(w['median'])} {_pct(w['p95'])} {_pct(w['max'])}")
    print(f"\ndecision: {result.message}")
    if getattr(args, "lane_width", None) is not None:
        row = mean_mark_row(fit_marks)  # where the fit measured it
        print(f"mean lane width: at the start {mean_lane_width(result.start, gt['laneDivLines'], row):.3f} m, "
              f"of the WRITTEN camera {mean_lane_width(cam, gt['laneDivLines'], row):.3f} m (given {args.lane_width:g} m)")
    print(describe(cam))
    write_calibration(cam, args.out)
    rolled = abs(cam.roll) > 1e-12
    centred = np.allclose(cam.principal_point, (cam.image_size[0] / 2, cam.image_size[1] / 2))
    note = "" if not rolled and centred else " (as calib_matrix: the camera has a roll or an off-centre principal point)"
    print(f"wrote {args.out}: the {written_name} camera{note}")
    if args.report:
        report = {"gt": str(args.gt), "start": args.result or {"vp1": list(args.vp1)}, "method": args.method,
                  "fit": result.fit, "held_out": result.held_out, "model": result.model, "kept_start": result.kept_start,
                  "written": written_name, "candidates": rows, "message": result.message, "relative_errors": table,
                  "chosen": {"focal": cam.focal, "tilt": cam.tilt, "pan": cam.pan, "height": cam.height,
                             "roll": cam.roll, "principal_point": list(cam.principal_point), "P": cam.P.tolist()}}
        write_text_atomic(args.report, json.dumps(report, indent=1, allow_nan=True) + "\n")
    return 0
