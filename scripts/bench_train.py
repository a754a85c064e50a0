"""CPU benchmark of one training step, float32 against bfloat16 autocast (``make bench-train``).

One step is the trainer's own (``Trainer.losses`` then ``Trainer.optimise``:
forward, the full CenterLoc3D loss, backward, Adam) for configs/demo.yaml
(its backbone, FPN, input size and batch, channels_last) with
``schedule.cpu_bf16`` forced off and on (``false`` / ``true``, whatever ``auto``
would choose here; the timing is ``centerloc3d.engine.machine_info.time_training_step``,
which ``centerloc3d info --config`` uses too). The batch is made of frames rendered by
simgen for the scene demo_A, so the loss sees real targets. Reports the
median and min of the timed steps and the bfloat16 speed-up. Data loading is
not included (the trainer overlaps it with the step in its worker processes).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "demo.yaml"))
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=6)
    args = ap.parse_args(argv)

    from centerloc3d.data.dataset import collate
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.machine_info import DEFAULT_SCENE, render_frames, time_training_step
    from centerloc3d.engine.train import Trainer

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        batch = load_train_config(args.config).schedule.batch_size
        frames = render_frames(DEFAULT_SCENE, batch, Path(tmp) / "frames")
        for name, bf16 in (("float32", False), ("bfloat16 autocast", True)):
            cfg = load_train_config(args.config, {
                "data": {"train": [{"root": str(frames)}], "val": [{"root": str(frames)}], "workers": 0},
                "augment": {"enabled": False}, "log": {"tensorboard": False}, "schedule": {"cpu_bf16": bf16}})
            trainer = Trainer(cfg, Path(tmp) / name, progress=False, allow_shared_val=True)
            images, targets, _ = collate([trainer.train_ds[i] for i in range(batch)])
            if not results:
                print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU capability "
                      f"{torch.backends.cpu.get_cpu_capability()}; {cfg.model.get('backbone')}, "
                      f"input {cfg.data.input_size[0]}x{cfg.data.input_size[1]}, batch {batch} ({Path(args.config).name})")
            timing = time_training_step(trainer, images, targets, warmup=args.warmup, repeat=args.repeat)
            results[name], losses = timing["median"], timing["losses"]
            print(f"{name:>18}: median {results[name]:.3f} s, min {timing['min']:.3f} s per step "
                  f"({batch / results[name]:.1f} images/s); losses {losses[0]:.3f} -> {losses[-1]:.3f}")
    print(f"bfloat16 speed-up: {results['float32'] / results['bfloat16 autocast']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
