"""INT8 against float32: batch-1 network latency of torch, onnxruntime float32 and onnxruntime int8, in one process.

Usage (after `make demo`, or `scripts/demo.py --out D`):

    C=runs/demo/train/best.pt
    centerloc3d export --checkpoint $C --format onnx --out runs/demo/model.onnx
    centerloc3d export --checkpoint $C --format onnx --int8 --calib-data runs/demo/data --out runs/demo/model_int8.onnx
    python scripts/bench_int8.py $C runs/demo/model.onnx runs/demo/model_int8.onnx runs/demo/test [--out results.json]

One test frame, preprocessed as the Predictor does; two interleaved rounds of 5 warm-up and 20 timed runs per
runner; the figure is the median of the 40 (the accuracy comes from `centerloc3d eval --runtime onnxruntime`).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from centerloc3d.engine.inference import Predictor  # noqa: E402
from centerloc3d.engine.quantize import calibration_inputs  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("fp32_onnx")
    ap.add_argument("int8_onnx")
    ap.add_argument("frames", help="an SVLD-3D root; its first frame is the input")
    ap.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    runners = {"torch": Predictor.from_checkpoint(args.checkpoint),
               "onnxruntime fp32": Predictor.from_checkpoint(args.checkpoint, runtime="onnxruntime", onnx=args.fp32_onnx),
               "onnxruntime int8": Predictor.from_checkpoint(args.checkpoint, runtime="onnxruntime", onnx=args.int8_onnx)}
    x = torch.from_numpy(calibration_inputs(args.frames, args.checkpoint, runners["torch"].input_size, 1)[0][0])
    samples: dict[str, list[float]] = {}
    with torch.no_grad():
        for _ in range(2):  # interleaved rounds: a load change hits every runner alike
            for name, predictor in runners.items():
                for _ in range(5):
                    predictor.runner(x)
                for _ in range(20):
                    t0 = time.perf_counter()
                    predictor.runner(x)
                    samples.setdefault(name, []).append(time.perf_counter() - t0)
    out = {k: {"median_ms": 1e3 * float(np.median(v)), "min_ms": 1e3 * float(np.min(v))} for k, v in samples.items()}
    print(f"input {tuple(x.shape)}, torch threads {torch.get_num_threads()}")
    for name, v in out.items():
        print(f"{name:18s} median {v['median_ms']:.2f} ms  min {v['min_ms']:.2f} ms  ({1e3 / v['median_ms']:.1f} /s)")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
