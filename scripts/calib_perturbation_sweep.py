"""BrnoCompSpeed session calibration from perturbed starts (``make bench-calib-sweep``).

Starts from a session's automatic calibration (default: session0_left,
``system_dubska_optimal_calib.json``), perturbs it deterministically, and runs
``centerloc3d brno calibrate --result START --seed S`` (the CLI's own parser and
``run_calibrate``, in this process) on every perturbed start for every split
seed; prints per run the start's, the refined camera's and the written
camera's mean relative distance error on the fit and held-out halves, then
the summary (per split seed and over all runs: mean and worst held-out error
of the written camera). It checks the rule of ``brno calibrate``: the written
camera is never worse on the held-out distances than the start (exit 1 if a
run breaks it).

Perturbation ``k`` (``numpy.random.default_rng([seed, k])``, in the
calibration's vanishing-point form; pp kept):

* vp1 moved by 15-45 px in a uniformly drawn direction;
* vp2 moved by -1500..+1500 px along the line vp1 -> vp2 (the horizon; this
  changes the focal length, ``f^2 = -(vp1 - pp) . (vp2 - pp)``), drawn again
  while the move leaves no focal (f^2 <= 0: a camera whose vp2 is close to the
  image centre, as session5_left's);
* the scale then set so that the perturbed start's mean relative error on all
  the session's distances is a target drawn in 10-12 % (larger or smaller
  than the best scale for that camera, by a drawn sign; distances are linear
  in the scale, so this is a 1-D root).

``--keep DIR`` writes the perturbed starts (``start_KK.json``, system-result
format), the written calibrations and the CLI's JSON reports there, so each
run can be repeated with ``centerloc3d brno calibrate --gt ... --result
DIR/start_KK.json --seed S --out c.xml``. Takes a few seconds of CPU.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, minimize_scalar

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from centerloc3d.calibration.marks import mark_errors  # noqa: E402
from centerloc3d.calibration.session import split_marks  # noqa: E402
from centerloc3d.cli import brno as brno_cli  # noqa: E402
from centerloc3d.geometry import CameraModel  # noqa: E402
from centerloc3d.io.brnocompspeed import distance_marks, load_gt_data, load_system_result  # noqa: E402

SESSION = ROOT.parent / "shared" / "reference" / "brnocompspeed" / "session0_left"
VP1_SHIFT_PX = (15.0, 45.0)
VP2_SHIFT_PX = 1500.0
START_ERROR = (0.10, 0.12)
MAX_DRAWS = 100


def mean_rel_error(calibration: dict, marks, image_size) -> float:
    cam = CameraModel.from_vanishing_points(calibration["vp1"], calibration["vp2"], calibration["pp"],
                                            calibration["scale"], image_size)
    e = np.abs(mark_errors(cam, marks))
    return float(np.mean(np.where(np.isfinite(e), e, np.inf)))


def perturb(calibration: dict, marks, image_size, seed: int, k: int) -> dict:
    """Perturbation ``k`` of ``calibration`` (module docstring); returns a new ``{vp1, vp2, pp, scale}``."""
    rng = np.random.default_rng([seed, k])
    vp1, vp2 = np.asarray(calibration["vp1"], float), np.asarray(calibration["vp2"], float)
    angle = rng.uniform(0.0, 2.0 * math.pi)
    new_vp1 = vp1 + rng.uniform(*VP1_SHIFT_PX) * np.array([math.cos(angle), math.sin(angle)])
    horizon = (vp2 - vp1) / np.linalg.norm(vp2 - vp1)
    pp = np.asarray(calibration["pp"], float)
    for _ in range(MAX_DRAWS):  # a vp2 with no focal (-(vp1 - pp) . (vp2 - pp) <= 0) is drawn again
        new_vp2 = vp2 + rng.uniform(-VP2_SHIFT_PX, VP2_SHIFT_PX) * horizon
        if -np.dot(new_vp1 - pp, new_vp2 - pp) > 0:
            break
    else:
        raise ValueError(f"perturbation {k}: no vp2 within {VP2_SHIFT_PX} px admits a focal in {MAX_DRAWS} draws")
    target = rng.uniform(*START_ERROR)
    larger = bool(rng.integers(2))
    out = {"vp1": new_vp1, "vp2": new_vp2, "pp": pp, "scale": float(calibration["scale"])}
    base = out["scale"]

    def err(factor):
        return mean_rel_error({**out, "scale": base * factor}, marks, image_size)

    best = minimize_scalar(err, bounds=(0.25, 4.0), method="bounded", options={"xatol": 1e-9}).x
    if err(best) < target:  # otherwise the camera alone is already off by more than the target: best scale
        lo, hi = (best, 4.0) if larger else (0.25, best)
        best = brentq(lambda f: err(f) - target, lo, hi, xtol=1e-12)
    out["scale"] = base * best
    return out


def run_cli(argv) -> dict:
    """``centerloc3d brno calibrate ARGV`` through the CLI's parser and ``run_calibrate``; returns its --report."""
    parser = argparse.ArgumentParser(prog="centerloc3d")
    brno_cli.add_parser(parser.add_subparsers(dest="group", required=True))
    args = parser.parse_args(["brno", "calibrate", *argv])
    with contextlib.redirect_stdout(io.StringIO()):
        rc = args.func(args)
    if rc:
        raise RuntimeError(f"centerloc3d brno calibrate {' '.join(argv)}: exit code {rc}")
    return json.loads(Path(args.report).read_text(encoding="utf-8"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gt", default=str(SESSION / "gt_data.pkl"))
    ap.add_argument("--result", default=str(SESSION / "system_dubska_optimal_calib.json"), help="calibration to perturb")
    ap.add_argument("--perturbations", type=int, default=12)
    ap.add_argument("--splits", type=int, default=3, help="split seeds 0 .. N-1 (brno calibrate --seed)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the perturbations")
    ap.add_argument("--fit-fraction", type=float, default=0.5)
    ap.add_argument("--no-lane-vp", action="store_true", help="passed to brno calibrate")
    ap.add_argument("--image-size", nargs=2, type=int, default=(1920, 1080))
    ap.add_argument("--keep", help="folder for the perturbed starts, written calibrations and reports (default: a temporary one)")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    size = tuple(args.image_size)
    gt = load_gt_data(args.gt)
    marks = distance_marks(gt)
    to_vp1 = [m["toVP1"] for m in gt["distanceMeasurement"]]
    original = load_system_result(args.result).calibration
    ref_cam = load_system_result(args.result).camera(size)
    print(f"session {args.gt}: {len(marks)} distances; {args.perturbations} perturbations of {args.result} "
          f"(seed {args.seed}) x split seeds 0-{args.splits - 1}, fit fraction {args.fit_fraction}"
          f"{', no lane vanishing point' if args.no_lane_vp else ''}")
    print(f"unperturbed start: mean relative error {100 * mean_rel_error(original, marks, size):.2f} % on all distances")

    with contextlib.ExitStack() as stack:
        out = Path(args.keep) if args.keep else Path(stack.enter_context(tempfile.TemporaryDirectory()))
        out.mkdir(parents=True, exist_ok=True)
        print(f"\n{'start':>5} {'vp1 moved':>9} {'vp2 moved':>9} {'scale':>7} {'split':>5} "
              f"{'start fit':>9} {'held':>6} {'refined fit':>11} {'held':>6} {'written held':>12} {'orig. held':>10}  kept")
        runs = []
        for k in range(args.perturbations):
            cal = perturb(original, marks, size, args.seed, k)
            start_json = out / f"start_{k:02d}.json"
            start_json.write_text(json.dumps({"camera_calibration": {key: np.asarray(v).tolist() if key != "scale" else v
                                                                     for key, v in cal.items()}, "cars": []}) + "\n")
            d1 = float(np.linalg.norm(cal["vp1"] - original["vp1"]))
            d2 = float(np.dot(cal["vp2"] - original["vp2"], (original["vp2"] - original["vp1"])
                              / np.linalg.norm(original["vp2"] - original["vp1"])))
            ds = cal["scale"] / original["scale"] - 1.0
            for s in range(args.splits):
                stem = out / f"start_{k:02d}_seed{s}"
                rep = run_cli(["--gt", args.gt, "--result", str(start_json), "--seed", str(s),
                               "--fit-fraction", str(args.fit_fraction), "--image-size", *map(str, size),
                               "--out", f"{stem}.xml", "--report", f"{stem}.json", *(["--no-lane-vp"] if args.no_lane_vp else [])])
                e = rep["relative_errors"]
                written = "start" if rep["kept_start"] else "refined"
                _, held = split_marks(to_vp1, args.fit_fraction, s)
                orig_held = float(np.mean(np.abs(mark_errors(ref_cam, [marks[i] for i in held]))))
                run = {"start": k, "split": s, "vp1_px": d1, "vp2_px": d2, "scale": ds,
                       "start_fit": e["fit"]["start"]["mean"], "start_held": e["held-out"]["start"]["mean"],
                       "refined_fit": e["fit"]["refined"]["mean"], "refined_held": e["held-out"]["refined"]["mean"],
                       "written_held": e["held-out"][written]["mean"], "original_held": orig_held,
                       "kept_start": rep["kept_start"], "model": rep["model"]}
                runs.append(run)
                print(f"{k:>5} {d1:>6.1f} px {d2:>+6.0f} px {100 * ds:>+6.1f}% {s:>5} "
                      f"{100 * run['start_fit']:>8.2f}% {100 * run['start_held']:>5.2f}% "
                      f"{100 * run['refined_fit']:>10.2f}% {100 * run['refined_held']:>5.2f}% "
                      f"{100 * run['written_held']:>11.2f}% {100 * orig_held:>9.2f}%  {'start' if rep['kept_start'] else 'refined'}")
        if args.keep:
            (out / "sweep.json").write_text(json.dumps(runs, indent=1) + "\n")

    held = np.array([r["written_held"] for r in runs])
    start_held = np.array([r["start_held"] for r in runs])
    print("\n(mean |relative error| of the distances of each half; 'written' is the camera brno calibrate writes,"
          " 'orig.' the unperturbed calibration on the same held-out half)")
    for s in range(args.splits):
        h = np.array([r["written_held"] for r in runs if r["split"] == s])
        o = next(r["original_held"] for r in runs if r["split"] == s)
        print(f"split seed {s}: written held-out mean {100 * h.mean():.2f} %, worst {100 * h.max():.2f} % "
              f"over {h.size} starts (unperturbed calibration: {100 * o:.2f} %)")
    per_seed = [np.mean([r["written_held"] for r in runs if r["split"] == s]) for s in range(args.splits)]
    print(f"start held-out {100 * start_held.min():.2f}-{100 * start_held.max():.2f} %")
    print(f"summary over {len(runs)} runs: written held-out mean {100 * held.mean():.2f} %, worst {100 * held.max():.2f} %; "
          f"per split seed {100 * min(per_seed):.2f}-{100 * max(per_seed):.2f} %; "
          f"refined camera written in {sum(not r['kept_start'] for r in runs)}, start kept in "
          f"{sum(r['kept_start'] for r in runs)}")
    broken = [r for r in runs if not r["written_held"] <= r["start_held"]]
    print(f"rule 'written camera never worse on the held-out half than the start': "
          f"{'holds in every run' if not broken else f'BROKEN in {len(broken)} runs'}")
    print(f"took {time.perf_counter() - t0:.1f} s")
    return 1 if broken else 0


if __name__ == "__main__":
    raise SystemExit(main())
