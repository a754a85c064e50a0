"""How far `centerloc3d data lift`'s boxes are from the truth, measured on generated frames with masks.

Each whole, uncut car's silhouette rectangle (its instance mask) is lifted as a hand-drawn box would be
(``--fit-scale`` as the real-frame report does) and compared with its exact label, per distance band
(:mod:`centerloc3d.annotate.lift_bias`). The result is the bias of the real-frame 3D proxy of
``scripts/demo_real.py --report`` (hand boxes lifted to 3D) for vehicles shaped like the generated ones.

    .venv/bin/simgen generate --scene runs/demo-real/scenes/A_real.yaml --num 12 --seed 123 --masks --out runs/lift_bias
    .venv/bin/python scripts/lift_bias.py runs/lift_bias
"""
from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    from centerloc3d.annotate.lift_bias import lift_errors, summarise

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="a generated SVLD-3D root with Masks/ (simgen generate --masks)")
    ap.add_argument("--mean-size", action="store_true", help="lift with the mean car size (no --fit-scale)")
    args = ap.parse_args(argv)
    errors = lift_errors(args.root, fit_scale=not args.mean_size)
    if not len(errors):
        print(f"{args.root}: no whole, uncut car to measure", file=sys.stderr)
        return 1
    print(f"{len(errors)} whole cars; lifted box minus label (medians):")
    print(f"{'band (m)':>10}{'cars':>6}{'along (m)':>11}{'across (m)':>12}{'length x':>10}{'height x':>10}")
    for row in summarise(errors):
        lo, hi = row["band_m"]
        print(f"{f'{lo}-{hi}':>10}{row['n']:>6}{row['along_m']:>+11.2f}{row['across_m']:>+12.2f}"
              f"{row['length_ratio']:>10.2f}{row['height_ratio']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
