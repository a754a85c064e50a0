"""``centerloc3d calibrate-sizes``: a copy of a checkpoint whose decoded sizes match a camera's labels."""
from __future__ import annotations

from .predict import add_camera_arguments, camera_kwargs


def add_parser(sub) -> None:
    from ..constants import SIZE_ANCHORS
    from ..engine.size_calibration import MIN_COUNT

    p = sub.add_parser("calibrate-sizes", help="set a checkpoint's eval.size_scale so that its mean decoded size per "
                                               "class on unlabelled frames of a camera equals that of the camera's "
                                               "reference labels (output transformation)")
    p.add_argument("input", metavar="FRAMES", help="unlabelled frames of the camera: an image, a folder of images or a video")
    p.add_argument("--checkpoint", required=True, help="checkpoint written by 'centerloc3d train'")
    add_camera_arguments(p)
    p.add_argument("--reference", required=True, metavar="LABELS",
                   help="labels of the camera whose sizes to match: an SVLD-3D root, an annotation XML or an official "
                        "DATA2021_*.txt list (only their sizes are read)")
    p.add_argument("--out", required=True, help="the calibrated checkpoint (may be --checkpoint itself: replaced atomically)")
    p.add_argument("--min-count", type=int, default=MIN_COUNT,
                   help=f"least detections and reference labels of a class to calibrate it (default {MIN_COUNT})")
    p.add_argument("--score-threshold", type=float, default=None,
                   help="the detections measured (default: the checkpoint's operating point, eval.predict_threshold)")
    p.add_argument("--anchor", choices=SIZE_ANCHORS, default="bottom",
                   help="what the calibration keeps of a decoded box (eval.size_anchor): bottom (its bottom face's "
                        "centre: the box grows upwards where the network's box stood; the default) or centroid (its 2D "
                        "centroid, back-projected again at the calibrated half height: the paper's eq. 6 with the "
                        "calibrated height)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..engine.size_calibration import calibrate_checkpoint, calibration_table

    record = calibrate_checkpoint(args.checkpoint, args.input, args.reference, args.out, **camera_kwargs(args),
                                  min_count=args.min_count, progress=not args.quiet,
                                  score_threshold=args.score_threshold, anchor=args.anchor)
    print(f"size calibration on {record['n_frames']} frames of {args.input} against {args.reference}:")
    print(calibration_table(record))
    print(f"eval.size_scale: {record['size_scale']} -> {args.out}")
    return 0
