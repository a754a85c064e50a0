"""``centerloc3d brno``: BrnoCompSpeed sessions -> calibrations, error tables, SVLD-3D frames, background plates."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.brnocompspeed import distance_errors, format_error_table, load_gt_data, load_system_result
from ..io.calib_files import read_camera_file
from ..io.files import write_bytes_atomic
from ..io.svld3d import DatasetLayout, write_calibration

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
    c.add_argument("--fit-roll", action="store_true", help="also fit the roll (joint: the default when measurement lines are used)")
    c.add_argument("--method", choices=("joint", "legacy"), default="joint",
                   help="joint (default): robust soft_l1 fit to the fit distances, lane dividing lines and measurement "
                        "lines, principal point fixed; legacy: refine_with_marks from the lane-line vanishing point")
    c.add_argument("--no-measurement-lines", action="store_true",
                   help="joint: do not use the session's measurement lines (road-perpendicular, through vp2)")
    c.add_argument("--lane-width", type=float, metavar="M",
                   help="joint: known mean lane width (m) between neighbouring lane dividing lines, used as a scale "
                        "beside the distances (e.g. 3.5; 3.75 on motorways)")
    c.add_argument("--lane-width-sigma", type=float, default=0.05, metavar="S",
                   help="joint: relative uncertainty of --lane-width (default 0.05)")
    c.add_argument("--free-pp", action="store_true",
                   help="joint: also fit the principal point (default: fixed at the start's)")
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
def run_calibrate(args) -> int:
    from .brno_calibrate import run_calibrate as run

    return run(args)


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
