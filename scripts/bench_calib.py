"""Calibration benchmark on the BrnoCompSpeed sessions present (``make bench-calib``).

For every session folder under ``../shared/reference/brnocompspeed`` (its
``gt_data.pkl``; the start is ``system_auto_calib.json``, else the first
``system_*.json``; ``screen.png`` and ``video_mask.png`` for the image
columns) and every split seed (default 0-4; halves of each direction, as
``brno calibrate --seed`` splits them), the mean relative error on the
held-out distances of:

* ``start``: the system's calibration;
* ``legacy``: the camera ``brno calibrate --method legacy`` writes;
* ``joint-noml``: the camera ``brno calibrate --no-measurement-lines`` writes;
* ``joint cand.``: the refined candidate of ``brno calibrate`` (before the safeguard);
* ``joint``: the camera ``brno calibrate`` writes (the default);
* ``joint+lw``: ``brno calibrate --lane-width W`` (W the road standard's lane width that ``calib auto``
  chose from the image: 3.5 or 3.75 m; 3.5 m when it found none);
* ``joint+pp``: ``brno calibrate --free-pp``;
* ``lines+lw``: no distance at all: the start refined on the lane dividing and measurement lines with the
  lane width W as the only scale (what a known lane width alone gives);
* ``all-marks``: the joint fit on ALL the distances (a reference: it has seen the held-out ones);
* ``auto``: ``calib auto`` from screen.png alone (no marks; mask video_mask.png, default priors: the road
  standard, 3 m + 6 m dashes with 3.5 m lanes or 6 m + 12 m with 3.75 m lanes, chosen by the fit and the
  camera height prior; the chosen one is printed after the confidence);
* ``auto+half``: ``calib auto --marks`` with the fit half.

Prints a per-video table (mean over seeds) and the summary over all runs
(mean / median / worst), checks that the written camera is never worse
than the start on any run (exit 1 otherwise), and writes the text and a
JSON under ``runs/bench_calib/``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from centerloc3d.calibration.joint import SIGMA_PERPENDICULAR, calibrate_jointly  # noqa: E402
from centerloc3d.calibration.marks import mark_errors, mean_mark_row  # noqa: E402
from centerloc3d.calibration.robust import fit_camera  # noqa: E402
from centerloc3d.calibration.session import calibrate_from_marks, lines_intersection, split_marks  # noqa: E402
from centerloc3d.io.brnocompspeed import distance_marks, load_gt_data, load_system_result  # noqa: E402

SESSIONS = ROOT.parent / "shared" / "reference" / "brnocompspeed"
FREE_WITH_ROLL = ("focal", "tilt", "pan", "height", "roll")
METHODS = ("start", "legacy", "joint-noml", "joint cand.", "joint", "joint+lw", "joint+pp", "lines+lw", "all-marks",
           "auto", "auto+half")


def mean_rel(camera, marks) -> float:
    e = np.abs(mark_errors(camera, marks))
    return float(np.mean(np.where(np.isfinite(e), e, np.inf)))


def start_file(folder: Path) -> Path | None:
    auto = folder / "system_auto_calib.json"
    if auto.is_file():
        return auto
    others = sorted(folder.glob("system_*.json"))
    return others[0] if others else None


def image_calibration(folder: Path):
    """``calib auto``'s result on the session's screen.png (None when absent; the error text when it fails)."""
    import cv2

    from centerloc3d.calibration.from_image import calibrate_image

    image = cv2.imread(str(folder / "screen.png"))
    if image is None:
        return None
    mask_img = cv2.imread(str(folder / "video_mask.png"), cv2.IMREAD_GRAYSCALE)
    mask = None if mask_img is None else mask_img > 127
    try:
        return calibrate_image(image, mask)
    except ValueError as exc:
        return str(exc)


def bench_session(folder: Path, seeds) -> dict:
    from centerloc3d.cli.calib_auto import refine_auto

    gt = load_gt_data(folder / "gt_data.pkl")
    marks = distance_marks(gt)
    flags = [m["toVP1"] for m in gt["distanceMeasurement"]]
    start = load_system_result(start_file(folder)).camera((1920, 1080))
    lanes, ml = gt["laneDivLines"], gt["measurementLines"]
    all_fit = calibrate_jointly(start, marks, flags, fit_fraction=1.0, lane_lines=lanes, measurement_lines=ml).refined
    found = image_calibration(folder)
    width = found.lane_width if found is not None and not isinstance(found, str) else 3.5
    lines_only = fit_camera(start, [], parallel_lines=lanes, perpendicular_lines=ml, free=FREE_WITH_ROLL,
                            sigma_perpendicular=SIGMA_PERPENDICULAR, lane_width=width,
                            lane_row=mean_mark_row(marks))
    runs = []
    for seed in seeds:
        fit, held = split_marks(flags, 0.5, seed)
        fm, hm = [marks[i] for i in fit], [marks[i] for i in held]
        joint = calibrate_jointly(start, marks, flags, seed=seed, lane_lines=lanes, measurement_lines=ml)
        noml = calibrate_jointly(start, marks, flags, seed=seed, lane_lines=lanes)
        with_width = calibrate_jointly(start, marks, flags, seed=seed, lane_lines=lanes, measurement_lines=ml, lane_width=width)
        free_pp = calibrate_jointly(start, marks, flags, seed=seed, lane_lines=lanes, measurement_lines=ml,
                                    free_principal_point=True)
        legacy = calibrate_from_marks(start, marks, flags, seed=seed, road_vp=lines_intersection(lanes))
        row = {"seed": seed, "start": mean_rel(start, hm), "legacy": mean_rel(legacy.chosen, hm),
               "joint-noml": mean_rel(noml.chosen, hm), "joint cand.": mean_rel(joint.refined, hm),
               "joint": mean_rel(joint.chosen, hm), "joint+lw": mean_rel(with_width.chosen, hm),
               "joint+pp": mean_rel(free_pp.chosen, hm), "lines+lw": mean_rel(lines_only, hm), "all-marks": mean_rel(all_fit, hm),
               "kept_start": joint.kept_start}
        if found is not None and not isinstance(found, str):
            row["auto"] = mean_rel(found.result.camera, hm)
            row["auto+half"] = mean_rel(refine_auto(found.result.camera, found.lines, fm), hm)
        runs.append(row)
    info = {"start_file": start_file(folder).name, "n_marks": len(marks), "lane_width": width, "runs": runs}
    if isinstance(found, str):
        info["auto_error"] = found
    elif found is not None:
        info["auto_confidence"] = found.result.confidence
        info["auto_dash"] = list(found.dash)
        info["auto_lane_width"] = found.lane_width
        info["auto_all_marks"] = mean_rel(found.result.camera, marks)
    return info


def fmt(x: float) -> str:
    return f"{100 * x:8.2f}" if np.isfinite(x) else "     inf"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sessions", type=Path, default=SESSIONS)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(5)))
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_calib")
    args = parser.parse_args(argv)
    folders = sorted(p for p in args.sessions.glob("*") if (p / "gt_data.pkl").is_file() and start_file(p))
    if not folders:
        print(f"no BrnoCompSpeed session (gt_data.pkl + system_*.json) under {args.sessions}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    results = {p.name: bench_session(p, args.seeds) for p in folders}
    lines = [f"BrnoCompSpeed calibration benchmark: {len(folders)} session(s) under {args.sessions}, seeds {args.seeds}, "
             "fit on half of each direction's distances, scored on the other half",
             "mean |relative distance error| on the held-out distances (%), per video the mean over the seeds", ""]
    lines.append(f"{'session':<16} {'start file':<32}" + "".join(f"{m:>12}" for m in METHODS) + "  auto conf. (dashes)")
    for name, info in results.items():
        cells = []
        for m in METHODS:
            v = [r[m] for r in info["runs"] if m in r]
            cells.append(f"{fmt(np.mean(v)):>12}" if v else f"{'-':>12}")
        conf = (f"{info['auto_confidence']:.2f} ({info['auto_dash'][0]:g}+{info['auto_dash'][1]:g} m)"
                if "auto_confidence" in info else info.get("auto_error", "-")[:40])
        lines.append(f"{name:<16} {info['start_file']:<32}" + "".join(cells) + f"  {conf}")
    lines += ["", f"{'over all runs':<16} {'':<32}" + "".join(f"{m:>12}" for m in METHODS)]
    worse = []
    for stat, fn in (("mean", np.mean), ("median", np.median), ("worst", np.max)):
        cells = []
        for m in METHODS:
            v = [r[m] for info in results.values() for r in info["runs"] if m in r]
            cells.append(f"{fmt(fn(v)):>12}" if v else f"{'-':>12}")
        lines.append(f"{stat:<16} {'':<32}" + "".join(cells))
    for name, info in results.items():
        for r in info["runs"]:
            if r["joint"] > r["start"] + 1e-12:
                worse.append(f"{name} seed {r['seed']}: written {100 * r['joint']:.2f} % > start {100 * r['start']:.2f} %")
    n_runs = sum(len(i["runs"]) for i in results.values())
    kept = sum(r["kept_start"] for i in results.values() for r in i["runs"])
    lines += ["", f"joint: the start was kept on {kept} of {n_runs} runs; written camera worse than the start on "
              f"{len(worse)} run(s)" + ("".join("\n  " + w for w in worse)), f"took {time.perf_counter() - t0:.1f} s"]
    text = "\n".join(lines)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.txt").write_text(text + "\n", encoding="utf-8")
    (args.out / "results.json").write_text(json.dumps(results, indent=1, default=float) + "\n", encoding="utf-8")
    print(f"wrote {args.out / 'table.txt'} and {args.out / 'results.json'}")
    return 1 if worse else 0


if __name__ == "__main__":
    sys.exit(main())
