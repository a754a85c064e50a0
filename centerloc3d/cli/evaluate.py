"""``centerloc3d eval``: the paper's metrics for a checkpoint on a dataset split."""
from __future__ import annotations


def add_parser(sub) -> None:
    from .predict import add_decoding_arguments

    p = sub.add_parser("eval", help="evaluate a checkpoint: AP3D, AP2D, P_loc/E_loc, P_dim/E_dim, FPS, plots")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True, help="SVLD-3D dataset root")
    p.add_argument("--split", default="test", help="ImageSets/Main split (default test; 'all' for every annotation)")
    p.add_argument("--flat-list", default=None, help="evaluate an official DATA2021_*.txt list instead of a split")
    p.add_argument("--out", default=None, help="report folder (default: next to the checkpoint, eval_<split>)")
    p.add_argument("--region", nargs=2, type=float, metavar=("ALONG", "ACROSS"),
                   help="D_r in metres for every scene (default: from the scene files in a simgen dataset's manifest; "
                        "needed for other data)")
    p.add_argument("--official-matching", action="store_true",
                   help="P_loc/P_dim with the official many-to-many counting instead of one-to-one matches")
    p.add_argument("--K", type=int, default=None)
    p.add_argument("--score-threshold", type=float, default=None)
    p.add_argument("--operating-threshold", type=float, default=None, metavar="SCORE",
                   help="the report's operating point: vehicles found by distance and detections on nothing at this "
                        "score (default: the checkpoint's eval.predict_threshold; none without one)")
    p.add_argument("--one-class-per-peak", choices=("true", "false"), default=None,
                   help="decode one class per peak (true) or peaks per class (false); default: the checkpoint's eval section")
    add_decoding_arguments(p)
    p.add_argument("--runtime", choices=("torch", "onnxruntime"), default="torch",
                   help="network runtime (default torch; onnxruntime: CPU, the same preprocessing, decoding and metrics)")
    p.add_argument("--onnx", default=None, metavar="MODEL.onnx",
                   help="with --runtime onnxruntime: a model written by 'centerloc3d export' of this checkpoint, "
                        "float32 or --int8 (default: the checkpoint exported on the fly, cached next to it)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys
    from pathlib import Path

    from ..engine.evaluate import evaluate_checkpoint, headline, skipped_line
    from ..metrics.operating_point import summary_line

    split = None if args.split == "all" else args.split
    out = Path(args.out) if args.out else Path(args.checkpoint).parent / f"eval_{args.split}"
    result = evaluate_checkpoint(args.checkpoint, args.data, split, out, region=args.region,
                                 one_to_one=not args.official_matching, K=args.K, score_threshold=args.score_threshold,
                                 flat_list=args.flat_list, progress=not args.quiet,
                                 one_class_per_peak=None if args.one_class_per_peak is None else args.one_class_per_peak == "true",
                                 runtime=args.runtime, onnx=args.onnx, placement=args.placement,
                                 operating_threshold=args.operating_threshold, raw_sizes=args.raw_sizes,
                                 far_view=args.far_view, size_anchor=args.size_anchor, max_distance=args.max_distance)
    print(headline(result))
    if result["operating_point"] is not None:
        print(summary_line(result["operating_point"]))
    print(f"report: {out / 'report.md'}")
    if result["settings"]["skipped_files"]:
        print(f"centerloc3d: warning: {skipped_line(result['settings']['skipped_files'])}", file=sys.stderr)
    return 0
