"""``centerloc3d export``: a checkpoint as an ONNX model (network, heads and the peak max-pool; decoding stays outside)."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a checkpoint as ONNX (heads + 3x3 peak max-pool in the graph; "
                                      "top-K, decoding and 3D outside, by 'centerloc3d predict --runtime onnxruntime')")
    p.add_argument("--checkpoint", required=True, help="checkpoint written by 'centerloc3d train' (best.pt / last.pt)")
    p.add_argument("--format", choices=("onnx",), default="onnx", help="export format (onnx)")
    p.add_argument("--out", required=True, help="output file (model.onnx)")
    p.add_argument("--input-size", type=int, nargs=2, metavar=("W", "H"), default=None,
                   help="network input size, multiples of 32 (default: the checkpoint's data.input_size)")
    p.add_argument("--dynamic-batch", action="store_true", help="any batch size (default: batch 1)")
    p.add_argument("--int8", action="store_true",
                   help="INT8 post-training static quantisation (onnxruntime, QDQ, per-channel weights), calibrated on "
                        "--calib-data; the heads' last convolutions, the heatmap's sigmoid/clamp and the peak max-pool "
                        "stay float32")
    p.add_argument("--calib-data", default=None, metavar="ROOT",
                   help="with --int8: SVLD-3D root whose frames calibrate the activation ranges (not the test set)")
    p.add_argument("--calib-frames", type=int, default=None, metavar="N",
                   help="with --int8: number of calibration frames, evenly spaced over the root (default 64)")
    p.add_argument("--calib-split", default=None, metavar="SPLIT",
                   help="with --int8: ImageSets/Main split of --calib-data to draw from (default: every annotated frame)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..engine.onnx_export import check_input_size, export_checkpoint

    size = check_input_size(args.input_size) if args.input_size is not None else None
    batch = "dynamic batch" if args.dynamic_batch else "batch 1"
    if not args.int8:
        for flag, value in (("--calib-data", args.calib_data), ("--calib-frames", args.calib_frames),
                            ("--calib-split", args.calib_split)):
            if value is not None:
                raise ValueError(f"{flag} needs --int8")
        out = export_checkpoint(args.checkpoint, args.out, size, args.dynamic_batch)
        print(f"exported {args.checkpoint} -> {out} (onnx, {batch})")
        return 0
    from ..engine.quantize import DEFAULT_CALIB_FRAMES, export_int8

    if args.calib_data is None:
        raise ValueError("--int8 needs --calib-data ROOT (an SVLD-3D root of frames like those to be predicted, not the test set)")
    frames = DEFAULT_CALIB_FRAMES if args.calib_frames is None else args.calib_frames
    out = export_int8(args.checkpoint, args.out, args.calib_data, frames, size, args.dynamic_batch, args.calib_split)
    print(f"exported {args.checkpoint} -> {out} (onnx int8, {batch}, calibrated on {args.calib_data})")
    return 0
