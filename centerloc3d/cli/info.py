"""``centerloc3d info``: what this machine offers, and what a training config will do on it; or what a checkpoint
holds (``--checkpoint``)."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="versions, CPU, native bfloat16, CUDA, EGL/OSMesa; with --config: precision and a measured duration",
                       description="Report what this machine offers: library versions, the CPU (model, torch's CPU "
                                   "capability, native bfloat16), torch's threads, CUDA devices, and whether simgen "
                                   "can open an EGL and an OSMesa context (tried for real, one process each). With "
                                   "--config: the precision that config trains in here and its measured step time "
                                   "(1 warm-up + 3 timed steps of the trainer's own step per schedule phase), with the "
                                   "run's estimated duration when its training data is present.")
    p.add_argument("--config", default=None, help="training config YAML to estimate (configs/*.yaml)")
    p.add_argument("--checkpoint", default=None,
                   help="instead of the machine: what this checkpoint holds (kind, training, network, input, "
                        "operating point, size calibration, ensemble members)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--render-timeout", type=float, default=60.0, help="seconds each render check may take (default 60)")
    p.add_argument("--no-render", action="store_true", help="skip the EGL / OSMesa checks")
    p.add_argument("--warmup", type=int, default=1, help="untimed training steps before timing (default 1)")
    p.add_argument("--repeat", type=int, default=3, help="timed training steps (default 3; the median is reported)")
    p.set_defaults(func=run)


def run(args) -> int:
    import json
    import sys

    from ..engine.machine_info import format_info, machine_info

    if args.checkpoint is not None:
        if args.config is not None:
            raise ValueError("--checkpoint and --config: give one (a checkpoint's summary, or the machine with a config)")
        from ..engine.checkpoint_summary import format_summary, summarise_checkpoint

        summary = summarise_checkpoint(args.checkpoint)
        print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
        return 0
    if args.repeat < 1 or args.warmup < 0:
        raise ValueError(f"--repeat must be >= 1 and --warmup >= 0, got {args.repeat} and {args.warmup}")
    try:
        info = machine_info(args.config, render=not args.no_render, render_timeout=args.render_timeout,
                            warmup=args.warmup, repeat=args.repeat)
    except RuntimeError as exc:  # simgen could not render the batch to time, or torch failed on the step
        print(f"centerloc3d info: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    return 0
