"""CPU benchmark of the CenterLoc3D network at 512x512, batch 1 (``make bench-model``).

Prints the per-part table of parameters and multiply-accumulates (backbone,
FPN, fusion, heads, total; the total also without transposed convolutions)
next to the paper's (34.95 M, 28.61 G), then per-image milliseconds of
backbone / neck (FPN + fusion) / heads / whole forward for eager fp32, channels_last and torch.compile
(inductor on channels_last, with freezing; failures are caught and printed),
the process's peak resident memory after each variant, and the time of
``centerloc3d.decode.decode`` (peaks, K = 100, and 3D localisation) when that
module is available.

Each part is timed on its own under ``torch.no_grad()`` with its real input
(2 warm-up runs, then 5 timed; median and min reported). Run it once: on a
shared 2-core machine it takes about 1-3 minutes, most of it compiling.
``--table-only`` prints the size table alone (a few seconds, no timing).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from centerloc3d.model import CenterLoc3D, count_macs, count_macs_by_part, count_parameters  # noqa: E402

PAPER_PARAMS_M = 34.95
PAPER_GMACS = 28.61
#: (submodule of CenterLoc3D, label) in the README's "Network" table
SIZE_PARTS = (("backbone", "backbone (no fc)"), ("fpn", "FPN P3-P7"),
              ("fusion", "upsampling + fusion"), ("heads", "heads"))


def size_table(model: nn.Module, size: int) -> str:
    """Parameters (:func:`count_parameters` of each submodule) and MACs per part, then the totals."""
    macs = count_macs_by_part(model, (size, size), parts=tuple(p for p, _ in SIZE_PARTS))
    macs_nodeconv = count_macs(model, (size, size), exclude=(nn.ConvTranspose2d,))
    params = count_parameters(model)
    total = sum(macs.values())
    lines = [f"{'part':<28}{'parameters':>14}{'MACs':>12}"]
    for part, label in SIZE_PARTS:
        lines.append(f"{label:<28}{count_parameters(getattr(model, part)) / 1e6:>12.3f} M{macs[part] / 1e9:>10.3f} G")
    if "other" in macs:
        lines.append(f"{'(outside the parts)':<28}{'':>14}{macs['other'] / 1e9:>10.3f} G")
    lines.append(f"{'total':<28}{params / 1e6:>12.3f} M{total / 1e9:>10.3f} G"
                 f"   (paper {PAPER_PARAMS_M} M {100 * (params / 1e6 / PAPER_PARAMS_M - 1):+.2f} %, "
                 f"{PAPER_GMACS} G {100 * (total / 1e9 / PAPER_GMACS - 1):+.1f} %)")
    lines.append(f"{'total w/o transposed convs':<28}{'':>14}{macs_nodeconv / 1e9:>10.3f} G"
                 f"   (as torchstat counts: paper {100 * (macs_nodeconv / 1e9 / PAPER_GMACS - 1):+.1f} %)")
    return "\n".join(lines)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (ru_maxrss is KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def time_ms(fn, warmup: int, repeat: int) -> tuple[float, float]:
    """``(median, min)`` wall milliseconds of ``fn()`` after ``warmup`` untimed calls."""
    with torch.no_grad():
        for _ in range(warmup):
            fn()
        samples = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples), min(samples)


def part_functions(model: CenterLoc3D, x: torch.Tensor, compile_fn=None):
    """Callables for backbone, neck, heads and the whole network, each fed its real input."""
    backbone, neck, heads = model.backbone, model.neck, model.heads
    if compile_fn is not None:
        backbone, neck, heads = compile_fn(backbone), compile_fn(neck), compile_fn(heads)
    with torch.no_grad():
        feats = backbone(x)
        fused = neck(*feats)
    return {
        "backbone": lambda: backbone(x),
        "neck": lambda: neck(*feats),
        "heads": lambda: heads(fused),
        "total": lambda: heads(neck(*backbone(x))),
    }


def bench_variant(name, model, x, args, compile_fn=None):
    row = {"variant": name}
    t0 = time.perf_counter()
    try:
        fns = part_functions(model, x, compile_fn)
        row["setup_s"] = time.perf_counter() - t0
        for part, fn in fns.items():
            row[part] = time_ms(fn, args.warmup, args.repeat)
    except Exception as exc:  # torch.compile needs a working C++ toolchain, etc.
        row["error"] = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
        if args.verbose:
            traceback.print_exc()
    row["peak_rss_mb"] = peak_rss_mb()
    return row


def bench_decode(model, x, args):
    try:
        from centerloc3d.decode import decode
    except ImportError as exc:
        return f"decode: not available ({exc})"
    # Paper scene A (1920x1080) letterboxed to 512x512: P_input = A @ P
    f, tilt, pan, h = 2878.13, 0.17874, 0.26604, 10.11908
    try:
        from centerloc3d.geometry import CameraModel
        P = CameraModel(f, tilt, pan, h, (1920, 1080)).P
    except Exception as exc:
        return f"decode: camera for scene A unavailable ({type(exc).__name__}: {exc})"
    s = 512 / 1920
    A = np.array([[s, 0, 0], [0, s, (512 - 1080 * s) / 2], [0, 0, 1]])
    P_in = torch.as_tensor(A @ P, dtype=torch.float64)[None]
    A_in = torch.as_tensor(A, dtype=torch.float64)[None]
    with torch.no_grad():
        outputs = model(x)
    try:
        dets = decode(outputs, P_in, A_in, K=100, score_threshold=0.0)
        n = len(dets[0].score) if hasattr(dets[0], "score") else "?"
        med, best = time_ms(lambda: decode(outputs, P_in, A_in, K=100, score_threshold=0.0), 2, 20)
    except Exception as exc:
        return f"decode: failed ({type(exc).__name__}: {exc})"
    return f"decode + 3D localisation, K=100 (score_threshold=0, {n} boxes kept): median {med:.2f} ms, min {best:.2f} ms per image"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--backbone", default="resnet50")
    ap.add_argument("--upsample", default="deconv", choices=("deconv", "bilinear"), help="CenterLoc3D(upsample=...)")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--verbose", action="store_true", help="print tracebacks of failures")
    ap.add_argument("--table-only", action="store_true",
                    help="print the per-part parameter / MAC table and exit (no timing)")
    args = ap.parse_args(argv)

    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs; "
          f"{args.backbone} ({args.upsample} upsampling) at {args.size}x{args.size}, batch 1, fp32")
    model = CenterLoc3D(backbone=args.backbone, upsample=args.upsample).eval()
    print(size_table(model, args.size))
    if args.table_only:
        return 0
    print(f"peak RSS after building: {peak_rss_mb():.0f} MB")

    x = torch.randn(1, 3, args.size, args.size)
    rows = [bench_variant("eager fp32", model, x, args)]
    model_cl = model.to(memory_format=torch.channels_last)
    x_cl = x.contiguous(memory_format=torch.channels_last)
    rows.append(bench_variant("channels_last", model_cl, x_cl, args))
    if not args.no_compile:
        def compile_fn(module):
            import torch._inductor.config as inductor_config
            inductor_config.freezing = True
            return torch.compile(module)
        rows.append(bench_variant("compile+cl+freeze", model_cl, x_cl, args, compile_fn))

    parts = ("backbone", "neck", "heads", "total")
    print()
    print(f"{'variant':<19}" + "".join(f"{p + ' ms':>18}" for p in parts) + f"{'peak RSS':>11}{'setup':>9}")
    for row in rows:
        line = f"{row['variant']:<19}"
        if "error" in row:
            line += f"  FAILED: {row['error']}"[:72].ljust(72)
        else:
            line += "".join(f"{row[p][0]:>10.1f} (min {row[p][1]:>4.0f})" for p in parts)
        line += f"{row['peak_rss_mb']:>8.0f} MB"
        if "setup_s" in row:
            line += f"{row['setup_s']:>7.1f} s"
        print(line)
    print(f"(median of {args.repeat} after {args.warmup} warm-ups; 'total' is one call of the whole network; "
          "peak RSS is the process's peak so far; setup includes compilation)")
    for row in rows:
        if "error" not in row:
            print(f"{row['variant']}: {1e3 / row['total'][0]:.2f} images/s (forward only)")
    print()
    print(bench_decode(model.to(memory_format=torch.contiguous_format), x, args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
