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
    p.set_defaults(func=run)


def run(args) -> int:
    from ..engine.onnx_export import check_input_size, export_checkpoint

    size = check_input_size(args.input_size) if args.input_size is not None else None
    out = export_checkpoint(args.checkpoint, args.out, size, args.dynamic_batch)
    print(f"exported {args.checkpoint} -> {out} (onnx, {'dynamic batch' if args.dynamic_batch else 'batch 1'})")
    return 0
