"""The main job, end to end on a CPU: calibrate, generate, train, validate, test, predict. Output: runs/demo/.

0. What this machine offers and what configs/demo.yaml will do on it (`centerloc3d info`).
1. Calibration of each demo camera by VWL from its own lane lines (two lane lines 3.5 m apart and one
   dash period of 12 m, read off the rendered markings' geometry), written as the official
   calibration XML; that file is the camera the frames are generated with (`camera.calib_file`).
2. Synthetic frames of two scenes (scene A's view and the pan-0 edge case, rendered at 384x224; the
   network sees rows 48-224 resized to 384x160): a training set (train / val splits; 8-16 vehicles requested
   per frame) and a held-out test set rendered with other seeds and the scenes' own traffic (4-9 vehicles;
   with ``--selection N``, also a separate validation set).
3. Validation of the datasets (`simgen check`).
4. Training of configs/demo.yaml (resumed when run again); the configuration was chosen on validation data
   (the val split and a separate validation set, ``--no-test --selection 200``), never on the test set.
5. Metrics on the val split, then ONCE on the held-out test set.
6. Prediction on a few test frames, and on the real frames of scene A's camera in ../shared/reference
   (when present), so the synthetic-to-real gap can be seen.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "runs" / "demo"
CONFIG = ROOT / "configs" / "demo.yaml"
SCENES = {"demo_A": 0, "demo_pan0": 1}  # scene -> seed of its training frames
TEST_SEED, SELECTION_SEED = 1000, 2000  # + the scene's seed: the held-out test frames, a separate validation set
TRAIN_FRAMES, TEST_FRAMES = 600, 50
# richer training frames: more vehicles requested per frame than the scenes' 4-9 (which the held-out test and
# validation frames keep), more instances a step for the same rendering and training time (README, "The demo")
TRAIN_TRAFFIC = {"vehicles": [8, 16]}
TARGETS = {"AP3D@0.5": 0.5, "P_loc": 0.95}
REAL = ROOT.parent / "shared" / "reference"


def sh(*args) -> None:
    """Run one step of the demo; a failing step ends the demo with its command and exit status (the step has
    printed its own error above), not a traceback of this script."""
    shown = " ".join(str(a).replace(str(ROOT) + "/", "") for a in args)
    print("$", shown, flush=True)
    done = subprocess.run([str(a) for a in args], cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"demo stopped: this step failed with exit status {done.returncode}: {shown}")


def train_run(bindir: Path, config: Path, run: Path, *options) -> Path:
    """``centerloc3d train --config config --out run [options]``, resumed when ``run/last.pt`` exists; ``run/best.pt``."""
    resume = ["--resume"] if (run / "last.pt").exists() else []
    sh(bindir / "centerloc3d", "train", "--config", config, "--out", run, *options, *resume)
    return run / "best.pt"


def lane_line_points(scene) -> tuple[list, list, list]:
    """Image points of two lane lines and of one dash period, from the scene's marking geometry.

    These are the points a user clicks (or a line detector finds) on the markings: the dashed lane divider
    and the edge line of the first carriageway (x = offset + lane_width and offset + 2 lane_width, one lane
    width apart), and two points one dash period (dash + gap) apart along the divider, projected with the
    scene's reference camera. Returns ``(lane lines, length points, period in m)``.
    """
    cam = scene.camera_model()
    c = scene.road.carriageways[0]
    w = scene.road.width_of(c)
    x1, x2 = c.offset + w, c.offset + 2 * w
    *_, y0, y1 = scene.region_bounds(cam)
    ya, yb = y0 + 0.3 * (y1 - y0), y0 + 0.9 * (y1 - y0)
    X = lambda x, y: cam.project([[x, y, 0.0]])[0]
    period = scene.road.markings.dash_length + scene.road.markings.gap_length
    return [(X(x1, ya), X(x1, yb)), (X(x2, ya), X(x2, yb))], [X(x1, ya), X(x1, ya + period)], period


def calibrate_scenes(traffic: dict | None = None, train_traffic: dict | None = None) -> tuple[dict, dict]:
    """VWL per demo scene -> OUT/calib/{name}.xml and OUT/scenes/{name}.yaml (camera.calib_file).

    ``traffic``: keys that replace those of each scene's ``traffic`` section (the tries of the README), for
    every frame; ``train_traffic``: keys replacing them in the training frames only (OUT/scenes/train/,
    e.g. another type mix), the held-out test and validation frames keep the scene's traffic.
    Returns ``({name: scene file of the held-out frames}, {name: scene file of the training frames})``.
    """
    import yaml

    from centerloc3d.calibration import calibrate_vwl
    from centerloc3d.config_schema import load_yaml
    from centerloc3d.io.svld3d import write_calibration
    from centerloc3d.scene import load_scene

    scenes, train_scenes = {}, {}
    (OUT / "calib").mkdir(parents=True, exist_ok=True)
    (OUT / "scenes").mkdir(parents=True, exist_ok=True)
    for name in SCENES:
        source = ROOT / "scenes" / f"{name}.yaml"
        scene = load_scene(source)
        true = scene.camera_model()
        lanes, dash, period = lane_line_points(scene)
        est = calibrate_vwl(lanes, scene.road.width_of(scene.road.carriageways[0]), dash, period, true.image_size)[0]
        xml = OUT / "calib" / f"{name}.xml"
        write_calibration(est, xml)
        data = load_yaml(source)
        data["camera"] = {"calib_file": f"../calib/{xml.name}", "image_size": list(true.image_size)}  # relative: movable
        data["traffic"] = {**data.get("traffic", {}), **(traffic or {})}
        data["description"] = f"{data.get('description', name)}; camera calibrated by VWL ({xml.name})"
        path = OUT / "scenes" / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        train_scenes[name] = path
        if train_traffic:
            data["camera"]["calib_file"] = f"../../calib/{xml.name}"
            data["traffic"] = {**data["traffic"], **train_traffic}
            train_scenes[name] = OUT / "scenes" / "train" / f"{name}.yaml"
            train_scenes[name].parent.mkdir(exist_ok=True)
            train_scenes[name].write_text(yaml.safe_dump(data, sort_keys=False))
            print(f"   {name}: training frames with traffic {json.dumps(train_traffic)} ({train_scenes[name]})")
        used = load_scene(path).camera_model()
        print(f"   {name}: focal {used.focal:.3f} px (true {true.focal}), tilt {used.tilt:.6f} ({true.tilt}), "
              f"pan {used.pan:.6f} ({true.pan}), height {used.height:.5f} m ({true.height}) -> {xml}")
        scenes[name] = path
    return scenes, train_scenes


def run_config(config: Path, cpu_bf16: str | None = None, override: dict | None = None) -> Path:
    """``config`` as this run trains it: data sources under runs/demo/ moved to OUT, ``schedule.cpu_bf16``
    replaced when given, ``override`` (nested keys) merged in; the same file when nothing changes, else a
    copy in OUT."""
    import yaml

    from centerloc3d.config_schema import load_yaml
    from centerloc3d.engine.config import merge_config

    default = ROOT / "runs" / "demo"
    if OUT == default and cpu_bf16 is None and not override:
        return config
    data = merge_config(load_yaml(config), override or {})
    for key in ("train", "val"):
        for source in data.get("data", {}).get(key, []):
            root = Path(source["root"])
            root = root if root.is_absolute() else ROOT / root
            if root.is_relative_to(default):
                source["root"] = str(OUT / root.relative_to(default))
    if cpu_bf16 is not None:
        data.setdefault("schedule", {})["cpu_bf16"] = {"true": True, "false": False}.get(cpu_bf16, cpu_bf16)
    path = OUT / f"{config.stem}.yaml"
    path.write_text(f"# {config}, data under {OUT}, cpu_bf16 {cpu_bf16 or 'as given'}, override {json.dumps(override or {})}\n"
                    + yaml.safe_dump(data, sort_keys=False))
    return path


def headline(title: str, metrics_file: Path) -> dict:
    overall = json.loads(metrics_file.read_text())["overall"]
    m = overall["all"]
    ap = m["AP3D@0.5"]
    print(f"\n== {title}, mean over the classes")
    print(f"   AP3D@0.5  {ap['11point']:.3f} (11-point)  {ap['all']:.3f} (all-point)   target >= {TARGETS['AP3D@0.5']}")
    print("             per class (11-point): " + ", ".join(
        f"{name} {c['AP3D@0.5']['11point']:.3f} ({c['n_gt']} vehicles)" for name, c in overall["classes"].items()))
    print(f"   AP3D@0.7  {m['AP3D@0.7']['11point']:.3f} (11-point)  {m['AP3D@0.7']['all']:.3f} (all-point)")
    print(f"   AP2D@0.5  {m['AP2D@0.5']['11point']:.3f} (11-point)  {m['AP2D@0.5']['all']:.3f} (all-point)")
    if m["P_loc"] is None:  # nothing matched (an untrained model): no localisation to measure
        print(f"   P_loc, P_dim: no detection matched a vehicle   target P_loc >= {TARGETS['P_loc']}")
        return m
    print(f"   P_loc     {m['P_loc']:.4f}  (E_loc {m['E_loc']:.3f} m)   target >= {TARGETS['P_loc']}")
    print(f"   P_dim     {m['P_dim']:.4f}  (E_dim {m['E_dim']:.3f} m)")
    return m


def predict_real_frames(bindir: Path, run: Path) -> None:
    """Predictions of the demo model on the real frames of scene A's camera (official calibration)."""
    calib = next(iter(sorted((REAL / "svld3d" / "Calib").glob("*.xml"))), None)
    frames = sorted((REAL / "svld3d" / "JPEGImages").glob("*.jpg")) + sorted((REAL / "real_frames_sceneA").glob("*.jpg"))
    if calib is None or not frames:
        print(f"   (skipped: no real frames of scene A under {REAL})")
        return
    folder = OUT / "real_input"
    folder.mkdir(exist_ok=True)
    for jpg in frames:
        (folder / jpg.name).write_bytes(jpg.read_bytes())
    sh(bindir / "centerloc3d", "predict", "--checkpoint", run / "best.pt", "--calib", calib, folder,
       "--out", OUT / "predict_real", "--quiet")
    print(f"   real frames of scene A's camera, drawn: {OUT / 'predict_real'} "
          "(trained on synthetic frames only: the synthetic-to-real gap, see README)")


def main(argv=None) -> int:
    global OUT, CONFIG
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(CONFIG), help="training config (default: configs/demo.yaml)")
    ap.add_argument("--out", default=str(OUT), help="output folder (default: runs/demo); its data is reused")
    ap.add_argument("--skip-info", action="store_true", help="do not print `centerloc3d info` first")
    ap.add_argument("--cpu-bf16", choices=("auto", "true", "false"), default=None,
                    help="replace the config's schedule.cpu_bf16 (false, the config's: float32 on any CPU; auto: bfloat16 where native)")
    ap.add_argument("--traffic", type=json.loads, default=None, metavar="JSON",
                    help='keys replacing those of the demo scenes\' traffic section, e.g. \'{"style": "box"}\'')
    ap.add_argument("--train-traffic", type=json.loads, default=TRAIN_TRAFFIC, metavar="JSON",
                    help="keys replacing the traffic section in the training frames only (train / val split); "
                         f"the held-out test and validation frames keep the scenes' traffic (default: "
                         f"'{json.dumps(TRAIN_TRAFFIC)}'; '{{}}': the scenes' own)")
    ap.add_argument("--override", type=json.loads, default=None, metavar="JSON",
                    help='keys merged into the training config, e.g. \'{"loss": {"class_weights": null}}\'')
    ap.add_argument("--no-test", action="store_true",
                    help="a selection run: metrics on the validation data only, the test set is not touched")
    ap.add_argument("--selection", type=int, default=0, metavar="N",
                    help=f"also generate N validation frames per scene with seeds {SELECTION_SEED} + the scene's "
                         "(a separate validation set, larger than the val split) and evaluate on them")
    args = ap.parse_args(argv)
    OUT, CONFIG = Path(args.out).resolve(), Path(args.config).resolve()
    OUT.mkdir(parents=True, exist_ok=True)
    config = run_config(CONFIG, args.cpu_bf16, args.override)
    bindir = Path(sys.executable).parent
    t0 = time.time()
    if not args.skip_info:
        print(f"== 0. this machine and {CONFIG.name} on it", flush=True)
        sh(bindir / "centerloc3d", "info", "--config", config)
    print("== 1. VWL calibration of each camera from two lane lines (3.5 m apart) and one 12 m dash period", flush=True)
    scenes, train_scenes = calibrate_scenes(args.traffic, args.train_traffic)
    print(f"== 2. synthetic frames: {TRAIN_FRAMES} training + {TEST_FRAMES} held-out test frames per scene", flush=True)
    for name, seed in SCENES.items():
        sh(bindir / "simgen", "generate", "--scene", train_scenes[name], "--num", TRAIN_FRAMES, "--out", OUT / "data",
           "--seed", seed, "--workers", 2, "--quiet")
        sh(bindir / "simgen", "generate", "--scene", scenes[name], "--num", TEST_FRAMES, "--out", OUT / "test",
           "--seed", TEST_SEED + seed, "--workers", 2, "--quiet")
        if args.selection:
            sh(bindir / "simgen", "generate", "--scene", scenes[name], "--num", args.selection, "--out",
               OUT / "selection", "--seed", SELECTION_SEED + seed, "--workers", 2, "--quiet")
    t_gen = time.time()
    print("== 3. dataset checks", flush=True)
    sh(bindir / "simgen", "check", OUT / "data")
    sh(bindir / "simgen", "check", OUT / "test")
    if args.selection:
        sh(bindir / "simgen", "check", OUT / "selection")
    print(f"== 4. training ({CONFIG.name})", flush=True)
    run = OUT / "train"
    train_run(bindir, config, run)
    t_train = time.time()
    print("== 5. metrics: the val split (selection), then the held-out test set (once)", flush=True)
    sh(bindir / "centerloc3d", "eval", "--checkpoint", run / "best.pt", "--data", OUT / "data", "--split", "val",
       "--out", OUT / "eval_val", "--quiet")
    if args.selection:
        sh(bindir / "centerloc3d", "eval", "--checkpoint", run / "best.pt", "--data", OUT / "selection", "--split",
           "all", "--out", OUT / "eval_selection", "--quiet")
    if args.no_test:
        headline("validation split (synthetic)", OUT / "eval_val" / "metrics.json")
        if args.selection:
            headline(f"separate validation set ({2 * args.selection} frames, seeds {SELECTION_SEED}+)",
                     OUT / "eval_selection" / "metrics.json")
        return 0
    sh(bindir / "centerloc3d", "eval", "--checkpoint", run / "best.pt", "--data", OUT / "test", "--split", "all",
       "--out", OUT / "eval", "--quiet")
    print("== 6. prediction on a few test frames and on real frames of scene A's camera", flush=True)
    frames = OUT / "predict_input"
    frames.mkdir(exist_ok=True)
    for jpg in sorted((OUT / "test" / "JPEGImages").glob("demo_A_*.jpg"))[:4]:
        (frames / jpg.name).write_bytes(jpg.read_bytes())
    sh(bindir / "centerloc3d", "predict", "--checkpoint", run / "best.pt", "--scene", scenes["demo_A"], frames,
       "--out", OUT / "predict", "--quiet")
    predict_real_frames(bindir, run)
    headline("validation split (synthetic, what the configuration was chosen on)", OUT / "eval_val" / "metrics.json")
    metrics = headline("held-out synthetic test set (evaluated once)", OUT / "eval" / "metrics.json")
    print(f"\n   time: calibration + generation {t_gen - t0:.0f} s, training {t_train - t_gen:.0f} s, "
          f"total {time.time() - t0:.0f} s")
    print(f"   everything is under {OUT}: report {OUT / 'eval' / 'report.md'}, TensorBoard: "
          f"tensorboard --logdir {run / 'tensorboard'}")
    met = metrics["AP3D@0.5"]["11point"] >= TARGETS["AP3D@0.5"] and metrics["P_loc"] >= TARGETS["P_loc"]
    print("   targets " + ("met" if met else "NOT met (see README)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
