"""A camera's size calibration (centerloc3d.engine.size_calibration, ``eval.size_scale``, ``centerloc3d
calibrate-sizes``): the factors by hand, the reference labels of real files, the config key, and the command end to
end on a trained checkpoint (the decoding's part: tests/decode/test_size_scale.py)."""
import json

import numpy as np
import pytest
import torch

from centerloc3d.config_schema import ConfigError
from centerloc3d.engine.size_calibration import reference_sizes, size_factors
from centerloc3d.scene import load_scene


def test_factors_worked_by_hand():
    detected = {"Car": np.array([[4.0, 1.6, 1.2], [3.8, 1.4, 1.4]] * 3), "Truck": np.array([[9.0, 2.5, 3.0]] * 2)}
    reference = {"Car": np.array([[4.4, 1.8, 1.5], [4.2, 1.8, 1.3]] * 3), "Truck": np.array([[10.0, 2.5, 3.5]] * 9)}
    scale, table = size_factors(detected, reference, min_count=5)
    # means: detected car 3.9 x 1.5 x 1.3, reference 4.3 x 1.8 x 1.4
    assert list(scale) == ["Car"]
    np.testing.assert_allclose(scale["Car"], [4.3 / 3.9, 1.8 / 1.5, 1.4 / 1.3], rtol=1e-12)
    assert table["Truck"]["factors"] is None and table["Truck"]["detected"] == 2 and "fewer than 5" in table["Truck"]["why"]
    assert table["Bus"]["detected"] == table["Bus"]["reference"] == 0
    np.testing.assert_allclose(size_factors(detected, reference, min_count=2)[0]["Truck"], [10 / 9, 1.0, 3.5 / 3.0])
    with pytest.raises(ValueError, match=r"Car: the reference labels' mean size .* outside \[0.67, 1.50\]"):
        size_factors(detected, {"Car": reference["Car"] * 1.5}, min_count=5)
    with pytest.raises(ValueError, match="min_count"):
        size_factors(detected, reference, min_count=0)


def test_reference_sizes_of_real_files(svld3d_dir, tmp_path):
    # the official list of five frames of scene A's camera: 16 cars; their sizes read here by splitting the lines
    excerpt = svld3d_dir / "DATA2021_val_excerpt.txt"
    dims = [[float(x) for x in token.split(",")[23:26]] for line in excerpt.read_text().split("\n") if line.strip()
            for token in line.split()[2:]]
    sizes = reference_sizes(excerpt)
    assert list(sizes) == ["Car"] and sizes["Car"].shape == (16, 3)
    np.testing.assert_allclose(sizes["Car"], dims)
    # the labelled SVLD-3D frame: one car, <veh_size>4.5 1.8 1.5</veh_size>, as a root and as one file
    root = reference_sizes(svld3d_dir)
    np.testing.assert_allclose(root["Car"], [[4.5, 1.8, 1.5]])
    np.testing.assert_allclose(reference_sizes(next((svld3d_dir / "Annotations").glob("*.xml")))["Car"], [[4.5, 1.8, 1.5]])
    with pytest.raises(FileNotFoundError, match="reference labels not found"):
        reference_sizes(tmp_path / "nothing")
    (tmp_path / "Annotations").mkdir()
    with pytest.raises(ValueError, match="no labelled vehicle"):
        reference_sizes(tmp_path)


def test_config_key_is_validated(make_config):
    from centerloc3d.engine.config import load_train_config

    path = make_config()
    text = path.read_text()
    path.write_text(text + "eval: {size_scale: {Car: [1.02, 1.15, 1.09]}}\n")
    assert load_train_config(path).eval.size_scale == {"Car": (1.02, 1.15, 1.09)}
    for bad, key in (("{Van: [1, 1, 1]}", "eval.size_scale.Van"), ("{Car: [1, 3, 1]}", "eval.size_scale.Car[1]"),
                     ("{Car: [1, 1]}", "eval.size_scale.Car")):
        path.write_text(text + f"eval: {{size_scale: {bad}}}\n")
        with pytest.raises(ConfigError) as info:
            load_train_config(path)
        assert f"'{key}'" in str(info.value)


def _flat_list(path, dims_rows):
    """An official DATA2021 list of one frame whose cars have the sizes ``dims_rows`` (the 2D fields plausible)."""
    objects = []
    for l, w, h in dims_rows:
        v = [100, 100, 50, 40, 0, 125, 120] + [110, 140, 150, 140, 140, 130, 100, 130] * 2 + [l, w, h, 1, 150, 140]
        objects.append(",".join(str(x) for x in v))
    path.write_text("JPEGImages/f.jpg Calib/c.xml " + " ".join(objects) + "\n")
    return path


def _dims_by_class(jsonl):
    rows = [json.loads(line) for line in open(jsonl)]
    return {t: np.array([r["dims"] for r in rows if r["type"] == t]) for t in {r["type"] for r in rows}}, rows


def test_the_command_writes_a_checkpoint_whose_sizes_match_the_reference(one_step_checkpoint, tmp_path):
    from centerloc3d.cli import main
    from centerloc3d.engine.checkpoint import load_checkpoint, save_checkpoint

    scene, root, ckpt = one_step_checkpoint("sizes")
    frames = root / "JPEGImages"
    state = load_checkpoint(ckpt)
    state["config"]["eval"]["predict_threshold"] = 0.0  # an untrained network: every peak is its operating point
    model = tmp_path / "model.pt"
    save_checkpoint(model, state)
    raw = tmp_path / "raw"
    assert main(["predict", "--checkpoint", str(model), "--scene", str(scene), str(frames), "--out", str(raw),
                 "--quiet"]) == 0
    dims, raw_rows = _dims_by_class(raw / "detections.jsonl")
    assert "Car" in dims and len(dims["Car"]) >= 5
    wanted = np.array([1.1, 1.2, 0.9])
    reference = _flat_list(tmp_path / "DATA2021_ref.txt", [dims["Car"].mean(0) * wanted] * 6)
    out = tmp_path / "calibrated.pt"
    assert main(["calibrate-sizes", "--checkpoint", str(model), "--scene", str(scene), str(frames),
                 "--reference", str(reference), "--out", str(out), "--quiet"]) == 0
    calibrated = load_checkpoint(out)
    np.testing.assert_allclose(calibrated["config"]["eval"]["size_scale"]["Car"], wanted, rtol=1e-9)
    assert calibrated["size_calibration"]["classes"]["Car"]["detected"] == len(dims["Car"])
    for k in state["model"]:  # the same network
        assert torch.equal(calibrated["model"][k], state["model"][k])
    assert calibrated["config"]["eval"]["size_anchor"] == "bottom" == calibrated["size_calibration"]["anchor"]
    # its predictions: each car that much larger, standing where it stood; with --anchor centroid, its 2D centroid
    # where the network put it and its centre on that ray at the new half height (0.9 of the height: farther from
    # the camera); --raw-sizes gives the network's again
    centroid = tmp_path / "centroid.pt"
    assert main(["calibrate-sizes", "--checkpoint", str(model), "--scene", str(scene), str(frames),
                 "--reference", str(reference), "--out", str(centroid), "--anchor", "centroid", "--quiet"]) == 0
    assert load_checkpoint(centroid)["config"]["eval"]["size_anchor"] == "centroid"
    camera = load_scene(scene).camera_model().center
    for checkpoint, name in ((out, "got"), (centroid, "got_centroid")):
        assert main(["predict", "--checkpoint", str(checkpoint), "--scene", str(scene), str(frames), "--out",
                     str(tmp_path / name), "--quiet"]) == 0
        _, rows = _dims_by_class(tmp_path / name / "detections.jsonl")
        assert [(r["frame"], r["type"]) for r in rows] == [(r["frame"], r["type"]) for r in raw_rows]
        for r, q in zip(rows, raw_rows):
            car = r["type"] == "Car"
            np.testing.assert_allclose(r["dims"], np.array(q["dims"]) * (wanted if car else np.ones(3)), rtol=1e-6)
            assert r["center3d"][2] == pytest.approx(r["dims"][2] / 2, rel=1e-6)
            if checkpoint == out or not car:
                np.testing.assert_allclose(r["center3d"][:2], q["center3d"][:2], atol=1e-6)
                continue
            np.testing.assert_allclose(r["centroid2d"], q["centroid2d"], atol=1e-4)
            # the camera, the old centre and the new one on one ray: each point's drop below the camera scales its
            # offset from the camera's foot
            old, new = np.asarray(q["center3d"]) - camera, np.asarray(r["center3d"]) - camera
            np.testing.assert_allclose(new, old * new[2] / old[2], rtol=1e-6, atol=1e-6)
            assert np.hypot(*new[:2]) > np.hypot(*old[:2])  # calibrated lower: farther along its ray
    again = tmp_path / "again"
    assert main(["predict", "--checkpoint", str(out), "--scene", str(scene), str(frames), "--out", str(again),
                 "--raw-sizes", "--quiet"]) == 0
    assert (again / "detections.jsonl").read_text() == (raw / "detections.jsonl").read_text()
    # --size-anchor decodes a calibrated checkpoint the other way: the bottom-anchored one as the centroid one
    other = tmp_path / "other"
    assert main(["predict", "--checkpoint", str(out), "--scene", str(scene), str(frames), "--out", str(other),
                 "--size-anchor", "centroid", "--quiet"]) == 0
    assert (other / "detections.jsonl").read_text() == (tmp_path / "got_centroid" / "detections.jsonl").read_text()
    # calibrating the calibrated checkpoint in place measures the network's own sizes: the same factors
    assert main(["calibrate-sizes", "--checkpoint", str(out), "--scene", str(scene), str(frames),
                 "--reference", str(reference), "--out", str(out), "--quiet"]) == 0
    np.testing.assert_allclose(load_checkpoint(out)["config"]["eval"]["size_scale"]["Car"], wanted, rtol=1e-9)
    # eval records the calibration it decoded with, or none with --raw-sizes, and the anchor
    for extra, expected, anchor in (([], list(wanted), "bottom"), (["--raw-sizes"], None, "bottom"),
                                    (["--size-anchor", "centroid"], list(wanted), "centroid")):
        folder = tmp_path / f"eval{len(extra)}"
        assert main(["eval", "--checkpoint", str(out), "--data", str(root), "--split", "all", "--region", "60", "25",
                     "--out", str(folder), "--quiet", *extra]) == 0
        settings = json.loads((folder / "metrics.json").read_text())["settings"]
        recorded = settings["size_scale"]
        assert settings["size_anchor"] == anchor
        if expected is None:
            assert recorded is None
        else:
            np.testing.assert_allclose(recorded["Car"], expected, rtol=1e-9)


def test_a_reference_of_other_sizes_is_refused_naming_the_class(one_step_checkpoint, tmp_path, capsys):
    from centerloc3d.cli import main
    from centerloc3d.engine.checkpoint import load_checkpoint, save_checkpoint

    scene, root, ckpt = one_step_checkpoint("sizes_bad")
    state = load_checkpoint(ckpt)
    state["config"]["eval"]["predict_threshold"] = 0.0
    model = tmp_path / "model.pt"
    save_checkpoint(model, state)
    reference = _flat_list(tmp_path / "far.txt", [(40.0, 20.0, 15.0)] * 6)  # no camera's cars
    out = tmp_path / "calibrated.pt"
    assert main(["calibrate-sizes", "--checkpoint", str(model), "--scene", str(scene), str(root / "JPEGImages"),
                 "--reference", str(reference), "--out", str(out), "--quiet"]) == 2
    assert "Car: the reference labels' mean size" in capsys.readouterr().err and not out.exists()
