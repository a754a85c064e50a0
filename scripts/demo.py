"""The main job, end to end on a CPU: calibrate, generate, train, evaluate, predict. Everything goes to runs/demo/.

1. VWL calibration of the demo cameras from their own lane lines (exact, pan 0 included).
2. Synthetic frames of two scenes (scene A's view and the pan-0 edge case) with simgen: a training set
   (train/val splits) and a held-out test set rendered with other seeds.
3. Validation of the datasets (`simgen check`).
4. Training of configs/demo.yaml (resumed when run again).
5. Evaluation on the held-out test set with the paper's metrics.
6. Prediction on a few test frames (SVLD-3D XML, annotated images, BEV, JSON lines).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "runs" / "demo"
SCENES = {"demo_A": 0, "demo_pan0": 1}  # scene -> seed of its training frames
TRAIN_FRAMES, TEST_FRAMES = 800, 50
TARGETS = {"AP3D@0.5": 0.5, "P_loc": 0.95}


def sh(*args) -> None:
    print("$", " ".join(str(a).replace(str(ROOT) + "/", "") for a in args), flush=True)
    subprocess.run([str(a) for a in args], check=True, cwd=ROOT)


def main() -> int:
    from centerloc3d.calibration import calibrate_vwl
    from centerloc3d.scene import load_scene

    bindir = Path(sys.executable).parent
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    print("== 1. VWL calibration of each camera from two lane lines (3.5 m apart) and a 12 m dash period")
    for name in SCENES:
        cam = load_scene(ROOT / "scenes" / f"{name}.yaml").camera_model()
        X = lambda x, y: cam.project([[x, y, 0.0]])[0]
        est = calibrate_vwl([(X(1.0, 30), X(1.0, 70)), (X(4.5, 30), X(4.5, 70))], 3.5, [X(2.0, 35), X(2.0, 47)], 12.0,
                            cam.image_size)[0]
        print(f"   {name}: focal {est.focal:.3f} px (true {cam.focal}), tilt {est.tilt:.6f} ({cam.tilt}), "
              f"pan {est.pan:.6f} ({cam.pan}), height {est.height:.5f} m ({cam.height})")
    print(f"== 2. synthetic frames: {TRAIN_FRAMES} training + {TEST_FRAMES} held-out test frames per scene")
    for name, seed in SCENES.items():
        scene = ROOT / "scenes" / f"{name}.yaml"
        sh(bindir / "simgen", "generate", "--scene", scene, "--num", TRAIN_FRAMES, "--out", OUT / "data", "--seed", seed,
           "--workers", 2, "--masks")
        sh(bindir / "simgen", "generate", "--scene", scene, "--num", TEST_FRAMES, "--out", OUT / "test",
           "--seed", 1000 + seed, "--workers", 2)
    t_gen = time.time()
    print("== 3. dataset checks")
    sh(bindir / "simgen", "check", OUT / "data")
    sh(bindir / "simgen", "check", OUT / "test")
    print("== 4. training (configs/demo.yaml)")
    run = OUT / "train"
    resume = ["--resume"] if (run / "last.pt").exists() else []
    sh(bindir / "centerloc3d", "train", "--config", ROOT / "configs" / "demo.yaml", "--out", run, *resume)
    t_train = time.time()
    print("== 5. evaluation on the held-out test frames")
    sh(bindir / "centerloc3d", "eval", "--checkpoint", run / "best.pt", "--data", OUT / "test", "--split", "all",
       "--out", OUT / "eval", "--quiet")
    print("== 6. prediction on a few test frames")
    frames = OUT / "predict_input"
    frames.mkdir(exist_ok=True)
    for jpg in sorted((OUT / "test" / "JPEGImages").glob("demo_A_*.jpg"))[:4]:
        (frames / jpg.name).write_bytes(jpg.read_bytes())
    sh(bindir / "centerloc3d", "predict", "--checkpoint", run / "best.pt", "--scene", ROOT / "scenes" / "demo_A.yaml",
       frames, "--out", OUT / "predict")
    overall = json.loads((OUT / "eval" / "metrics.json").read_text())["overall"]
    metrics = overall["all"]
    ap = metrics["AP3D@0.5"]
    print("\n== headline (held-out synthetic test set, mean over the classes)")
    print(f"   AP3D@0.5  {ap['11point']:.3f} (11-point)  {ap['all']:.3f} (all-point)   target >= {TARGETS['AP3D@0.5']}")
    print("             per class (11-point): " + ", ".join(
        f"{name} {c['AP3D@0.5']['11point']:.3f} ({c['n_gt']} vehicles)" for name, c in overall["classes"].items()))
    print(f"   AP3D@0.7  {metrics['AP3D@0.7']['11point']:.3f} (11-point)  {metrics['AP3D@0.7']['all']:.3f} (all-point)")
    print(f"   P_loc     {metrics['P_loc']:.4f}  (E_loc {metrics['E_loc']:.3f} m)   target >= {TARGETS['P_loc']}")
    print(f"   P_dim     {metrics['P_dim']:.4f}  (E_dim {metrics['E_dim']:.3f} m)")
    print(f"   time: generation {t_gen - t0:.0f} s, training {t_train - t_gen:.0f} s, total {time.time() - t0:.0f} s")
    print(f"   everything is under {OUT}: report {OUT / 'eval' / 'report.md'}, TensorBoard: "
          f"tensorboard --logdir {run / 'tensorboard'}")
    met = ap["11point"] >= TARGETS["AP3D@0.5"] and metrics["P_loc"] >= TARGETS["P_loc"]
    print("   targets " + ("met" if met else "NOT met (see README: what would reach them)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
