"""CPU benchmark of one training step, float32 against bfloat16 autocast (``make bench-train``).

One step = forward, the full CenterLoc3D loss on real targets, backward and
Adam, on a batch of the demo's configuration (configs/demo.yaml: ResNet-18,
128-channel FPN, 512x288 input, batch 8), channels_last. The batch is made
of synthetic frames rendered by simgen for the scene demo_A, so the loss
sees real targets. Reports the median and min of the timed steps and the
bfloat16 speed-up; ``schedule.cpu_bf16: true`` turns the same autocast on in
``centerloc3d train``. Data loading is not included (the trainer overlaps it
with the step in its worker processes).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402


def make_batch(root: Path, input_size, batch: int):
    """A collated batch of ``batch`` generated frames of scenes/demo_A.yaml at ``input_size``."""
    import subprocess

    from centerloc3d.data.dataset import Source, SVLD3DDataset, collate

    subprocess.run([str(Path(sys.executable).with_name("simgen")), "generate", "--scene", str(ROOT / "scenes" / "demo_A.yaml"),
                    "--num", str(batch), "--out", str(root), "--seed", "0", "--workers", "1", "--quiet"], check=True)
    ds = SVLD3DDataset([Source(str(root))], input_size=input_size, resize="resize", augment=None, max_objects=64)
    return collate([ds[i] for i in range(batch)])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=288)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=6)
    args = ap.parse_args(argv)

    from centerloc3d.losses import CenterLoc3DLoss
    from centerloc3d.model import CenterLoc3D

    size = (args.width, args.height)
    with tempfile.TemporaryDirectory() as tmp:
        images, targets, _ = make_batch(Path(tmp) / "frames", size, args.batch)
    images = images.contiguous(memory_format=torch.channels_last)
    targets["P"] = targets["P"].to(torch.float32)
    targets["input_size"] = torch.tensor(size, dtype=torch.float32)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU capability "
          f"{torch.backends.cpu.get_cpu_capability()}; ResNet-18, FPN 128, {args.width}x{args.height}, batch {args.batch}")
    results = {}
    for name, dtype in (("float32", None), ("bfloat16 autocast", torch.bfloat16)):
        torch.manual_seed(0)
        model = CenterLoc3D(backbone="resnet18", fpn_channels=128).to(memory_format=torch.channels_last).train()
        criterion = CenterLoc3DLoss()
        optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)

        def step():
            with torch.autocast("cpu", dtype=dtype or torch.bfloat16, enabled=dtype is not None):
                outputs = model(images)
            loss, _ = criterion({k: v.float() for k, v in outputs.items()}, targets)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            return float(loss.detach())

        for _ in range(args.warmup):
            step()
        seconds, losses = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            losses.append(step())
            seconds.append(time.perf_counter() - t0)
        results[name] = statistics.median(seconds)
        print(f"{name:>18}: median {statistics.median(seconds):.3f} s, min {min(seconds):.3f} s per step "
              f"({args.batch / statistics.median(seconds):.1f} images/s); losses {losses[0]:.3f} -> {losses[-1]:.3f}")
    print(f"bfloat16 speed-up: {results['float32'] / results['bfloat16 autocast']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
