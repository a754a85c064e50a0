"""The reporting range (eval.max_distance): predict and eval drop the boxes beyond it; pseudo-label, the size
calibration and the annotation tool's pre-annotations see every detection."""
import json

import numpy as np
import pytest

from centerloc3d.cli import main


def _rows(path):
    return [json.loads(line) for line in open(path)]


def _distance(row) -> float:
    return float(np.hypot(*row["box3d"][:2]))


@pytest.fixture(scope="module")
def ranged(one_step_checkpoint, tmp_path_factory):
    """A one-step checkpoint with eval.max_distance halfway between two of its detections' distances (score 0), its
    unlimited detections, and that distance."""
    from centerloc3d.engine.checkpoint import load_checkpoint, save_checkpoint

    scene, root, ckpt = one_step_checkpoint("range")
    tmp = tmp_path_factory.mktemp("range")
    plain = tmp / "plain"
    assert main(["predict", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(plain), "--score-threshold", "0.0", "--quiet"]) == 0
    rows = _rows(plain / "detections.jsonl")
    d = np.sort([_distance(r) for r in rows])
    assert len(d) >= 8 and d[0] < d[-1]
    k = int(np.searchsorted(d, np.median(d)))
    limit = float((d[k - 1] + d[k]) / 2) if d[k - 1] < d[k] else float(d[k]) + 1e-3  # no box exactly on it
    state = load_checkpoint(ckpt)
    state["config"]["eval"] = {**state["config"].get("eval", {}), "max_distance": limit, "predict_threshold": 0.0}
    model = tmp / "ranged.pt"
    save_checkpoint(model, state)
    return scene, root, model, rows, limit


def test_predict_keeps_exactly_the_boxes_within_the_checkpoints_range_and_none_lifts_it(ranged, tmp_path):
    scene, root, model, rows, limit = ranged
    out = tmp_path / "out"
    assert main(["predict", "--checkpoint", str(model), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(out), "--quiet"]) == 0
    kept = _rows(out / "detections.jsonl")
    expected = [r for r in rows if _distance(r) <= limit]
    assert 0 < len(kept) == len(expected) < len(rows)
    assert [(r["frame"], r["score"]) for r in kept] == [(r["frame"], r["score"]) for r in expected]
    assert main(["predict", "--checkpoint", str(model), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(tmp_path / "all"), "--quiet", "--max-distance", "none"]) == 0
    assert len(_rows(tmp_path / "all" / "detections.jsonl")) == len(rows)
    assert main(["predict", "--checkpoint", str(model), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(tmp_path / "near"), "--quiet", "--max-distance", "1e-3"]) == 0
    assert _rows(tmp_path / "near" / "detections.jsonl") == []


def test_a_bad_range_is_refused(ranged, tmp_path, capsys):
    from centerloc3d.engine.inference import Predictor

    _, _, model, _, _ = ranged
    for bad in ("0", "-5", "inf", "far"):
        with pytest.raises(SystemExit):
            main(["predict", "--checkpoint", str(model), "--scene", "s.yaml", "x.jpg", "--out", str(tmp_path),
                  "--max-distance", bad])
        assert "--max-distance" in capsys.readouterr().err
    with pytest.raises(ValueError, match="max_distance"):
        Predictor.from_checkpoint(model, max_distance=float("nan"))
    assert Predictor.from_checkpoint(model, max_distance=False).max_distance is None


def test_the_config_refuses_a_range_that_is_not_a_positive_distance(tmp_path, train_config_text, engine_data):
    from centerloc3d.config_schema import ConfigError
    from centerloc3d.engine.config import load_train_config

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(train_config_text(engine_data, epochs=1, frozen=0, steps=1) + "\neval: {max_distance: -1}\n")
    with pytest.raises(ConfigError, match="eval.max_distance"):
        load_train_config(cfg)


def test_eval_drops_the_detections_beyond_the_range_and_keeps_the_truths(ranged):
    from centerloc3d.engine.evaluate import evaluate_checkpoint

    _, root, model, rows, limit = ranged
    ranged_run = evaluate_checkpoint(model, root, split=None, region=(60, 20), score_threshold=0.0, progress=False)
    whole = evaluate_checkpoint(model, root, split=None, region=(60, 20), score_threshold=0.0, progress=False,
                                max_distance=False)
    assert ranged_run["settings"]["max_distance"] == limit and whole["settings"]["max_distance"] is None
    assert ranged_run["overall"]["n_det"] == sum(_distance(r) <= limit for r in rows) < whole["overall"]["n_det"]
    assert ranged_run["overall"]["n_gt"] == whole["overall"]["n_gt"] > 0


def test_pseudo_labels_and_the_size_calibration_see_every_detection(ranged, tmp_path):
    from centerloc3d.engine.size_calibration import detected_sizes

    scene, root, model, rows, _ = ranged
    out = tmp_path / "pseudo"
    assert main(["pseudo-label", "--checkpoint", str(model), "--scene", str(scene), str(root / "JPEGImages"),
                 "--out", str(out), "--score-threshold", "0.0", "--max-reprojection", "1e6", "--size-tolerance", "1e6",
                 "--quiet"]) == 0
    report = json.loads((out / "pseudo_labels.json").read_text())
    assert report["kept"] + sum(report["removed"].values()) == len(rows)
    sizes, frames = detected_sizes(model, root / "JPEGImages", scene=scene, progress=False)
    assert frames == 4 and sum(len(v) for v in sizes.values()) == len(rows)


def test_the_range_is_measured_from_the_cameras_foot_in_any_world_frame(ranged):
    """The same image under the same camera written in a world frame whose origin is 200 m off the foot: every box
    moves with the frame, and the range keeps the same boxes (from the origin, it would keep none or all)."""
    import cv2

    from centerloc3d.engine.inference import Predictor
    from centerloc3d.scene import load_scene

    scene, root, model, rows, limit = ranged
    P = load_scene(scene).camera_model().P
    shift = np.eye(4)
    shift[:3, 3] = [150.0, -132.3, 0.0]  # X_old = X_new + t: the foot stands at -t, 200 m from the new origin
    images = [np.ascontiguousarray(cv2.imread(str(f))[..., ::-1]) for f in sorted((root / "JPEGImages").glob("*.jpg"))]
    predictor = Predictor.from_checkpoint(model, score_threshold=0.0)
    near = predictor(images, [P] * len(images))
    near_shifted = predictor(images, [P @ shift] * len(images))
    every = Predictor.from_checkpoint(model, score_threshold=0.0, max_distance=False)(images, [P] * len(images))
    assert 0 < sum(map(len, near)) < sum(map(len, every))
    for a, b in zip(near, near_shifted):
        np.testing.assert_allclose(b.score, a.score)
        np.testing.assert_allclose(b.center3d[:, :2], a.center3d[:, :2] - shift[:2, 3], atol=1e-6)
