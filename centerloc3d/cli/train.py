"""``centerloc3d train``: train CenterLoc3D from a YAML config (resumable)."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train CenterLoc3D from a config (configs/*.yaml)")
    p.add_argument("--config", required=True, help="training config YAML")
    p.add_argument("--out", default=None, help="run folder (default runs/<config name>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--init-from", default=None, help="checkpoint to start from (fine-tuning)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..engine.config import load_train_config
    from ..engine.train import TrainingDiverged, train

    cfg = load_train_config(args.config)
    out = Path(args.out or Path("runs") / Path(args.config).stem)
    if not args.resume and (out / "last.pt").exists():
        raise ValueError(f"{out} already holds a run (last.pt): use --resume to continue it, or another --out")
    try:
        result = train(cfg, out, resume=args.resume, init_from=args.init_from, progress=not args.quiet)
    except TrainingDiverged as exc:
        print(f"centerloc3d train: stopped: {exc}")
        return 3
    print(f"trained {result.epochs_run} epochs into {result.out_dir}: best validation loss {result.best_val_loss:.4f}"
          f"{' (early stop)' if result.stopped_early else ''}")
    return 0
