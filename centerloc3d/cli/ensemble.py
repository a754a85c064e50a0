"""``centerloc3d ensemble``: several trained checkpoints saved as one whose head maps are the members' mean."""
from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("ensemble", help="save several checkpoints of one architecture and input as one ensemble "
                                        "checkpoint (their head maps averaged), for predict, eval, pseudo-label, "
                                        "calibrate-sizes and export")
    p.add_argument("checkpoints", nargs="+", metavar="CHECKPOINT",
                   help="checkpoints written by 'centerloc3d train' (at least 2; the first one's config is kept)")
    p.add_argument("--out", required=True, help="the ensemble checkpoint to write (atomically)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..engine.ensemble import write_ensemble

    record = write_ensemble(args.checkpoints, args.out)
    print(f"ensemble of {record['members']} checkpoints -> {args.out}")
    for source in record["sources"]:
        print(f"  {source['path']} (seed {source['seed']}, sha256 {source['sha256'][:16]})")
    return 0
