"""What a ``data.far_stretch`` setting does to a dataset's vehicles, per distance band: how many it cuts, how much it
magnifies them. No network: the labels' 2D boxes through the input map.

    .venv/bin/python scripts/stretch_scan.py --data runs/demo-real/data --split val --config configs/demo_real.yaml \
        --stretch 1.3 0.35 --stretch 1.5 0.085

Per setting and band (distance of the box's centre from the camera's foot, m): ``cut``, the share of the vehicles
with more than 20 % of their 2D box outside the input (5x5 points sampled in each box; the plain resize's share
beside it: vehicles the frame itself cuts), and ``rows``, the median factor by which the setting multiplies the
input rows at the box's centre against the plain resize.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

BANDS = ((0, 40), (40, 60), (60, 80), (80, 100), (100, 120), (120, 150))
GRID = np.linspace(0.05, 0.95, 5)


def read_boxes(root: Path, split: str | None) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """``(boxes (N, 4) x y w h px, distances (N,) m, image size)`` of every labelled vehicle of ``root``'s split."""
    from centerloc3d.geometry import box_2d, boxes_from_vertices
    from centerloc3d.io.svld3d import DatasetLayout, read_annotation

    layout = DatasetLayout(root)
    ids = layout.read_split(split) if split not in (None, "all") else layout.annotation_ids()
    boxes, dist, size = [], [], None
    for iid in ids:
        ann = read_annotation(layout.annotation(iid))
        size = size or tuple(ann.size[:2])
        for o in ann.objects:
            if o.vertex3d is None:
                continue
            b = boxes_from_vertices(np.asarray(o.vertex3d, dtype=np.float64)[None])[0]
            boxes.append(box_2d(np.asarray(o.vertex2d, dtype=np.float64)[None])[0])
            dist.append(float(np.hypot(b[0], b[1])))
    if not boxes:
        raise ValueError(f"{root}: no labelled vehicle with a 3D box in split {split!r}")
    return np.asarray(boxes), np.asarray(dist), size


def coverage(boxes, image_size, input_size, mode, crop, far_stretch) -> tuple[np.ndarray, np.ndarray]:
    """``(inside (N,), rows (N,))``: the share of each box's sampled points inside the input, and the input rows per
    image row at its centre (d v' / d v of the map)."""
    from centerloc3d.data.transforms import apply_homography, input_matrix

    A = input_matrix(image_size, input_size, mode, crop, far_stretch)
    W, H = input_size
    pts = boxes[:, None, None, :2] + np.stack(np.meshgrid(GRID, GRID), -1)[None] * boxes[:, None, None, 2:]
    q = apply_homography(A, pts.reshape(-1, 2)).reshape(len(boxes), -1, 2)
    inside = ((q[..., 0] >= -0.5) & (q[..., 0] <= W - 0.5) & (q[..., 1] >= -0.5) & (q[..., 1] <= H - 0.5)).mean(1)
    centre = boxes[:, :2] + boxes[:, 2:] / 2
    up, down = apply_homography(A, centre - [0, 0.5]), apply_homography(A, centre + [0, 0.5])
    return inside, down[:, 1] - up[:, 1]


def main(argv=None) -> int:
    from centerloc3d.engine.config import load_train_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path, help="an SVLD-3D root with 3D labels (e.g. generated frames)")
    ap.add_argument("--split", default="val", help="its split (all: every image)")
    ap.add_argument("--config", required=True, type=Path, help="the training config whose input size, resize and crop apply")
    ap.add_argument("--stretch", nargs=2, type=float, action="append", default=[], metavar=("TOP", "CENTER"),
                    help="a data.far_stretch setting to scan (repeat for several)")
    ap.add_argument("--crop", nargs=4, type=float, default=None, metavar=("L", "T", "R", "B"),
                    help="a crop instead of the config's (for every setting)")
    args = ap.parse_args(argv)
    try:
        data = load_train_config(args.config).data
        boxes, dist, size = read_boxes(args.data, args.split)
        crop = tuple(args.crop) if args.crop else data.crop
        plain, plain_rows = coverage(boxes, size, data.input_size, data.resize, crop, None)
        print(f"{len(boxes)} vehicles of {args.data} ({args.split}), {size[0]}x{size[1]} -> "
              f"{data.input_size[0]}x{data.input_size[1]} ({data.resize}, crop {crop})")
        for setting in args.stretch or [data.far_stretch or (1.0, 0.0)]:
            inside, rows = coverage(boxes, size, data.input_size, data.resize, crop, tuple(setting))
            cells = []
            for lo, hi in BANDS:
                k = (dist >= lo) & (dist < hi)
                if k.any():
                    cells.append(f"{lo}-{hi} m ({k.sum()}): cut {100 * np.mean(inside[k] < 0.8):.0f} % "
                                 f"(plain {100 * np.mean(plain[k] < 0.8):.0f} %), rows x{np.median(rows[k] / plain_rows[k]):.2f}")
            print(f"far_stretch [{setting[0]:g}, {setting[1]:g}]: " + " | ".join(cells))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
