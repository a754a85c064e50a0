"""Which size-calibration anchor puts image-sized boxes where the official labels are, on the labels alone.

Each official car label's rectangle is lifted with ``fit_scale`` (a box as big as the car looks under the
calibration: what a network trained on synthetic frames decodes on real cars), its size calibrated to the labels'
mean as ``centerloc3d calibrate-sizes`` does, placed by each ``eval.size_anchor``, and compared with the label
(:mod:`centerloc3d.annotate.anchor_check`). No image, no network: the check behind the default anchor.

    .venv/bin/python scripts/size_anchor.py   # scene A's official excerpt and calibration in ../shared/reference
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "svld3d"


def main(argv=None) -> int:
    from centerloc3d.annotate.anchor_check import anchor_check
    from centerloc3d.constants import SIZE_ANCHORS
    from centerloc3d.io.svld3d import read_calibration, read_flat_list

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--labels", default=str(REAL / "DATA2021_val_excerpt.txt"), help="an official DATA2021_*.txt list")
    ap.add_argument("--calib", default=str(REAL / "Calib" / "session0_centre_calibParams.xml"),
                    help="the official calibration of the list's camera")
    ap.add_argument("--image-size", type=int, nargs=2, default=(1920, 1080), metavar=("W", "H"))
    args = ap.parse_args(argv)
    for path in (args.labels, args.calib):
        if not Path(path).is_file():
            print(f"{path}: not found", file=sys.stderr)
            return 2
    camera = read_calibration(args.calib, tuple(args.image_size))
    objects = [o for _, _, objs in read_flat_list(args.labels) for o in objs]
    r = anchor_check(camera, objects)
    n = len(r["range_m"])
    print(f"{n} cars of {args.labels}; lifted mean size {' x '.join(f'{v:.2f}' for v in r['lifted'][:, 3:6].mean(0))} m, "
          f"labels {' x '.join(f'{v:.2f}' for v in r['labels'][:, 3:6].mean(0))} m, factors (l, w, h) "
          + ", ".join(f"{f:.3f}" for f in r["factors"]))
    names = ["raw", *SIZE_ANCHORS]
    print(f"{'range (m)':>10}" + "".join(f"{n + ' IoU':>15}{'along (m)':>11}" for n in names))
    for k in np.argsort(r["range_m"]):
        print(f"{r['range_m'][k]:>10.0f}" + "".join(f"{r[n]['iou'][k]:>15.2f}{r[n]['along_m'][k]:>+11.2f}" for n in names))
    for name in names:
        iou, along = r[name]["iou"], r[name]["along_m"]
        print(f"{name:>9}: 3D IoU mean {iou.mean():.3f}, >= 0.5 {int((iou >= 0.5).sum())} of {n}, >= 0.7 "
              f"{int((iou >= 0.7).sum())}; along the road median {np.median(along):+.2f} m, mean |.| "
              f"{np.abs(along).mean():.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
