"""Ensemble checkpoints (``centerloc3d ensemble``): the members' mean maps, the same detections for a model with
itself, eval / predict / export (ONNX, INT8) reading them as any checkpoint, the mean size calibration, refusals."""
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from centerloc3d.cli import main
from centerloc3d.engine.checkpoint import load_checkpoint, save_checkpoint
from centerloc3d.engine.ensemble import mean_size_scale, write_ensemble
from centerloc3d.engine.inference import Predictor, load_model
from centerloc3d.io.svld3d import read_calibration
from centerloc3d.model.ensemble import CenterLoc3DEnsemble

EXE = Path(sys.executable).with_name("centerloc3d")


@pytest.fixture(scope="module")
def pair(one_step_checkpoint, tmp_path_factory):
    """A checkpoint trained one step, a second one whose float weights are the first's each scaled by a seeded
    factor in [0.7, 1.3] (another network of the same architecture: one step from the same seed would give
    nearly the same weights), and a scratch folder."""
    scene_a, root_a, ckpt_a = one_step_checkpoint("ensa")
    tmp = tmp_path_factory.mktemp("ens")
    state = load_checkpoint(ckpt_a)
    g = torch.Generator().manual_seed(7)
    state["model"] = {k: v * (1 + 0.3 * (2 * torch.rand(v.shape, generator=g) - 1)) if v.is_floating_point() else v
                      for k, v in state["model"].items()}
    ckpt_b = tmp / "b.pt"
    save_checkpoint(ckpt_b, state)
    return SimpleNamespace(root=root_a, scene=scene_a, a=ckpt_a, b=ckpt_b, tmp=tmp,
                           images=sorted((root_a / "JPEGImages").glob("*.jpg")))


def _input(seed=0):
    return torch.randn(2, 3, 96, 128, generator=torch.Generator().manual_seed(seed))


def test_ensemble_maps_are_the_members_mean(pair):
    out = pair.tmp / "ab.pt"
    record = write_ensemble([pair.a, pair.b], out)
    assert record["members"] == 2 and [s["path"] for s in record["sources"]] == [str(pair.a), str(pair.b)]
    ensemble, cfg = load_model(out)
    assert isinstance(ensemble, CenterLoc3DEnsemble) and len(ensemble.members) == 2
    (a, _), (b, _) = load_model(pair.a), load_model(pair.b)
    x = _input()
    with torch.no_grad():
        got, ya, yb = ensemble(x), a(x), b(x)
    assert set(got) == set(ya) == {"heatmap", "offset", "vertex", "size"}
    for key in ya:
        assert not torch.allclose(ya[key], yb[key])  # the members differ, so the mean is a real test
        torch.testing.assert_close(got[key], (ya[key] + yb[key]) / 2, atol=1e-6, rtol=0)
    assert cfg == {**load_checkpoint(pair.a)["config"], "eval": {**load_checkpoint(pair.a)["config"]["eval"],
                                                                 "size_scale": None}}


def test_a_model_with_itself_gives_its_own_detections(pair):
    out = pair.tmp / "aa.pt"
    write_ensemble([pair.a, pair.a], out)
    import cv2

    images = [cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in pair.images]
    h, w = images[0].shape[:2]
    P = [read_calibration(pair.root / "Calib" / "ensa.xml", (w, h)).P] * len(images)
    alone = Predictor.from_checkpoint(pair.a, score_threshold=0.0, K=16)(images, P)
    twice = Predictor.from_checkpoint(out, score_threshold=0.0, K=16)(images, P)
    assert sum(len(d) for d in alone) > 0
    for d1, d2 in zip(alone, twice):
        np.testing.assert_array_equal(d1.cls, d2.cls)
        np.testing.assert_allclose(d2.score, d1.score, atol=1e-6, rtol=0)
        np.testing.assert_allclose(d2.center3d, d1.center3d, atol=1e-4, rtol=0)
        np.testing.assert_allclose(d2.dims, d1.dims, atol=1e-5, rtol=0)


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=300)


def test_cli_ensemble_then_eval_predict_and_export(pair):
    pytest.importorskip("onnxruntime")
    out = pair.tmp / "cli_ab.pt"
    r = cli("ensemble", pair.a, pair.b, "--out", out)
    assert r.returncode == 0, r.stderr
    assert f"ensemble of 2 checkpoints -> {out}" in r.stdout and str(pair.b) in r.stdout
    r = cli("eval", "--checkpoint", out, "--data", pair.root, "--split", "all", "--out", pair.tmp / "eval", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "AP3D@0.5" in json.dumps(json.loads((pair.tmp / "eval" / "metrics.json").read_text()))
    r = cli("predict", pair.root / "JPEGImages", "--checkpoint", out, "--calib", pair.root / "Calib" / "ensa.xml",
            "--out", pair.tmp / "pred", "--score-threshold", 0, "--K", 4, "--quiet", "--no-video")
    assert r.returncode == 0, r.stderr
    assert len((pair.tmp / "pred" / "detections.jsonl").read_text().splitlines()) == 4 * len(pair.images)
    onnx = pair.tmp / "ab.onnx"
    r = cli("export", "--checkpoint", out, "--out", onnx)
    assert r.returncode == 0, r.stderr
    from centerloc3d.engine.onnx_export import OnnxRuntimeRunner

    ensemble, _ = load_model(out)
    x = _input(1)[:1]
    with torch.no_grad():
        ref = ensemble(x)
    got = OnnxRuntimeRunner(onnx)(x)
    for key, value in ref.items():  # the exported graph averages the members as torch does
        np.testing.assert_allclose(got[key].numpy(), value.numpy(), atol=1e-4, rtol=0, err_msg=key)


def test_mean_size_scale_by_hand():
    assert mean_size_scale([None, None]) is None
    np.testing.assert_allclose(mean_size_scale([{"Car": [1.2, 1.0, 0.8]}, None])["Car"], [1.1, 1.0, 0.9])
    got = mean_size_scale([{"Car": [1.0, 1.0, 1.2]}, {"Bus": [2.0, 2.0, 2.0]}, {"Car": [1.0, 1.3, 1.2]}])
    assert set(got) == {"Car", "Bus"}
    np.testing.assert_allclose(got["Car"], [1.0, 1.1, 3.4 / 3])
    np.testing.assert_allclose(got["Bus"], [4 / 3, 4 / 3, 4 / 3])


def test_the_ensemble_keeps_the_mean_calibration(pair):
    b = load_checkpoint(pair.b)
    b["config"]["eval"]["size_scale"] = {"Car": [1.2, 1.0, 0.8]}
    calibrated = pair.tmp / "b_sizes.pt"
    save_checkpoint(calibrated, b)
    out = pair.tmp / "a_bsizes.pt"
    write_ensemble([pair.a, calibrated], out)
    np.testing.assert_allclose(load_checkpoint(out)["config"]["eval"]["size_scale"]["Car"], [1.1, 1.0, 0.9])


def _variant(pair, name, section, key, value):
    state = load_checkpoint(pair.b)
    state["config"][section][key] = value
    path = pair.tmp / f"{name}.pt"
    save_checkpoint(path, state)
    return path


def test_members_that_do_not_fit_together_are_refused(pair):
    wider = _variant(pair, "wide", "data", "input_size", [160, 96])
    with pytest.raises(ValueError, match=r"wide\.pt: data\.input_size is \(160, 96\).*one input"):
        write_ensemble([pair.a, wider], pair.tmp / "x.pt")
    other = _variant(pair, "fpn", "model", "fpn_channels", 96)
    with pytest.raises(ValueError, match=r"fpn\.pt: model\.fpn_channels is 96.*one architecture"):
        write_ensemble([pair.a, other], pair.tmp / "x.pt")
    with pytest.raises(ValueError, match="at least 2 checkpoints"):
        write_ensemble([pair.a], pair.tmp / "x.pt")
    with pytest.raises(ValueError, match="is one of the members"):
        write_ensemble([pair.a, pair.b], pair.a)
    nested = pair.tmp / "n.pt"
    write_ensemble([pair.a, pair.b], nested)
    with pytest.raises(ValueError, match=r"n\.pt: already an ensemble \(2 members\)"):
        write_ensemble([pair.a, nested], pair.tmp / "x.pt")
    assert not (pair.tmp / "x.pt").exists()
    # the command line says the same in one line
    r = cli("ensemble", pair.a, wider, "--out", pair.tmp / "x.pt")
    assert r.returncode == 2 and "data.input_size" in r.stderr and "Traceback" not in r.stderr


def test_an_ensemble_cannot_be_fine_tuned(pair, tmp_path, train_config_text):
    out = pair.tmp / "ft.pt"
    write_ensemble([pair.a, pair.b], out)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(train_config_text(pair.root, epochs=1, frozen=0, steps=1))
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "run"), "--init-from", str(out)]) == 2


def test_int8_export_of_an_ensemble_stays_close_to_its_float_maps(pair, small_dataset):
    pytest.importorskip("onnxruntime")
    from centerloc3d.engine.onnx_export import OnnxRuntimeRunner

    out = pair.tmp / "q_ab.pt"
    write_ensemble([pair.a, pair.b], out)
    _, calib = small_dataset("ensqcalib", 4, seed=7, tilt=0.30, along=60)  # other frames of a scene like the members'
    int8 = pair.tmp / "ab_int8.onnx"
    r = cli("export", "--checkpoint", out, "--format", "onnx", "--int8", "--calib-data", calib, "--calib-frames", 4,
            "--out", int8)
    assert r.returncode == 0, r.stderr
    import cv2

    from centerloc3d.data.dataset import normalize_image
    from centerloc3d.data.transforms import to_input_size
    from centerloc3d.engine.inference import _bare_sample

    ensemble, _ = load_model(out)
    runner = OnnxRuntimeRunner(int8)
    pred = Predictor.from_checkpoint(out)
    worst = {}
    for path in pair.images:  # the frames' network inputs (INT8 ranges are calibrated on such frames, not on noise)
        image = np.ascontiguousarray(cv2.imread(str(path))[..., ::-1])
        sample = to_input_size(_bare_sample(image, np.eye(3, 4)), pred.input_size, pred.resize, pred.crop)
        x = normalize_image(sample.image)[None]
        with torch.no_grad():
            ref = ensemble(x)
        got = runner(x)
        for key, value in ref.items():
            worst[key] = max(worst.get(key, 0.0), float((got[key] - value).abs().max()))
    # measured: max |int8 - float| heatmap 1.4e-3, offset 1.2e-2, vertex 1.3e-2, size 1.6e-2 (as one network's in
    # tests/engine/test_quantize.py); the same bounds as there
    assert worst["heatmap"] < 0.01, worst
    assert worst["offset"] < 0.08 and worst["vertex"] < 0.08 and worst["size"] < 0.08, worst
