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

The demo's CPU budget is 25 minutes on a 2-core CPU where the float32 step of
the reference network (configs/bench_reference.yaml, the former demo network)
took 3.53 s; that step is timed here too, in the same process, and the budget
is printed scaled to this machine: 25 min x (its step here / 3.53 s).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

REFERENCE_STEP_S = 3.53  # float32 step of configs/bench_reference.yaml on the CPU the 25-minute budget was set on


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "demo.yaml"))
    ap.add_argument("--reference", default=str(ROOT / "configs" / "bench_reference.yaml"),
                    help="the network the demo's budget was set with (float32 only); '' to skip")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=6)
    args = ap.parse_args(argv)

    from centerloc3d.data.dataset import collate
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.machine_info import DEFAULT_SCENE, render_frames, time_training_step
    from centerloc3d.engine.train import Trainer

    results = {}
    runs = [("float32", args.config, False), ("bfloat16 autocast", args.config, True)]
    if args.reference:
        runs.append(("reference float32", args.reference, False))
    with tempfile.TemporaryDirectory() as tmp:
        batch = max(load_train_config(c).schedule.batch_size for _, c, _ in runs)
        frames = render_frames(DEFAULT_SCENE, batch, Path(tmp) / "frames")
        for name, config, bf16 in runs:
            batch = load_train_config(config).schedule.batch_size
            cfg = load_train_config(config, {
                "data": {"train": [{"root": str(frames)}], "val": [{"root": str(frames)}], "workers": 0},
                "augment": {"enabled": False}, "log": {"tensorboard": False}, "schedule": {"cpu_bf16": bf16}})
            trainer = Trainer(cfg, Path(tmp) / name, progress=False, allow_shared_val=True)
            images, targets, _ = collate([trainer.train_ds[i] for i in range(batch)])
            if not results:
                print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU capability "
                      f"{torch.backends.cpu.get_cpu_capability()}; {cfg.model.get('backbone')}, "
                      f"input {cfg.data.input_size[0]}x{cfg.data.input_size[1]}, batch {batch} ({Path(args.config).name})")
            if name.startswith("reference"):
                print(f"reference ({Path(config).name}): {cfg.model.get('backbone')}, input "
                      f"{cfg.data.input_size[0]}x{cfg.data.input_size[1]}, batch {batch}")
            timing = time_training_step(trainer, images, targets, warmup=args.warmup, repeat=args.repeat)
            results[name], losses = timing["median"], timing["losses"]
            print(f"{name:>18}: median {results[name]:.3f} s, min {timing['min']:.3f} s per step "
                  f"({batch / results[name]:.1f} images/s); losses {losses[0]:.3f} -> {losses[-1]:.3f}")
    print(f"bfloat16 speed-up: {results['float32'] / results['bfloat16 autocast']:.2f}x")
    if "reference float32" in results:
        ref = results["reference float32"]
        print(f"demo budget here: 25 min x ({ref:.3f} s / {REFERENCE_STEP_S} s) = {25 * ref / REFERENCE_STEP_S:.1f} min "
              f"(the demo's float32 step is {results['float32'] / ref:.2f}x the reference's)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
