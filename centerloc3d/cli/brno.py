"""``centerloc3d brno``: BrnoCompSpeed sessions -> calibrations, error tables, SVLD-3D frames, background plates."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..calibration.marks import mark_errors
from ..calibration.session import calibrate_from_marks, lines_intersection, split_marks, start_from_vp1
from ..io.brnocompspeed import distance_errors, distance_marks, format_error_table, load_gt_data, load_system_result
from ..io.calib_files import read_camera_file
from ..io.files import write_bytes_atomic, write_text_atomic
from ..io.svld3d import DatasetLayout, write_calibration
from .calib import describe

SEEK_STRIDE = 25  # plate: above this frame step, seek rather than grab every frame


def add_parser(sub) -> None:
    p = sub.add_parser("brno", help="BrnoCompSpeed: calibrate a session from its marks, error tables, frames, plates")
    bs = p.add_subparsers(dest="brno_command", required=True)

    c = bs.add_parser("calibrate", help="refine a session's calibration on part of its measured distances, check on the rest",
                      description="Start from an automatic calibration (--result) or from the road vanishing point (--vp1), "
                                  "refine with refine_with_marks on a fit part of the session's measured distances, report "
                                  "residuals on the fit AND held-out distances, and write the camera that is not worse on "
                                  "the held-out distances than the start.")
    c.add_argument("--gt", required=True, help="the session's gt_data.pkl")
    start = c.add_mutually_exclusive_group(required=True)
    start.add_argument("--result", help="system_*.json whose camera_calibration is the start")
    start.add_argument("--vp1", nargs=2, type=float, metavar=("U", "V"),
                       help="road vanishing point (px): the start is built from it and the fit distances (VWL / focal scan, no roll)")
    c.add_argument("--pp", nargs=2, type=float, metavar=("U", "V"), help="principal point with --vp1 (default: the image centre)")
    c.add_argument("--image-size", nargs=2, type=int, default=(1920, 1080), metavar=("W", "H"))
    c.add_argument("--fit-fraction", type=float, default=0.5, help="share of the distances (of each direction) used to fit")
    c.add_argument("--seed", type=int, default=0, help="seed of the fit / held-out split")
    c.add_argument("--no-lane-vp", action="store_true",
                   help="do not turn the start to the vanishing point of the session's lane dividing lines")
    c.add_argument("--fit-roll", action="store_true", help="also fit the roll")
    c.add_argument("--report", help="also write the figures as JSON here")
    c.add_argument("--out", required=True, help="calibration XML to write (official format; calib_matrix when rolled)")
    c.set_defaults(func=run_calibrate)

    e = bs.add_parser("calib-eval", help="distance errors of a calibration on a session (BrnoCompSpeed's terms)")
    e.add_argument("--gt", required=True, help="the session's gt_data.pkl")
    cal = e.add_mutually_exclusive_group(required=True)
    cal.add_argument("--result", help="system_*.json")
    cal.add_argument("--calib", help="official calibration XML (or a system JSON)")
    e.add_argument("--image-size", nargs=2, type=int, default=(1920, 1080), metavar=("W", "H"))
    e.set_defaults(func=run_calib_eval)

    f = bs.add_parser("frames", help="extract video frames into an SVLD-3D scene folder ready for labelling")
    f.add_argument("--video", required=True)
    f.add_argument("--calib", required=True, help="calibration of the camera (official XML or system JSON)")
    f.add_argument("--out", required=True, help="SVLD-3D root (created; other scenes in it are kept)")
    f.add_argument("--scene", help="scene name (default: the video's file name without extension)")
    f.add_argument("--stride", type=int, default=1, help="keep one frame in N")
    f.add_argument("--start", type=int, default=0, help="first frame index")
    f.add_argument("--max-frames", type=int, help="stop after this many frames")
    f.add_argument("--mask", help="video_mask.png: pixels outside the mask (zero) are blacked out")
    f.add_argument("--quality", type=int, default=95, help="JPEG quality")
    f.set_defaults(func=run_frames)

    pl = bs.add_parser("plate", help="background plate: per-pixel temporal median over video frames, or consensus of a few stills",
                       description="--video: per-pixel temporal median over sampled frames. --images: a few stills of one "
                                   "camera, registered to the first (sub-pixel translation) and exposure-matched to it, then "
                                   "per pixel the largest set of agreeing frames (see centerloc3d.io.still_plate): moving "
                                   "vehicles are dropped, static ones (parked vehicles) kept.")
    source = pl.add_mutually_exclusive_group(required=True)
    source.add_argument("--video")
    source.add_argument("--images", nargs="+", metavar="IMAGE",
                        help="two or more stills of the same camera; the first is the reference (its calibration)")
    pl.add_argument("--tolerance", type=float, default=24.0, help="--images: grey levels within which two frames agree")
    pl.add_argument("--support-out", help="--images: also write the per-pixel number of agreeing frames (PNG, value x 60)")
    pl.add_argument("--out", required=True, help="image to write (.png recommended)")
    pl.add_argument("--frames", type=int, default=60, help="number of frames sampled")
    pl.add_argument("--stride", type=int, help="frame step (default: the frames spread over the whole video)")
    pl.add_argument("--start", type=int, default=0, help="first frame index")
    pl.add_argument("--mask", help="optional mask: pixels outside it are blacked out in the plate")
    pl.set_defaults(func=run_plate)


# --------------------------------------------------------------------------- calibrate
def _pct(x: float) -> str:
    return f"{100 * x:7.2f}" if math.isfinite(x) else "    inf"


def _stats(errors) -> dict:
    e = np.abs(np.asarray(errors, dtype=np.float64))
    e = np.where(np.isfinite(e), e, np.inf)
    if e.size == 0:
        return {"n": 0, "mean": math.nan, "median": math.nan, "p95": math.nan, "max": math.nan}
    return {"n": int(e.size), "mean": float(np.mean(e)), "median": float(np.median(e)),
            "p95": float(np.percentile(e, 95.0)), "max": float(np.max(e))}


def run_calibrate(args) -> int:
    gt = load_gt_data(args.gt)
    marks = distance_marks(gt)
    to_vp1 = [m["toVP1"] for m in gt["distanceMeasurement"]]
    size = tuple(args.image_size)
    fit, held = split_marks(to_vp1, args.fit_fraction, args.seed)
    print(f"session {args.gt}: {len(marks)} measured distances ({sum(to_vp1)} toward vp1, {len(marks) - sum(to_vp1)} across); "
          f"fit {len(fit)}, held out {len(held)} (fit fraction {args.fit_fraction}, seed {args.seed})")
    if args.result:
        start = load_system_result(args.result).camera(size)
        print(f"start: camera_calibration of {args.result}")
    else:
        if args.pp is not None and len(args.pp) != 2:
            raise ValueError("--pp needs two numbers")
        start, how = start_from_vp1(args.vp1, [marks[i] for i in fit], [to_vp1[i] for i in fit], size, args.pp)
        print(f"start: from --vp1 {tuple(args.vp1)} and the fit distances: {how} (roll 0)")
    road_vp = None
    if not args.no_lane_vp:
        try:
            road_vp = lines_intersection(gt["laneDivLines"])
            shift = float(np.linalg.norm(road_vp - start.vanishing_point()))
            print(f"road vanishing point of the {len(gt['laneDivLines'])} lane dividing lines: ({road_vp[0]:.2f}, {road_vp[1]:.2f}), "
                  f"{shift:.1f} px from the start's")
        except ValueError as exc:
            print(f"lane dividing lines not used ({exc})")
            road_vp = None
    try:
        result = calibrate_from_marks(start, marks, to_vp1, fit_fraction=args.fit_fraction, seed=args.seed,
                                      road_vp=road_vp, fit_roll=args.fit_roll)
    except ValueError as exc:
        if road_vp is None:
            raise
        print(f"lane vanishing point not usable ({exc}); refining from the start as it is")
        result = calibrate_from_marks(start, marks, to_vp1, fit_fraction=args.fit_fraction, seed=args.seed, fit_roll=args.fit_roll)
    print(f"refinement model chosen by leave-one-out on the fit distances: {result.model}")

    e_start, e_ref = mark_errors(result.start, marks), mark_errors(result.refined, marks)
    held_set = set(result.held_out)
    print(f"\n{'#':>3} {'part':<8} {'kind':<6} {'known m':>8} {'start m':>8} {'start %':>8} {'refined m':>9} {'refined %':>9}")
    for i, (m, es, er) in enumerate(zip(marks, e_start, e_ref)):
        print(f"{i:>3} {'held-out' if i in held_set else 'fit':<8} {'toVP1' if to_vp1[i] else 'across':<6} {m[2]:>8.3f} "
              f"{m[2] * (1 + es):>8.3f} {100 * es:>+8.2f} {m[2] * (1 + er):>9.3f} {100 * er:>+9.2f}")
    table = {}
    print(f"\n{'|relative error| %':<20} {'n':>3} {'start mean':>10} {'median':>7} {'p95':>7} {'max':>7} "
          f"{'refined mean':>12} {'median':>7} {'p95':>7} {'max':>7}")
    for part, idx in (("fit", result.fit), ("held-out", result.held_out), ("all", list(range(len(marks))))):
        s, r = _stats(e_start[idx]), _stats(e_ref[idx])
        table[part] = {"start": s, "refined": r}
        print(f"{part:<20} {s['n']:>3} {_pct(s['mean']):>10} {_pct(s['median'])} {_pct(s['p95'])} {_pct(s['max'])} "
              f"{_pct(r['mean']):>12} {_pct(r['median'])} {_pct(r['p95'])} {_pct(r['max'])}")
    print(f"\ndecision: {result.message}")
    cam = result.chosen
    print(describe(cam))
    write_calibration(cam, args.out)
    rolled = abs(cam.roll) > 1e-12
    centred = np.allclose(cam.principal_point, (cam.image_size[0] / 2, cam.image_size[1] / 2))
    note = "" if not rolled and centred else " (as calib_matrix: the camera has a roll or an off-centre principal point)"
    print(f"wrote {args.out}{note}")
    if args.report:
        report = {"gt": str(args.gt), "start": args.result or {"vp1": list(args.vp1)}, "fit": result.fit,
                  "held_out": result.held_out, "model": result.model, "kept_start": result.kept_start,
                  "message": result.message, "relative_errors": table,
                  "road_vp": None if road_vp is None else [float(v) for v in road_vp],
                  "chosen": {"focal": cam.focal, "tilt": cam.tilt, "pan": cam.pan, "height": cam.height,
                             "roll": cam.roll, "principal_point": list(cam.principal_point), "P": cam.P.tolist()}}
        write_text_atomic(args.report, json.dumps(report, indent=1, allow_nan=True) + "\n")
    return 0


def run_calib_eval(args) -> int:
    gt = load_gt_data(args.gt)
    size = tuple(args.image_size)
    source = args.result or args.calib
    cam = load_system_result(args.result).camera(size) if args.result else read_camera_file(args.calib, size)
    print(format_error_table(distance_errors(cam, gt), title=f"distance errors of {source} on {args.gt}"))
    return 0


# --------------------------------------------------------------------------- frames and plates
def _progress(iterable, total, desc):
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="frame", mininterval=0.5)


def _expected(count, start, stride, max_frames):
    if count is None:
        return max_frames
    n = max(0, (count - start + stride - 1) // stride)
    return n if max_frames is None else min(n, max_frames)


def run_frames(args) -> int:
    from ..io.video import iter_video_frames, read_mask, video_frame_count, write_image_atomic

    scene = args.scene or Path(args.video).stem
    if not scene or any(ch in scene for ch in "/\\ \t") or scene.startswith("."):
        raise ValueError(f"scene name {scene!r} is not usable as a file name (give --scene)")
    if not Path(args.calib).exists():
        raise FileNotFoundError(f"{args.calib}: calibration file not found")
    layout = DatasetLayout(args.out)
    total = _expected(video_frame_count(args.video), args.start, args.stride, args.max_frames)
    ids, mask = [], None
    for index, frame in _progress(iter_video_frames(args.video, args.stride, args.max_frames, args.start), total, "frames"):
        if not ids:  # first frame: size known, check the calibration and the mask against it
            h, w = frame.shape[:2]
            camera = read_camera_file(args.calib, (w, h))
            if args.mask:
                mask = read_mask(args.mask, (h, w))
        if mask is not None:
            frame = frame.copy()
            frame[~mask] = 0
        image_id = f"{scene}_{index:06d}"
        write_image_atomic(layout.image(image_id), frame, args.quality)
        ids.append(image_id)
    if not ids:
        raise ValueError(f"{args.video}: no frame could be read (start {args.start})")
    if Path(args.calib).suffix.lower() == ".xml":
        write_bytes_atomic(layout.calibration(scene), Path(args.calib).read_bytes())
    else:
        write_calibration(camera, layout.calibration(scene))
    (layout.root / "Annotations").mkdir(parents=True, exist_ok=True)
    try:
        others = [i for i in layout.read_split("test") if not i.startswith(f"{scene}_")]
    except FileNotFoundError:
        others = []
    layout.write_split("test", others + ids)
    print(f"wrote {len(ids)} frames of scene '{scene}' to {layout.root} (JPEGImages, Calib/{scene}.xml, "
          f"empty Annotations, ImageSets/Main/test.txt){' with the mask applied' if mask is not None else ''}")
    return 0


def run_plate(args) -> int:
    from ..io.video import iter_video_frames, read_mask, temporal_median, video_frame_count, write_image_atomic

    if args.images:
        return _plate_from_stills(args)
    if args.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {args.frames}")
    count = video_frame_count(args.video)
    stride = args.stride
    if stride is None:
        stride = max(1, (count - args.start) // args.frames) if count else 1
    total = _expected(count, args.start, stride, args.frames)
    seek = stride > SEEK_STRIDE  # long videos: jump instead of decoding every frame (exact indices do not matter here)
    frames = [frame for _, frame in _progress(iter_video_frames(args.video, stride, args.frames, args.start, seek=seek),
                                             total, "plate")]
    if not frames:
        raise ValueError(f"{args.video}: no frame could be read (start {args.start})")
    plate = temporal_median(np.stack(frames))
    if args.mask:
        plate[~read_mask(args.mask, plate.shape)] = 0
    write_image_atomic(args.out, plate)
    print(f"wrote {args.out}: temporal median of {len(frames)} frames (stride {stride}), {plate.shape[1]}x{plate.shape[0]}")
    return 0


def _plate_from_stills(args) -> int:
    """``brno plate --images``: consensus plate of a few stills (centerloc3d.io.still_plate), written atomically."""
    from ..io.still_plate import consensus_plate, read_stills
    from ..io.video import read_mask, write_image_atomic

    n = len(args.images)
    stack = read_stills(args.images, progress=lambda i, p: print(f"plate: reading {i + 1}/{n} {p}", flush=True))
    print(f"plate: registering and voting over {n} stills of {stack.shape[2]}x{stack.shape[1]} "
          f"(reference {args.images[0]}, tolerance {args.tolerance:g})", flush=True)
    result = consensus_plate(stack, reference=0, tolerance=args.tolerance)
    plate = result.plate
    if args.mask:
        plate = plate.copy()
        plate[~read_mask(args.mask, plate.shape)] = 0
    write_image_atomic(args.out, plate)
    counts = np.bincount(result.support.ravel(), minlength=n + 1)
    for path, (dx, dy), gain in zip(args.images, result.shifts, result.gains):
        print(f"  {path}: shift ({dx:+.2f}, {dy:+.2f}) px undone, gains B/G/R {gain[0]:.3f} {gain[1]:.3f} {gain[2]:.3f}")
    total = counts.sum()
    print("  agreeing frames per pixel: " + ", ".join(f"{k}: {100 * c / total:.2f} %" for k, c in enumerate(counts) if c))
    if args.support_out:
        write_image_atomic(args.support_out, (np.minimum(result.support, 4) * 60).astype(np.uint8))
    print(f"wrote {args.out}: consensus of {n} stills, {plate.shape[1]}x{plate.shape[0]}")
    return 0
