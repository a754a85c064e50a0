"""Does a model place a vehicle by how large it looks? Its along-road error on synthetic cars drawn smaller / larger.

A camera's traffic is drawn at one size per carriageway (the priors x ``size_scale``), so a network can learn where
a car stands from how large it looks at that image row instead of from where it touches the road. Real cars whose
apparent size differs from the synthetic ones' (a calibration that shrinks one side of the road, other car models)
are then misplaced along the road. This script renders the same frames with every carriageway's ``size_scale``
multiplied by each FACTOR, runs the checkpoint on them and prints, per factor and carriageway, the median signed
along-road error (detection minus label, m; the detection that overlaps the label's projected box at 2D IoU >= 0.5)
of the cars within ``--along`` m, and their median length ratio. A model that measures the car shows ~0 at every
factor; one that reads the position off the size shows errors of opposite sign below and above factor 1.

    .venv/bin/python scripts/size_position_bias.py --checkpoint runs/demo-real/train/best.pt \\
        --scene runs/demo-real/scenes/A_real.yaml --out runs/size_bias [--factors 0.9 1.0 1.1] [--num 40]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from demo import sh  # noqa: E402  (scripts/ is not a package)
from demo_real import best_overlaps  # noqa: E402


def along_errors(gt_root: Path, pred_root: Path, threshold: float, along: float = 120.0, types=("Car",)) -> list[tuple]:
    """``[(x_label, y_label, along error, length ratio)]`` (m, m, m, -) of the labels of ``gt_root`` (an SVLD-3D root)
    within ``along`` m whose projected box overlaps that of a detection of ``pred_root`` (same frame names, score >=
    ``threshold``) at 2D IoU >= 0.5; the detection is the best-overlapping one (:func:`demo_real.best_overlaps`);
    error = detection y - label y."""
    from centerloc3d.geometry import boxes_from_vertices

    rows = []
    for label, det, overlap in best_overlaps(gt_root, pred_root, threshold, along):
        if label.type in types and overlap >= 0.5:
            g, d = boxes_from_vertices(np.stack([label.vertex3d, det.vertex3d]))
            rows.append((float(g[0]), float(g[1]), float(d[1] - g[1]), float(d[3] / g[3])))
    return rows


def scaled_scene(scene: Path, factor: float) -> Path:
    """A copy of ``scene`` (written beside it, so that its relative paths hold) with every carriageway's
    ``size_scale`` times ``factor``."""
    data = yaml.safe_load(scene.read_text())
    for way in data["road"]["carriageways"]:
        way["size_scale"] = round(float(way.get("size_scale", 1.0)) * factor, 6)
    dst = scene.with_name(f"{scene.stem}_size{factor:g}{scene.suffix}")
    dst.write_text(yaml.safe_dump(data, sort_keys=False))
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--scene", required=True, type=Path, help="the scene the checkpoint was trained on")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--factors", type=float, nargs="+", default=[0.9, 1.0, 1.1])
    ap.add_argument("--num", type=int, default=40, help="frames per factor (the same seed: the same traffic)")
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--threshold", type=float, default=0.2, help="least score of a detection")
    args = ap.parse_args(argv)
    from centerloc3d.scene import load_scene

    road = load_scene(args.scene).road
    bindir = Path(sys.executable).parent
    for factor in args.factors:
        scene = scaled_scene(args.scene, factor)
        frames, pred = args.out / f"frames_{factor:g}", args.out / f"pred_{factor:g}"
        sh(bindir / "simgen", "generate", "--scene", scene, "--num", args.num, "--out", frames, "--seed", args.seed,
           "--workers", 2, "--quiet")
        sh(bindir / "centerloc3d", "predict", "--checkpoint", args.checkpoint, "--scene", scene, frames / "JPEGImages",
           "--out", pred, "--score-threshold", args.threshold, "--no-video", "--quiet")
        rows = np.array(along_errors(frames, pred, args.threshold)).reshape(-1, 4)
        for direction in ("toward", "away"):
            r = rows[[road.direction_at(x) == direction for x in rows[:, 0]]]
            if len(r):
                print(f"size x{factor:g}, {direction}: {len(r)} cars, median along-road error {np.median(r[:, 2]):+.2f} m, "
                      f"median length ratio {np.median(r[:, 3]):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
