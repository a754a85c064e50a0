"""Synthetic-to-real on scene A's real camera, end to end on a CPU. Output: runs/demo-real/.

1. The plate of scene A's view from the real stills (``centerloc3d brno plate``), when not built yet.
2. The scene: scenes/A_real.yaml (official calibration, the plate, lanes fitted to the real markings,
   detailed vehicles, overcast light, contact shadows) rendered at half size (``camera.render_scale 0.5``).
3. Synthetic frames: a training set (train / val splits) and a held-out synthetic test set (other seed).
4. Round 0: configs/demo_real.yaml trained on the synthetic frames.
5. Pseudo-labels on the UNLABELLED real frames (``centerloc3d pseudo-label``: confident detections that pass
   the geometric checks), then round 1: fine-tuning on synthetic + pseudo-labelled real frames.
6. The final model's sizes calibrated to the camera (``centerloc3d calibrate-sizes``: its mean decoded car size on
   the unlabelled real frames mapped to the mean size of the official labels of five other frames of the camera,
   DATA2021_val_excerpt.txt), in place: runs/demo-real/train/best.pt (``--raw-sizes``: not calibrated).
7. Predictions on every real frame of the camera in ../shared/reference (annotated images and BEV), the
   metrics on the labelled real frame (one labelled car: recall and localisation only) beside the same
   metrics on the held-out synthetic frames, for round 0, round 1 and round 1 with its sizes calibrated.

``--draws N`` (N > 1; a bigger budget than the CPU demo's: about N times the training) trains N draws of the same
recipe (seeds seed, seed + 1, ...): round 0 of each (draw 0's in train_synthetic/, the others' in
train_synthetic_draw<i>/), the pseudo-labels from the ensemble of the N round-0 models
(``centerloc3d ensemble``, train_synthetic_ensemble/best.pt; into pseudo_ensemble/), round 1 of each from its own
round 0 (train_draw<i>/), and the final model runs/demo-real/train/best.pt is the ensemble of the N round-1 models
(their head maps averaged), its sizes calibrated as one model's.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from demo import ROOT, headline, sh, train_run  # noqa: E402  (scripts/ is not a package)

OUT = ROOT / "runs" / "demo-real"
CONFIG = ROOT / "configs" / "demo_real.yaml"
SCENE = ROOT / "scenes" / "A_real.yaml"
REAL = ROOT.parent / "shared" / "reference"
TRAIN_SEED, TEST_SEED = 0, 1000
TRAIN_FRAMES, TEST_FRAMES = 1000, 60
RENDER_SCALE = 0.5
# the operating point of the predictions on the real frames: configs/demo_real.yaml's eval.predict_threshold
PREDICT_THRESHOLD = float(yaml.safe_load(CONFIG.read_text())["eval"]["predict_threshold"])
PSEUDO_THRESHOLD = 0.3  # least score of a pseudo-label (confident detections only)
PSEUDO_WEIGHT = 0.25  # share of the round-1 training draws that are pseudo-labelled real frames
# issue 12's target, on one fully labelled real frame: at least 5 of its 6 cars within 120 m found at 3D IoU 0.5,
# at most 1 false positive; the report applies it to each hand-boxed frame against the fit-scale proxy
TARGET_SHARE = Fraction(5, 6)
TARGET_MAX_FALSE_POSITIVES = 1


def unlabelled_real_frames() -> list[Path]:
    """Real frames of scene A's camera WITHOUT labels (pseudo-labels come from these only).

    BrnoCompSpeed's screen.png of the camera is left out: it was taken within a second of the labelled frame
    (the same red car, 1-2 m from the labelled one), so its pseudo-labels would leak the evaluation frame.
    """
    return sorted((REAL / "real_frames_sceneA").glob("session0_center_*.jpg"))


def real_frames() -> list[Path]:
    """Every real frame of the camera the predictions are drawn on (the labelled one, the unlabelled ones, the screen)."""
    folder = REAL / "real_frames_sceneA"
    return sorted((REAL / "svld3d" / "JPEGImages").glob("*.jpg")) + unlabelled_real_frames() + sorted(folder.glob("*_screen.png"))


def labelled_real_root() -> Path | None:
    """The SVLD-3D root holding the labelled real frame (evaluation only, never trained on)."""
    root = REAL / "svld3d"
    return root if (root / "Annotations").is_dir() else None


def mapping_arg(text: str) -> dict:
    """A command-line mapping: the path of a YAML file holding one (``.yaml`` / ``.yml``), else JSON."""
    from centerloc3d.config_schema import load_yaml

    try:
        data = load_yaml(text) if Path(text).suffix in (".yaml", ".yml") else json.loads(text)
    except ValueError as exc:  # ConfigError (naming the file) and json.JSONDecodeError are ValueErrors
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not isinstance(data, dict):
        raise argparse.ArgumentTypeError(f"not a mapping: {text}")
    return data


def derived_scene(override: dict | None = None) -> Path:
    """scenes/A_real.yaml rendered at RENDER_SCALE (``override``: sections merged in), written to OUT/scenes/ with
    its paths made relative to it."""
    import yaml

    from centerloc3d.config_schema import load_yaml
    from centerloc3d.engine.config import merge_config

    data = merge_config(load_yaml(SCENE), override or {})
    dst = OUT / "scenes" / SCENE.name
    dst.parent.mkdir(parents=True, exist_ok=True)
    rel = lambda p: os.path.relpath((SCENE.parent / p).resolve(), dst.parent)  # noqa: E731
    data["camera"]["calib_file"] = rel(data["camera"]["calib_file"])
    data["camera"]["render_scale"] = RENDER_SCALE
    data.setdefault("background", {})
    for key in ("plate", "road_mask"):
        if data["background"].get(key):
            data["background"][key] = rel(data["background"][key])
    data["background"].pop("plate_command", None)
    text = f"# {SCENE.relative_to(ROOT)} rendered at {RENDER_SCALE} x its size (scripts/demo_real.py)\n"
    text += yaml.safe_dump(data, sort_keys=False)
    if not dst.exists() or dst.read_text() != text:
        dst.write_text(text)
    return dst


def build_plate(bindir: Path) -> None:
    from centerloc3d.config_schema import load_yaml

    data = load_yaml(SCENE)
    plate = (SCENE.parent / data["background"]["plate"]).resolve()
    if plate.is_file():
        print(f"   plate: {plate} (already built)")
        return
    command = data["background"]["plate_command"].split()
    sh(bindir / command[0], *command[1:])


def train_config(round_name: str, pseudo: Path | None, cpu_bf16: str | None = None, override: dict | None = None) -> Path:
    """configs/demo_real.yaml for one round (round 1: the pseudo-labelled real frames mixed in by weight), data
    under OUT, ``schedule.cpu_bf16`` replaced when given, ``override`` (nested keys) merged in."""
    import yaml

    from centerloc3d.config_schema import load_yaml
    from centerloc3d.engine.config import merge_config

    data = merge_config(load_yaml(CONFIG), override or {})
    data["data"]["train"][0]["root"] = str(OUT / "data")
    data["data"]["val"][0]["root"] = str(OUT / "data")
    if cpu_bf16 is not None:
        data["schedule"]["cpu_bf16"] = {"true": True, "false": False}.get(cpu_bf16, cpu_bf16)
    if pseudo is not None:
        synthetic = data["data"]["train"][0]
        data["data"]["train"] = [{**synthetic, "weight": 1.0 - PSEUDO_WEIGHT},
                                 {"root": str(pseudo), "split": "all", "weight": PSEUDO_WEIGHT}]
        data["schedule"].update({"epochs": 1, "lr": 2.0e-4, "lr_schedule": "plateau"})
        data["schedule"].pop("step_epochs", None)
    path = OUT / f"demo_real_{round_name}.yaml"
    path.write_text(f"# {CONFIG.relative_to(ROOT)}, {round_name}\n" + yaml.safe_dump(data, sort_keys=False))
    return path


def draw_override(override: dict | None, draw: int) -> dict | None:
    """The ``--override`` of draw ``draw`` of ``--draws``: draw 0 the given one, draw i its seed + i."""
    if draw == 0:
        return override
    from centerloc3d.config_schema import load_yaml
    from centerloc3d.engine.config import merge_config

    seed = int(merge_config(load_yaml(CONFIG), override or {}).get("seed", 0))
    return merge_config(override or {}, {"seed": seed + draw})


def ensemble(bindir: Path, members: list[Path], folder: Path) -> Path:
    """``folder/best.pt``, the ensemble of ``members`` (``centerloc3d ensemble``: their head maps averaged)."""
    folder.mkdir(parents=True, exist_ok=True)
    sh(bindir / "centerloc3d", "ensemble", *members, "--out", folder / "best.pt")
    return folder / "best.pt"


def side_by_side(top: Path, bottom: Path, out: Path, width: int = 960) -> None:
    """One picture: ``top`` over ``bottom``, each resized to ``width`` px (e.g. a synthetic frame over a real one)."""
    import cv2

    rows = []
    for path in (top, bottom):
        image = cv2.imread(str(path))
        if image is None:
            raise FileNotFoundError(f"{path}: not a readable image")
        rows.append(cv2.resize(image, (width, round(image.shape[0] * width / image.shape[1])), interpolation=cv2.INTER_AREA))
    cv2.imwrite(str(out), np.concatenate(rows, 0), [cv2.IMWRITE_JPEG_QUALITY, 85])


def official_calibration() -> Path:
    """The official calibration XML of scene A's camera (the labelled SVLD-3D frame's)."""
    return next(iter(sorted((REAL / "svld3d" / "Calib").glob("*.xml"))))


def real_predictions(bindir: Path, checkpoint: Path, out: Path, *flags) -> None:
    """``centerloc3d predict`` of ``checkpoint`` on every real frame of the camera into ``out`` (``flags``: more
    options of predict, e.g. ``--raw-sizes``)."""
    calib = official_calibration()
    folder = OUT / "real_input"
    folder.mkdir(exist_ok=True)
    for f in real_frames():
        (folder / f.name).write_bytes(f.read_bytes())
    sh(bindir / "centerloc3d", "predict", "--checkpoint", checkpoint, "--calib", calib, folder, "--out", out,
       "--score-threshold", PREDICT_THRESHOLD, "--quiet", *flags)


def unlabelled_input() -> Path:
    """A folder holding copies of the unlabelled real frames (what pseudo-labels and the size calibration read)."""
    folder = OUT / "pseudo_input"
    folder.mkdir(exist_ok=True)
    for f in unlabelled_real_frames():
        (folder / f.name).write_bytes(f.read_bytes())
    return folder


def calibrate_sizes(bindir: Path, checkpoint: Path) -> None:
    """Calibrate ``checkpoint``'s sizes in place (``centerloc3d calibrate-sizes``): its mean decoded size per class on
    the unlabelled real frames mapped to the mean size of the official labels of OFFICIAL_EXCERPT (five other frames
    of the camera; only their sizes are read), each box scaled about its bottom face's centre (``--anchor bottom``,
    the default; docs/synthetic_to_real.md, "The calibrated box placed from its centroid"). The labelled real frame is
    not measured."""
    sh(bindir / "centerloc3d", "calibrate-sizes", "--checkpoint", checkpoint, "--calib", official_calibration(),
       unlabelled_input(), "--reference", OFFICIAL_EXCERPT, "--out", checkpoint, "--quiet")


BOXES_2D = ROOT / "scenes" / "labels" / "A_real_frames_2d.yaml"  # hand-drawn boxes of real frames (not a scene)


OFFICIAL_EXCERPT = REAL / "svld3d" / "DATA2021_val_excerpt.txt"  # official labels of 5 val frames of this camera


def official_car_sizes(road, camera, excerpt: Path = OFFICIAL_EXCERPT) -> dict | None:
    """``{direction: (l, w, h)}``: the mean size (m) of the official Car labels of ``excerpt`` (an official
    ``DATA2021_*.txt`` list of this camera) per direction of travel (``toward`` / ``away`` / ``parked``,
    :meth:`RoadSection.direction_at` of the label's base point on the road); None without the file."""
    from centerloc3d.io.svld3d import read_flat_list

    if not excerpt.is_file():
        return None
    sizes: dict[str, list] = {}
    for _, _, objects in read_flat_list(excerpt):
        for o in objects:
            if o.type == "Car":
                foot = camera.backproject(np.asarray(o.base_point, dtype=np.float64)[None], 0.0)[0]
                sizes.setdefault(road.direction_at(foot[0]), []).append(o.dims)
    return {d: [float(x) for x in np.mean(v, axis=0)] for d, v in sizes.items()}


def _projected_rect(camera, obj) -> tuple:
    """``(x1, y1, x2, y2)``: the rectangle around the projection of a detection's 3D box (its ``vertex3d``): what the
    3D output says in the image (the regressed vertices, ``vertex2d``, are a separate head and can disagree)."""
    uv = camera.project(obj.vertex3d)
    return (*uv.min(0), *uv.max(0))


def real_2d_report(predictions: Path, iou: float = 0.5, threshold: float = PREDICT_THRESHOLD, along: float = 120.0) -> dict:
    """Vehicles found and detections on nothing in the real frames with hand-drawn 2D boxes (BOXES_2D), by
    :func:`centerloc3d.metrics.hand_boxes.match_hand_boxes` (a detection's rectangle: around its projected 3D box),
    per frame and per direction of travel (``toward`` / ``away``: the scene's carriageway nearest to the lifted box;
    ``parked``: off the road and its shoulders, the parked red car; :meth:`RoadSection.direction_at`).

    In 3D, against the hand boxes lifted to road-aligned boxes (``centerloc3d data lift --fit-scale``: a car's mean
    size scaled to fit its rectangle, as official labels fit boxes to the image; the one official label is 0.13 m
    from its lifted box): ``found_3d``, the vehicles within ``along`` m whose detection (the one that found it in 2D)
    has 3D IoU >= 0.5 with the lifted box, and ``along_error_m``, that detection's position along the road minus the
    lifted box's (m), for every vehicle found in 2D. A proxy for real 3D labels, as good as a by-eye rectangle, and
    biased: lifted from exact silhouettes of generated cars it is 0.1-0.3 m too far and 0.89-0.98 too small
    (``scripts/lift_bias.py``). So ``found_3d_official`` counts the same against a second proxy: each car lifted with
    the mean size of the official labels of its carriageway (:func:`official_car_sizes`; -1 without them). Both stand
    too far against official labels (+0.45 / +0.51 m median on the 16 official cars of the excerpt,
    :mod:`centerloc3d.annotate.anchor_check`): ``found_3d_official_like`` counts against a third, the chain that puts a
    rectangle's box where the labellers put theirs (3D IoU 0.72 with them, +0.20 m): lifted with ``fit_scale``, sized
    by the factors mean(labels) / mean(lifted) of the excerpt, re-placed from its 2D centroid at the new half height
    (:func:`centerloc3d.annotate.anchor_check.calibrated_boxes` with ``centroid``).

    ``found_within``: the vehicles within ``along`` m found in 2D. ``misplaced_3d`` (``misplaced_3d_official_like``):
    the detections that found a vehicle in 2D, at any distance, with 3D IoU < 0.5 with its fit-scale (official-like)
    lifted box; with ``false_positives`` they are the detections a count matched in 3D would call false positives
    (duplicates on a found vehicle aside).
    """
    from centerloc3d.annotate.anchor_check import anchor_check, calibrated_boxes
    from centerloc3d.annotate.lift import lift_frame
    from centerloc3d.geometry import boxes_from_vertices
    from centerloc3d.io.svld3d import read_annotation, read_calibration, read_flat_list
    from centerloc3d.metrics.hand_boxes import match_hand_boxes, read_hand_boxes
    from centerloc3d.metrics.iou import iou3d
    from centerloc3d.scene import load_scene

    road = load_scene(SCENE).road
    camera = read_calibration(official_calibration(), (1920, 1080))
    official = official_car_sizes(road, camera)
    factors = (anchor_check(camera, [o for _, _, objs in read_flat_list(OFFICIAL_EXCERPT) for o in objs])["factors"]
               if official else None)
    out = {"frames": {}, "vehicles": 0, "found": 0, "false_positives": 0, "within": along, "vehicles_within": 0,
           "found_within": 0, "found_3d": 0, "misplaced_3d": 0, "misplaced_3d_official_like": 0 if official else -1,
           "along_error_m": [],
           "found_3d_official": 0 if official else -1, "within_official": 0, "official_sizes": official,
           "found_3d_official_like": 0 if official else -1, "within_official_like": 0,
           "official_like_factors": None if factors is None else [float(f) for f in factors],
           "by_direction": {d: {"vehicles": 0, "found": 0, "vehicles_within": 0, "found_3d": 0}
                            for d in ("toward", "away", "parked")}}
    for frame, boxes in read_hand_boxes(BOXES_2D).items():
        xml = predictions / "Annotations" / f"{frame}.xml"
        if not xml.is_file():
            continue
        dets = [o for o in read_annotation(xml).objects if float(o.extra.get("score", 0)) >= threshold]
        rects = [_projected_rect(camera, o) for o in dets]
        m = match_hand_boxes(rects, [float(o.extra["score"]) for o in dets], boxes["vehicles"], boxes["ignore"], iou)
        lifted = boxes_from_vertices(np.stack([o.vertex3d for o in lift_frame(camera, boxes["vehicles"], boxes["types"],
                                                                             fit_scale=True)]))
        det_boxes = boxes_from_vertices(np.stack([o.vertex3d for o in dets])) if dets else np.zeros((0, 7))
        if official:
            sizes = [official.get(road.direction_at(b[0])) if t == "Car" else None
                     for b, t in zip(lifted, boxes["types"])]
            lifted_official = boxes_from_vertices(np.stack([o.vertex3d for o in lift_frame(
                camera, boxes["vehicles"], boxes["types"], dims=sizes)]))
            official_like = calibrated_boxes(camera, lifted, factors, "centroid")
        matched = dict(m["pairs"])

        def hit(truth, k):  # the detection that found vehicle k in 2D has 3D IoU >= 0.5 with truth[k]
            j = matched.get(k)
            return j is not None and iou3d(truth[k:k + 1], det_boxes[j:j + 1])[0, 0] >= 0.5

        frame_out = {k: m[k] for k in ("vehicles", "found", "false_positives")} | {
            "vehicles_within": 0, "found_within": 0, "found_3d": 0, "misplaced_3d": 0}
        for k, x in enumerate(lifted[:, 0]):
            d = out["by_direction"][road.direction_at(x)]
            d["vehicles"] += 1
            d["found"] += int(k in matched)
            within = lifted[k, 1] <= along
            if k in matched:
                out["along_error_m"].append(float(det_boxes[matched[k], 1] - lifted[k, 1]))
                frame_out["misplaced_3d"] += int(not hit(lifted, k))
                if official:
                    out["misplaced_3d_official_like"] += int(not hit(official_like, k))
            frame_out["found_within"] += int(within and k in matched)
            for tally in (d, frame_out):
                tally["vehicles_within"] += int(within)
                tally["found_3d"] += int(within and hit(lifted, k))
            if official and lifted_official[k, 1] <= along:
                out["within_official"] += 1
                out["found_3d_official"] += int(hit(lifted_official, k))
            if official and official_like[k, 1] <= along:
                out["within_official_like"] += 1
                out["found_3d_official_like"] += int(hit(official_like, k))
        out["frames"][frame] = frame_out
        for k in ("vehicles", "found", "false_positives", "vehicles_within", "found_within", "found_3d", "misplaced_3d"):
            out[k] += frame_out[k]
    out["threshold"] = threshold
    return out


def meets_target(frame: dict, share: Fraction | float = TARGET_SHARE,
                 max_false_positives: int = TARGET_MAX_FALSE_POSITIVES) -> bool:
    """Issue 12's rule on one frame of :func:`real_2d_report` (``frames[name]``): at least ``share`` of its vehicles
    within the report's range found at 3D IoU 0.5 (``found_3d / vehicles_within``, exactly: 4 of 5 is under 5/6; the
    fit-scale proxy) and at most ``max_false_positives`` detections that a count in 3D would call false positives:
    those on nothing (the frame's ``false_positives``) plus ``misplaced_3d`` (found a vehicle in 2D, at any distance,
    at 3D IoU < 0.5). A frame with no vehicle within range meets it on the false positives alone."""
    within = frame["vehicles_within"]
    share_found = Fraction(frame["found_3d"], within) if within else Fraction(1)
    return share_found >= share and frame["false_positives"] + frame["misplaced_3d"] <= max_false_positives


def best_overlaps(gt_root: Path, predictions: Path, threshold: float, along: float = 120.0):
    """For every labelled vehicle of ``gt_root`` (an SVLD-3D root) within ``along`` m: ``(label, detection, iou)``,
    the detection of ``predictions`` (same frame names, score >= ``threshold``) whose rectangle overlaps the label's
    most (rectangles around the projected 3D boxes, each frame's own camera) and that 2D IoU (None and 0.0 when the
    frame has no detection)."""
    from centerloc3d.geometry import box_2d
    from centerloc3d.io.svld3d import annotation_cameras, read_annotation
    from centerloc3d.metrics.iou import iou2d

    def xywh(camera, objs):  # rectangles around the projected 3D boxes
        return box_2d(np.stack([camera.project(o.vertex3d) for o in objs])).reshape(-1, 4)

    camera_of = annotation_cameras(gt_root)
    for xml in sorted((gt_root / "Annotations").glob("*.xml")):
        truth = read_annotation(xml)
        camera = camera_of(truth)
        gt = [o for o in truth.objects if o.vertex3d.mean(0)[1] <= along]
        dets = [o for o in read_annotation(predictions / "Annotations" / xml.name).objects
                if float(o.extra.get("score", 0)) >= threshold]
        if not dets:
            yield from ((o, None, 0.0) for o in gt)
            continue
        overlap = iou2d(xywh(camera, gt), xywh(camera, dets)) if gt else np.zeros((0, len(dets)))
        for o, row in zip(gt, overlap):
            j = int(row.argmax())
            yield o, dets[j], float(row[j])


def labelled_by_direction(predictions: Path, gt_root: Path, along: float = 120.0, iou: float = 0.5,
                          threshold: float = PREDICT_THRESHOLD) -> dict:
    """Recall at 2D IoU >= ``iou`` (rectangles around the projected 3D boxes, detections at the demo's threshold) of
    the labelled vehicles of ``gt_root`` within ``along`` m, per direction of travel of the carriageway nearest to
    each vehicle: the synthetic counterpart of :func:`real_2d_report`'s split."""
    from centerloc3d.scene import load_scene

    road = load_scene(SCENE).road
    out = {d: {"vehicles": 0, "found": 0} for d in ("toward", "away", "parked")}
    for o, _, best in best_overlaps(gt_root, predictions, threshold, along):
        direction = road.direction_at(o.vertex3d.mean(0)[0])
        out[direction]["vehicles"] += 1
        out[direction]["found"] += int(best >= iou)
    return out


def print_real_2d(boxes: dict) -> None:
    d = boxes["by_direction"]
    print(f"   real frames with our hand-drawn 2D boxes ({BOXES_2D.name}): {boxes['found']} of {boxes['vehicles']} "
          f"vehicles found at 2D IoU >= 0.5 (toward the camera {d['toward']['found']} of {d['toward']['vehicles']}, "
          f"away {d['away']['found']} of {d['away']['vehicles']}, parked {d['parked']['found']} of "
          f"{d['parked']['vehicles']}), {boxes['false_positives']} detections on nothing "
          f"(score >= {boxes.get('threshold', PREDICT_THRESHOLD)}); per frame: " + ", ".join(
              f"{k[-6:]} {v['found']}/{v['vehicles']} ({v['false_positives']} FP)" for k, v in boxes["frames"].items()))
    if "found_within" in boxes:
        official_like = (f", {boxes['misplaced_3d_official_like'] + boxes['false_positives']} against the official-like "
                         f"proxy" if boxes.get("misplaced_3d_official_like", -1) >= 0 else "")
        print(f"   within {boxes['within']:.0f} m: {boxes['found_within']} of {boxes['vehicles_within']} found in 2D; "
              f"detections a count in 3D would call false positives (on nothing, or found in 2D at 3D IoU < 0.5 with "
              f"the lifted box): {boxes['misplaced_3d'] + boxes['false_positives']} against the fit-scale proxy"
              f"{official_like}; per frame (fit-scale): " + ", ".join(
                  f"{k[-6:]} {v['misplaced_3d'] + v['false_positives']}" for k, v in boxes["frames"].items()))
    err = np.asarray(boxes["along_error_m"])
    ways = ", ".join(f"{w} {d[w]['found_3d']} of {d[w]['vehicles_within']}" for w in ("toward", "away", "parked"))
    errors = (f"median error {np.median(err):+.2f} m, median |error| {np.median(np.abs(err)):.2f} m" if len(err)
              else "none")
    print(f"   in 3D, against the hand boxes lifted to 3D (data lift --fit-scale; a proxy for real labels): "
          f"{boxes['found_3d']} of {boxes['vehicles_within']} vehicles within {boxes['within']:.0f} m at 3D IoU >= 0.5 "
          f"({ways}); position along the road of the {len(err)} found in 2D: {errors}; per frame: "
          + ", ".join(f"{k[-6:]} {v['found_3d']}/{v['vehicles_within']}" for k, v in boxes["frames"].items()))
    if boxes.get("official_sizes"):
        sizes = ", ".join(f"{d} {'x'.join(f'{v:.2f}' for v in s)}" for d, s in sorted(boxes["official_sizes"].items()))
        print(f"   in 3D, against the hand boxes lifted with the official labels' mean car size of their carriageway "
              f"({OFFICIAL_EXCERPT.name}: {sizes} m): {boxes['found_3d_official']} of {boxes['within_official']} "
              f"vehicles within {boxes['within']:.0f} m at 3D IoU >= 0.5")
    if boxes.get("official_like_factors"):
        print(f"   in 3D, against the hand boxes lifted as official labels are placed (fit-scale, sizes x "
              f"{', '.join(f'{f:.3f}' for f in boxes['official_like_factors'])}, re-placed from the 2D centroid; "
              f"the chain of centerloc3d.annotate.anchor_check): {boxes['found_3d_official_like']} of "
              f"{boxes['within_official_like']} vehicles within {boxes['within']:.0f} m at 3D IoU >= 0.5")
    if "found_within" in boxes:
        met = {k[-6:]: meets_target(v) for k, v in boxes["frames"].items()}
        print(f"   the issue's rule on each frame (>= {TARGET_SHARE} of its vehicles within {boxes['within']:.0f} m "
              f"at 3D IoU >= 0.5 against the fit-scale proxy, <= {TARGET_MAX_FALSE_POSITIVES} detection(s) a 3D count "
              f"would call false positives): met on {sum(met.values())} of {len(met)} frames; " + ", ".join(
                  f"{k} {'met' if ok else 'not met'}" for k, ok in met.items()))


def operating_point_line(metrics_file: Path) -> str:
    """Print and return what the model finds of the CARS of an evaluation at its operating point (the issue's target
    measure: found at 3D IoU 0.5 within 120 m, detections on nothing), from the report's operating-point section."""
    from centerloc3d.metrics.operating_point import summary_line

    line = summary_line(json.loads(metrics_file.read_text())["operating_point"], within=120.0, class_name="Car")
    print(f"   {line}")
    return line


def real_report(title: str, metrics_file: Path, predictions: Path) -> dict:
    """AP on the labelled real frame (metrics_file) and, for each labelled vehicle, the nearest detection of
    ``predictions``: its ground distance (m) and the paper's localisation precision 1 - distance / range."""
    from centerloc3d.io.svld3d import read_annotation

    m = json.loads(metrics_file.read_text())["overall"]
    a = m["all"]
    root = labelled_real_root()
    nearest = []
    for xml in sorted((root / "Annotations").glob("*.xml")):
        dets = read_annotation(predictions / "Annotations" / xml.name).objects
        centres = np.array([o.vertex3d.mean(0)[:2] for o in dets]).reshape(-1, 2)
        for o in read_annotation(xml).objects:
            c = o.vertex3d.mean(0)[:2]
            d = float(np.min(np.linalg.norm(centres - c, axis=1))) if len(centres) else float("inf")
            rng = float(np.linalg.norm(c))
            nearest.append({"frame": xml.stem, "range_m": rng, "nearest_detection_m": d, "P_loc": max(0.0, 1 - d / rng)})
    print(f"\n== {title}")
    print(f"   {m['n_gt']} labelled vehicle(s), {m['n_det']} detections at score >= {PREDICT_THRESHOLD}: "
          f"AP2D@0.5 {a['AP2D@0.5']['11point']:.3f}, AP3D@0.5 {a['AP3D@0.5']['11point']:.3f}, "
          f"matched at 3D IoU 0.5: {a['n_matched']}")
    for n in nearest:
        print(f"   labelled vehicle at {n['range_m']:.1f} m: the nearest detection is {n['nearest_detection_m']:.2f} m "
              f"from it (1 - error / range = {n['P_loc']:.3f})")
    return {"n_gt": m["n_gt"], "n_det": m["n_det"], "AP2D@0.5": a["AP2D@0.5"]["11point"],
            "AP3D@0.5": a["AP3D@0.5"]["11point"], "matched_3d": a["n_matched"], "nearest": nearest}


def main(argv=None) -> int:
    global OUT
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(OUT), help="output folder (default: runs/demo-real); its data is reused")
    ap.add_argument("--train-frames", type=int, default=TRAIN_FRAMES)
    ap.add_argument("--no-pseudo", action="store_true", help="round 0 only (no pseudo-label round)")
    ap.add_argument("--raw-sizes", action="store_true",
                    help="leave the final model's sizes as the network decodes them (no 'centerloc3d calibrate-sizes')")
    ap.add_argument("--cpu-bf16", choices=("auto", "true", "false"), default=None,
                    help="replace the config's schedule.cpu_bf16 (false, the config's: float32 on any CPU; auto: bfloat16 where native)")
    ap.add_argument("--override", type=mapping_arg, default=None, metavar="JSON|FILE.yaml",
                    help='keys merged into configs/demo_real.yaml (JSON or a YAML file of them), e.g. '
                         '\'{"data": {"input_size": [960, 480]}}\'')
    ap.add_argument("--scene-override", type=mapping_arg, default=None, metavar="JSON|FILE.yaml",
                    help='sections merged into scenes/A_real.yaml (ablations): JSON, e.g. \'{"traffic": {"style": '
                         '"shaped"}}\', or a YAML file of them, e.g. scenes/overrides/A_real_occluders.yaml')
    ap.add_argument("--lift-frames", nargs="+", metavar="FRAME", default=None,
                    help="round 1 on these unlabelled real frames' hand-drawn boxes (scenes/labels/A_real_frames_2d.yaml) "
                         "lifted to 3D (centerloc3d data lift) instead of pseudo-labels, e.g. session0_center_005213")
    ap.add_argument("--pseudo-option", action="append", default=[], metavar="ARG",
                    help="one more argument of 'centerloc3d pseudo-label' (repeatable; ablations), e.g. "
                         "--pseudo-option=--no-ignore-regions --pseudo-option=--no-scene-sizes")
    ap.add_argument("--draws", type=int, default=1, metavar="N",
                    help="train N draws of the recipe (seeds seed ... seed + N - 1) and make the final model their "
                         "ensemble, the pseudo-labels their round-0 ensemble's (default 1: one model, the CPU budget's; "
                         "N > 1 costs about N times the training)")
    ap.add_argument("--report", metavar="PREDICTIONS", default=None,
                    help="only print the hand-drawn-box report of a predictions folder (centerloc3d predict --out) of "
                         "the real frames, at the demo's score threshold, and exit")
    ap.add_argument("--gt", metavar="ROOT", default=None,
                    help="with --report: the predictions are of the labelled (synthetic) frames of this SVLD-3D root; "
                         "print their recall per direction of travel instead")
    ap.add_argument("--threshold", type=float, default=PREDICT_THRESHOLD,
                    help=f"with --report: the score threshold (default: the demo's {PREDICT_THRESHOLD}); the predictions "
                         "must have been written with a threshold no higher")
    args = ap.parse_args(argv)
    if args.report and args.gt:
        d = labelled_by_direction(Path(args.report), Path(args.gt), threshold=args.threshold)
        print("   labelled vehicles within 120 m found at 2D IoU >= 0.5: " + ", ".join(
            f"{k} {v['found']} of {v['vehicles']}" for k, v in d.items()))
        return 0
    if args.report:
        print_real_2d(real_2d_report(Path(args.report), threshold=args.threshold))
        return 0
    OUT = Path(args.out).resolve()
    if args.draws < 1:
        print(f"--draws must be at least 1, got {args.draws}", file=sys.stderr)
        return 2
    if args.draws > 1 and (args.lift_frames or args.no_pseudo):
        print("--draws N > 1 runs the pseudo-label recipe: drop --lift-frames / --no-pseudo", file=sys.stderr)
        return 2
    if args.draws > 1 and (OUT / "train" / "last.pt").exists():
        print(f"{OUT / 'train'}: holds a one-draw run's round 1; give --draws {args.draws} another --out", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    if not REAL.is_dir() or labelled_real_root() is None:
        print(f"demo-real needs the real reference frames under {REAL}", file=sys.stderr)
        return 2
    bindir = Path(sys.executable).parent
    t0 = time.time()
    print("== 1. plate of scene A's real view", flush=True)
    build_plate(bindir)
    print(f"== 2. scene A_real at {RENDER_SCALE} x 1920x1080", flush=True)
    scene = derived_scene(args.scene_override)
    print(f"== 3. synthetic frames: {args.train_frames} training + {TEST_FRAMES} held-out test frames", flush=True)
    sh(bindir / "simgen", "generate", "--scene", scene, "--num", args.train_frames, "--out", OUT / "data",
       "--seed", TRAIN_SEED, "--workers", 2, "--quiet")
    sh(bindir / "simgen", "generate", "--scene", scene, "--num", TEST_FRAMES, "--out", OUT / "test",
       "--seed", TEST_SEED, "--workers", 2, "--quiet")
    sh(bindir / "simgen", "check", OUT / "data")
    sh(bindir / "simgen", "check", OUT / "test")
    side_by_side(OUT / "data" / "JPEGImages" / "A_real_000003.jpg", unlabelled_real_frames()[0],
                 OUT / "synthetic_vs_real.jpg")
    print(f"   a synthetic frame over a real one: {OUT / 'synthetic_vs_real.jpg'}")
    t_gen = time.time()
    print("== 4. round 0: training on the synthetic frames" + (f" ({args.draws} draws)" if args.draws > 1 else ""),
          flush=True)
    round0_members = []
    for i in range(args.draws):
        config = train_config("round0" if i == 0 else f"round0_draw{i}", None, args.cpu_bf16, draw_override(args.override, i))
        round0_members.append(train_run(bindir, config, OUT / ("train_synthetic" if i == 0 else f"train_synthetic_draw{i}")))
    best = round0_members[0] if args.draws == 1 else ensemble(bindir, round0_members, OUT / "train_synthetic_ensemble")
    t_train = time.time()
    calib = official_calibration()
    if args.lift_frames:
        print("== 5. round 1: synthetic + real frames with our hand-drawn boxes lifted to 3D (centerloc3d data lift)",
              flush=True)
        leaked = sorted(set(args.lift_frames) - {f.stem for f in unlabelled_real_frames()})
        if leaked:
            print(f"--lift-frames takes only the unlabelled real frames, not {', '.join(leaked)}", file=sys.stderr)
            return 2
        sh(bindir / "centerloc3d", "data", "lift", BOXES_2D, "--images", REAL / "real_frames_sceneA", "--calib", calib,
           "--frames", *args.lift_frames, "--out", OUT / "lifted")
        real_source, round1_name = OUT / "lifted", f"round 1 (+ lifted hand boxes of {', '.join(args.lift_frames)})"
    elif not args.no_pseudo:
        print("== 5. pseudo-labels on the unlabelled real frames, then round 1 (synthetic + pseudo-labelled real)",
              flush=True)
        real_source = OUT / ("pseudo" if args.draws == 1 else "pseudo_ensemble")
        sh(bindir / "centerloc3d", "pseudo-label", "--checkpoint", best, "--calib", calib, unlabelled_input(),
           "--out", real_source, "--score-threshold", PSEUDO_THRESHOLD, "--road-scene", scene, *args.pseudo_option)
        round1_name = "round 1 (+ pseudo-labels)"
    if args.lift_frames or not args.no_pseudo:
        round1_members = []
        for i, init in enumerate(round0_members):
            config = train_config("round1" if args.draws == 1 else f"round1_draw{i}", real_source, args.cpu_bf16,
                                  draw_override(args.override, i))
            round1_members.append(train_run(bindir, config, OUT / ("train" if args.draws == 1 else f"train_draw{i}"),
                                            "--init-from", init))
        final = round1_members[0] if args.draws == 1 else ensemble(bindir, round1_members, OUT / "train")
        of_draws = "" if args.draws == 1 else f", ensemble of {args.draws} draws"
        rounds = {"round0": (f"round 0 (synthetic only){of_draws}", best), "round1": (f"{round1_name}{of_draws}", final)}
    else:
        rounds = {"round0": ("round 0 (synthetic only)", best)}
    flags = {tag: ["--raw-sizes"] for tag in rounds}  # each round with the network's own sizes
    if not args.raw_sizes:  # and the final model, calibrated in place, once more as it is
        print("== 5b. the final model's sizes calibrated to the camera's official labels (centerloc3d calibrate-sizes)",
              flush=True)
        final_tag = list(rounds)[-1]
        final_name, final = rounds[final_tag]
        calibrate_sizes(bindir, final)
        rounds[f"{final_tag}_sizes"] = (f"{final_name} + sizes calibrated", final)
    print("== 6. predictions on the real frames; metrics on the labelled real frame and the synthetic test set",
          flush=True)
    results = {}
    for tag, (name, ckpt) in rounds.items():
        extra = flags.get(tag, [])
        real_predictions(bindir, ckpt, OUT / f"predict_real_{tag}", *extra)
        sh(bindir / "centerloc3d", "eval", "--checkpoint", ckpt, "--data", OUT / "test", "--split", "all",
           "--out", OUT / f"eval_synthetic_{tag}", "--quiet", *extra)
        sh(bindir / "centerloc3d", "eval", "--checkpoint", ckpt, "--data", labelled_real_root(), "--split", "all",
           "--region", "120", "25", "--score-threshold", PREDICT_THRESHOLD, "--out", OUT / f"eval_real_{tag}", "--quiet",
           *extra)
        synthetic = headline(f"{name}: held-out synthetic frames of A_real", OUT / f"eval_synthetic_{tag}" / "metrics.json")
        synthetic["operating_point"] = operating_point_line(OUT / f"eval_synthetic_{tag}" / "metrics.json")
        real = real_report(f"{name}: the labelled REAL frame (1 labelled car; unlabelled vehicles not scored)",
                           OUT / f"eval_real_{tag}" / "metrics.json", OUT / f"predict_real_{tag}")
        boxes = real_2d_report(OUT / f"predict_real_{tag}")
        print_real_2d(boxes)
        results[tag] = {"name": name, "synthetic": synthetic, "real_labelled": real, "real_2d": boxes}
        frame = unlabelled_real_frames()[0].stem
        side_by_side(OUT / f"predict_real_{tag}" / "vis" / f"{frame}.jpg",
                     OUT / f"predict_real_{tag}" / "vis" / "session0_center_000000.jpg", OUT / f"predictions_real_{tag}.jpg")
    elapsed = time.time() - t0
    print(f"\n   time: plate + generation {t_gen - t0:.0f} s, round 0 {t_train - t_gen:.0f} s, "
          f"total {elapsed:.0f} s; everything under {OUT}")
    (OUT / "summary.json").write_text(json.dumps({"seconds": {"generation": t_gen - t0, "round0": t_train - t_gen,
                                                              "total": elapsed}, "rounds": results}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
