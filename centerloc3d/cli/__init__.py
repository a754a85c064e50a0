"""The ``centerloc3d`` command line. Each command group lives in its own module."""
from __future__ import annotations

import argparse
import pickle
import sys

from . import (annotate, brno, calib, calibrate_sizes, data, ensemble, evaluate, export, info, predict, pseudo_label,
               train)

GROUPS = {"calib": calib, "brno": brno, "train": train, "eval": evaluate, "predict": predict, "data": data, "info": info,
          "export": export, "annotate": annotate, "pseudo-label": pseudo_label, "calibrate-sizes": calibrate_sizes,
          "ensemble": ensemble}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="centerloc3d", description="Monocular 3D vehicle localisation for roadside cameras.")
    sub = parser.add_subparsers(dest="group", required=True)
    for name, module in GROUPS.items():
        module.add_parser(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, pickle.UnpicklingError) as exc:  # data and config errors: one line, no traceback
        print(f"centerloc3d: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
