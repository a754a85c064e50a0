"""The main job as it stands: calibrate, generate synthetic frames for two scenes, validate them, preview.

Everything is written under runs/demo/. Training, evaluation and prediction
join this script when the network issues land.
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "runs" / "demo"
SCENES = ("A", "edge_pan0")
FRAMES = 30


def sh(*args) -> None:
    print("$", " ".join(map(str, args)), flush=True)
    subprocess.run([str(a) for a in args], check=True)


def main() -> int:
    from centerloc3d.calibration import calibrate_vwl
    from centerloc3d.scene import load_scene

    bindir = Path(sys.executable).parent
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    print("== 1. VWL calibration of each scene's camera from its own lane lines and a 12 m dash period")
    for name in SCENES:
        cam = load_scene(ROOT / "scenes" / f"{name}.yaml").camera_model()
        X = lambda x, y: cam.project([[x, y, 0.0]])[0]
        lanes = [(X(1.0, 40), X(1.0, 90)), (X(4.5, 40), X(4.5, 90))]
        est = calibrate_vwl(lanes, 3.5, [X(2.0, 50), X(2.0, 62)], 12.0, cam.image_size)[0]
        print(f"   {name}: focal {est.focal:.2f} px (true {cam.focal}), tilt {est.tilt:.5f} ({cam.tilt}), "
              f"pan {est.pan:.5f} ({cam.pan}), height {est.height:.4f} m ({cam.height})")
    print(f"== 2. synthetic frames: {FRAMES} per scene, scenes {', '.join(SCENES)}")
    data = OUT / "data"
    for name in SCENES:
        sh(bindir / "simgen", "generate", "--scene", ROOT / "scenes" / f"{name}.yaml", "--num", FRAMES,
           "--out", data, "--seed", 0, "--workers", 2, "--masks")
    print("== 3. validation of the dataset")
    sh(bindir / "simgen", "check", data)
    print("== 4. previews")
    for name in SCENES:
        sh(bindir / "simgen", "preview", "--scene", ROOT / "scenes" / f"{name}.yaml", "--out", OUT / f"preview_{name}.jpg")
    print(f"demo done in {time.time() - t0:.0f} s; everything is under {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
