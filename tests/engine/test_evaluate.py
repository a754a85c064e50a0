"""The evaluation engine: truths from real generated labels, hand-worked APs, regions from the manifest, skipped files,
and ``centerloc3d eval`` end to end on a tiny checkpoint."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.data.dataset import Source, SVLD3DDataset
from centerloc3d.engine.evaluate import evaluate_checkpoint, scene_regions, truth_of
from centerloc3d.io.svld3d import DatasetLayout, read_annotation
from centerloc3d.metrics import evaluate

EXE = Path(sys.executable).with_name("centerloc3d")
AP_METRICS = ("AP3D@0.5", "AP3D@0.7", "AP2D@0.5", "AP2D@0.7")
CLASS_OF = {"Car": 0, "Truck": 1, "Bus": 2}
ENG_REGION = (60.0, 25.0)  # engine_data's scene: region {along: 60, across: 25} (tests/engine/conftest.py)


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=900)


def xml_objects(root: Path, ids=None) -> dict:
    """``{image id: [ObjectLabel]}`` read straight from the annotation files."""
    layout = DatasetLayout(root)
    return {i: read_annotation(layout.annotation(i)).objects for i in (ids or layout.annotation_ids())}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, engine_data, train_config_text):
    """A checkpoint trained one step on engine_data (its scores are meaningless; the plumbing is what counts)."""
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.train import train

    tmp = tmp_path_factory.mktemp("evalckpt")
    cfg = tmp / "cfg.yaml"
    cfg.write_text(train_config_text(engine_data, epochs=1, frozen=0, steps=1))
    train(load_train_config(cfg), tmp / "run", progress=False)
    return tmp / "run" / "best.pt"


@pytest.fixture(scope="module")
def real_truths(engine_data):
    """``(truths, scene_of, image ids)`` of every generated frame, built by ``truth_of`` from the loaded samples."""
    ds = SVLD3DDataset([Source(str(engine_data))], input_size=(128, 96), augment=None)
    truths = [truth_of(ds.load_sample(i)) for i in range(len(ds))]
    return truths, [e.calib.stem for e in ds.entries], [e.image_id for e in ds.entries]


def copy_of(root: Path, tmp_path: Path, name="copy") -> Path:
    out = tmp_path / name
    shutil.copytree(root, out)
    return out


# ------------------------------------------------------------------ truths and hand-worked metrics
def test_truth_of_gives_the_labelled_boxes(engine_data, real_truths):
    truths, scene_of, ids = real_truths
    objects = xml_objects(engine_data, ids)
    assert set(scene_of) == {"eng"} and len(truths) == 6
    for t, iid in zip(truths, ids):
        objs = objects[iid]
        assert len(t["cls"]) == len(objs) >= 1
        for box, b2, c, obj in zip(t["boxes3d"], t["boxes2d"], t["cls"], objs):
            v = obj.vertex3d
            np.testing.assert_allclose(box[:3], v.mean(0), atol=1e-9)           # centre of the 8 vertices
            np.testing.assert_allclose(box[3:6], obj.dims, atol=1e-6)           # (l, w, h) of veh_size
            assert box[2] == pytest.approx(obj.dims[2] / 2, abs=1e-9)          # standing on the road
            np.testing.assert_allclose(b2[:2], obj.vertex2d.min(0), atol=1e-9)  # left, top of the 8 vertices
            np.testing.assert_allclose(b2[:2] + b2[2:], obj.vertex2d.max(0), atol=1e-9)
            assert c == CLASS_OF[obj.type]
    assert sum(len(t["cls"]) for t in truths) >= 15


def test_ground_truth_fed_back_as_detections_scores_one(engine_data, real_truths):
    truths, scene_of, _ = real_truths
    regions = scene_regions(engine_data, sorted(set(scene_of)))
    assert regions == {"eng": ENG_REGION}
    rng = np.random.default_rng(0)
    dets = [{**{k: v.copy() for k, v in t.items()}, "scores": rng.uniform(0.1, 1.0, len(t["cls"]))} for t in truths]
    n_gt = sum(len(t["cls"]) for t in truths)
    for one_to_one in (True, False):
        res = evaluate(dets, truths, regions, scene_of, one_to_one=one_to_one)
        o = res["overall"]
        assert o["n_gt"] == o["n_det"] == n_gt == sum(len(v) for v in xml_objects(engine_data).values())
        assert o["all"]["n_matched"] == n_gt == len(res["objects"])
        for entry in list(o["classes"].values()) + [o["all"]]:
            for m in AP_METRICS:
                assert entry[m]["11point"] == pytest.approx(1.0) and entry[m]["all"] == pytest.approx(1.0), m
            assert entry["P_loc"] == pytest.approx(1.0) and entry["E_loc"] == pytest.approx(0.0, abs=1e-9)
            assert entry["P_dim"] == pytest.approx(1.0)
        assert res["settings"]["regions"] == {"eng": list(ENG_REGION)}


def hand_box(k: int, image: int, cls: int):
    """A 4.4 x 1.8 x 1.5 m box and its 2D rectangle, 20 m apart from every other ``k`` (no overlaps anywhere)."""
    x, y = -6.0 + 4.0 * (k % 4), 15.0 + 20.0 * k + 200.0 * image
    return [x, y, 0.75, 4.4, 1.8, 1.5, 0.0], [50.0 * k, 10.0 + 40.0 * image, 30.0, 20.0], cls


def image_of(boxes, scores=None) -> dict:
    d = {"boxes3d": np.array([b[0] for b in boxes]).reshape(-1, 7), "boxes2d": np.array([b[1] for b in boxes]).reshape(-1, 4),
         "cls": np.array([b[2] for b in boxes], dtype=int)}
    if scores is not None:
        d["scores"] = np.asarray(scores, dtype=float)
    return d


# Five cars in two images (3 + 2) and one bus. The detections copy four of the cars exactly (car 4 of image 1 is
# missed), add one car where there is none (the false positive) and copy the bus.
# Car detections by score (recall = TP / 5, precision = TP / rank):
#   FP ranked 3rd:  TP TP FP TP TP -> (R, P) = (.2, 1) (.4, 1) (.4, 2/3) (.6, 3/4) (.8, 4/5)
#     11-point: t = 0, .1, .2, .3, .4 -> max P at R >= t = 1; t = .5, .6, .7, .8 -> 4/5; t = .9, 1 -> 0
#               (5 * 1 + 4 * 0.8) / 11 = 8.2 / 11 = 0.745454...
#     all-point: envelope 1 up to R = .4, then 4/5 up to R = .8: 0.4 * 1 + 0.4 * 0.8 = 0.72
#   FP ranked 1st:  FP TP TP TP TP -> (0, 0) (.2, 1/2) (.4, 2/3) (.6, 3/4) (.8, 4/5): envelope 4/5 up to R = .8
#     11-point: t = 0 .. .8 (9 points) -> 4/5; t = .9, 1 -> 0: 9 * 0.8 / 11 = 7.2 / 11 = 0.654545...
#     all-point: 0.8 * 0.8 = 0.64
# The bus: AP 1 either way; "all" is the mean over the two classes. P_loc over the 5 matched pairs (exact copies): 1.
@pytest.mark.parametrize("fp_score, ap11, ap_all", [(0.75, 8.2 / 11, 0.72), (0.99, 7.2 / 11, 0.64)])
def test_one_missed_vehicle_and_one_false_positive_by_hand(fp_score, ap11, ap_all):
    cars0 = [hand_box(k, 0, 0) for k in range(3)]
    cars1 = [hand_box(k, 1, 0) for k in range(3, 5)]
    bus = hand_box(7, 1, 2)
    truths = [image_of(cars0), image_of(cars1 + [bus])]
    fp = hand_box(9, 0, 0)
    dets = [image_of(cars0 + [fp], [0.9, 0.8, 0.7, fp_score]),  # car scores 0.9, 0.8 (image 0), 0.7, 0.6 (images 0, 1)
            image_of(cars1[:1] + [bus], [0.6, 0.5])]            # car 4 (cars1[1]) is missed
    res = evaluate(dets, truths, {"s": (120.0, 25.0)}, ["s", "s"])
    car, bus_r, all_ = res["overall"]["classes"]["Car"], res["overall"]["classes"]["Bus"], res["overall"]["all"]
    for m in AP_METRICS:  # the matched detections are exact copies: every threshold gives the same AP
        assert car[m]["11point"] == pytest.approx(ap11) and car[m]["all"] == pytest.approx(ap_all), m
        assert bus_r[m]["11point"] == pytest.approx(1.0) and bus_r[m]["all"] == pytest.approx(1.0)
        assert all_[m]["11point"] == pytest.approx((ap11 + 1) / 2) and all_[m]["all"] == pytest.approx((ap_all + 1) / 2)
    assert (car["n_gt"], car["n_det"], car["n_matched"]) == (5, 5, 4)
    assert all_["n_matched"] == 5 and all_["P_loc"] == pytest.approx(1.0) and all_["P_dim"] == pytest.approx(1.0)


# ------------------------------------------------------------------ regions
def test_regions_come_from_the_manifest_or_from_region(engine_data):
    assert scene_regions(engine_data, ["eng"]) == {"eng": ENG_REGION}
    assert scene_regions(engine_data, ["eng", "x"], region=(90, 12)) == {"eng": (90.0, 12.0), "x": (90.0, 12.0)}


def test_a_scene_without_a_region_is_refused_naming_it(engine_data, tmp_path):
    bare = copy_of(engine_data, tmp_path, "bare")
    (bare / "manifest.json").unlink()  # e.g. a real dataset: no manifest
    with pytest.raises(ValueError, match=r"scene 'eng'.*no manifest\.json.*pass --region ALONG ACROSS"):
        scene_regions(bare, ["eng"])
    moved = copy_of(engine_data, tmp_path, "moved")  # the scene file recorded in the manifest is gone
    manifest = json.loads((moved / "manifest.json").read_text())
    manifest["datasets"][0]["scene_file"] = str(tmp_path / "gone.yaml")
    (moved / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"scene 'eng': its scene file .* cannot be read .*gone\.yaml.*--region"):
        scene_regions(moved, ["eng"])
    with pytest.raises(ValueError, match=r"1 scene\(s\) \(scene 'other': .*does not list it\).*--region"):
        scene_regions(engine_data, ["eng", "other"])


def test_eval_without_a_region_stops_before_running_and_runs_with_one(checkpoint, engine_data, tmp_path):
    bare = copy_of(engine_data, tmp_path, "bare")
    (bare / "manifest.json").unlink()
    out = tmp_path / "report"
    r = cli("eval", "--checkpoint", checkpoint, "--data", bare, "--split", "all", "--out", out, "--quiet")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "scene 'eng'" in r.stderr and "--region" in r.stderr, r.stderr
    assert not out.exists()
    res = evaluate_checkpoint(checkpoint, bare, split=None, region=(80, 20), progress=False)  # what --region passes
    assert res["settings"]["regions"] == {"eng": [80.0, 20.0]}


# ------------------------------------------------------------------ skipped files
def test_unreadable_images_are_counted_named_and_left_out(checkpoint, engine_data, tmp_path):
    root = copy_of(engine_data, tmp_path)
    ids = DatasetLayout(root).annotation_ids()
    garbage, cut = root / "JPEGImages" / f"{ids[1]}.jpg", root / "JPEGImages" / f"{ids[3]}.jpg"
    garbage.write_bytes(b"\xff\xd8 not really a JPEG")
    cut.write_bytes(cut.read_bytes()[:2000])  # cut short: OpenCV alone would decode it with grey rows
    out = tmp_path / "report"
    r = cli("eval", "--checkpoint", checkpoint, "--data", root, "--split", "all", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    warning = [ln for ln in r.stderr.splitlines() if ln.startswith("centerloc3d: warning:")]
    assert len(warning) == 1 and "Skipped 2 file(s)" in warning[0]
    assert garbage.name in warning[0] and cut.name in warning[0]
    s = json.loads((out / "metrics.json").read_text())["settings"]
    assert s["n_skipped_files"] == 2 and len(s["skipped_files"]) == 2
    assert garbage.name in s["skipped_files"][0] and "cannot be decoded" in s["skipped_files"][0]
    assert cut.name in s["skipped_files"][1] and "cut short" in s["skipped_files"][1]
    overall = json.loads((out / "metrics.json").read_text())["overall"]
    kept = [i for k, i in enumerate(ids) if k not in (1, 3)]
    assert overall["n_images"] == 4 and overall["n_gt"] == sum(len(v) for v in xml_objects(root, kept).values())
    report = (out / "report.md").read_text()
    line = next(ln for ln in report.splitlines() if ln.startswith("Skipped 2 file(s)"))
    assert garbage.name in line and cut.name in line


def test_evaluate_checkpoint_lists_skipped_annotations_too(checkpoint, engine_data, tmp_path):
    root = copy_of(engine_data, tmp_path)
    ids = DatasetLayout(root).annotation_ids()
    (root / "Annotations" / f"{ids[0]}.xml").write_text("<annotation><filename>x")  # truncated XML
    res = evaluate_checkpoint(checkpoint, root, split=None, progress=False)
    assert res["settings"]["n_skipped_files"] == 1 and f"{ids[0]}.xml" in res["settings"]["skipped_files"][0]
    assert res["overall"]["n_images"] == 5


# ------------------------------------------------------------------ the command
def test_eval_cli_writes_metrics_and_report(checkpoint, engine_data, tmp_path):
    out = tmp_path / "report"
    r = cli("eval", "--checkpoint", checkpoint, "--data", engine_data, "--split", "all", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("AP3D@0.5 ") and "P_loc" in lines[0] and lines[0].endswith("FPS")
    assert lines[1] == f"report: {out / 'report.md'}" and "warning" not in r.stderr
    for name in ("metrics.json", "report.md", "objects.csv", "errors_vs_distance.png", "bev.png", "pr_curves.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    s = m["settings"]
    assert s["checkpoint"] == str(checkpoint) and s["root"] == str(engine_data) and s["split"] is None
    assert s["regions"] == {"eng": list(ENG_REGION)} and s["fps"] > 0
    assert s["skipped_files"] == [] and s["n_skipped_files"] == 0 and s["one_to_one"] is True
    o = m["overall"]
    assert o["n_images"] == 6 and o["n_gt"] == sum(len(v) for v in xml_objects(engine_data).values())
    assert list(m["scenes"]) == ["eng"] and m["scenes"]["eng"]["n_gt"] == o["n_gt"]
    for metric in AP_METRICS:
        for method in ("11point", "all"):
            assert 0.0 <= o["all"][metric][method] <= 1.0
    assert {"P_loc", "E_loc", "P_dim", "E_dim", "n_matched"} <= set(o["all"])
    report = (out / "report.md").read_text()
    assert "| all scenes | all |" in report and "| scene eng |" in report
    assert "Speed: " in report and "FPS" in report and "Skipped" not in report


def test_eval_cli_operating_point_counts_every_kept_detection_and_truth(checkpoint, engine_data, tmp_path):
    """At the decoding's own score threshold the operating point keeps every decoded detection and sees every truth:
    its counts must agree with the AP section's; below that threshold it is refused before anything runs."""
    out = tmp_path / "report"
    r = cli("eval", "--checkpoint", checkpoint, "--data", engine_data, "--split", "all", "--out", out, "--quiet",
            "--score-threshold", "0.1", "--operating-threshold", "0.1")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[1].startswith("at score >= 0.1: truths found at 3D IoU 0.5 ") and lines[2].startswith("report: ")
    m = json.loads((out / "metrics.json").read_text())
    op, o = m["operating_point"], m["overall"]
    assert op["threshold"] == 0.1 and op["n_det"] == o["n_det"] and op["all"][-1]["within_n_gt"] == o["n_gt"]
    assert sum(r["n_gt"] for r in op["all"]) == o["n_gt"] and len(op["per_image_on_nothing"]) == o["n_images"]
    assert "## At the operating point (score >= 0.1)" in (out / "report.md").read_text()
    low = cli("eval", "--checkpoint", checkpoint, "--data", engine_data, "--split", "all", "--out", tmp_path / "x",
              "--quiet", "--operating-threshold", "0.05")
    assert low.returncode != 0 and "operating threshold 0.05 is below the decoding's score threshold 0.1" in low.stderr
    assert not (tmp_path / "x").exists()
