"""``centerloc3d export --int8`` (onnxruntime static quantisation) and ``eval --runtime onnxruntime``, on generated frames."""
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

from centerloc3d.data.dataset import normalize_image  # noqa: E402
from centerloc3d.data.transforms import to_input_size  # noqa: E402
from centerloc3d.engine.inference import Predictor, _bare_sample, load_model  # noqa: E402
from centerloc3d.engine.onnx_export import OnnxRuntimeRunner, export_checkpoint  # noqa: E402
from centerloc3d.engine.quantize import calibration_inputs  # noqa: E402
from centerloc3d.io.files import file_digest  # noqa: E402

EXE = Path(sys.executable).with_name("centerloc3d")
SCENE = dict(tilt=0.30, along=60, traffic="{vehicles: [4, 8]}")  # as the one_step_checkpoint fixture's frames


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def quantised(one_step_checkpoint, small_dataset, tmp_path_factory):
    """A one-step checkpoint, its 4 frames, 4 other frames of the same scene (seed 7) for calibration, and its
    float32 and INT8 exports (the INT8 one written by the CLI)."""
    scene, root, ckpt = one_step_checkpoint("quantscene")
    _, calib = small_dataset("quantcalib", 4, seed=7, **SCENE)
    tmp = tmp_path_factory.mktemp("quant")
    int8 = tmp / "model_int8.onnx"
    r = cli("export", "--checkpoint", ckpt, "--format", "onnx", "--int8", "--calib-data", calib, "--calib-frames", 4,
            "--out", int8)
    assert r.returncode == 0, r.stderr
    assert "int8" in r.stdout
    fp32 = export_checkpoint(ckpt, tmp / "model.onnx")
    return SimpleNamespace(scene=scene, root=root, ckpt=ckpt, calib=calib, tmp=tmp, int8=int8, fp32=fp32,
                           images=sorted((root / "JPEGImages").glob("*.jpg")))


def _inputs(q, pred):
    """The Predictor's network inputs of the 4 test frames (its own crop, resize and normalisation)."""
    ims = [np.ascontiguousarray(cv2.imread(str(p))[..., ::-1]) for p in q.images]
    samples = [to_input_size(_bare_sample(im, np.eye(3, 4)), pred.input_size, pred.resize, pred.crop) for im in ims]
    return [torch.stack([normalize_image(s.image)]) for s in samples]


def test_int8_model_is_quantised_keeps_float_outputs_and_the_checkpoint_check(quantised):
    proto = onnx.load(str(quantised.int8))
    ops = [n.op_type for n in proto.graph.node]
    assert ops.count("QuantizeLinear") >= 20 and ops.count("DequantizeLinear") >= 20
    # every ReLU after a quantised convolution is folded into its output range (11 % faster on ResNet-50): the float
    # graph's ReLUs are gone, only those between float nodes could stay
    float_relus = [n.op_type for n in onnx.load(str(quantised.fp32)).graph.node].count("Relu")
    assert float_relus >= 5 and ops.count("Relu") < float_relus / 2, (float_relus, ops.count("Relu"))
    weights = {i.name: i for i in proto.graph.initializer}
    int8_weights = [w for w in weights.values() if w.data_type == onnx.TensorProto.INT8]
    assert len(int8_weights) >= 10 and any(len(w.dims) == 4 for w in int8_weights)  # conv kernels stored as int8
    meta = {e.key: e.value for e in proto.metadata_props}
    assert meta["centerloc3d.checkpoint_sha256"] == file_digest(quantised.ckpt)
    assert meta["centerloc3d.calibration_frames"] == "4" and "QDQ" in meta["centerloc3d.quantization"]
    # the nodes producing the outputs run in float: no QuantizeLinear reads an output tensor
    producer = {o: n for n in proto.graph.node for o in n.output}
    assert {producer[o].op_type for o in ("heatmap", "pooled", "offset", "vertex", "size")} <= {"Clip", "MaxPool", "Conv"}
    quantised_inputs = {n.input[0] for n in proto.graph.node if n.op_type == "QuantizeLinear"}
    assert not quantised_inputs & {"heatmap", "pooled", "offset", "vertex", "size"}

    # the Predictor's check of the checkpoint's hash applies to an INT8 model too
    proto.metadata_props[[e.key for e in proto.metadata_props].index("centerloc3d.checkpoint_sha256")].value = "0" * 64
    other = quantised.tmp / "other_int8.onnx"
    onnx.save(proto, str(other))
    with pytest.raises(ValueError, match="another checkpoint"):
        Predictor.from_checkpoint(quantised.ckpt, runtime="onnxruntime", onnx=other)


def test_int8_heads_are_close_to_the_float_model_through_the_predictor(quantised):
    pred = Predictor.from_checkpoint(quantised.ckpt, runtime="onnxruntime", onnx=quantised.int8)
    assert isinstance(pred.runner, OnnxRuntimeRunner) and pred.runner.path == quantised.int8
    model, _ = load_model(quantised.ckpt)
    worst = {}
    for x in _inputs(quantised, pred):
        with torch.no_grad():
            ref = model(x)
        got = pred.runner(x)
        for key, value in ref.items():
            assert got[key].shape == value.shape
            worst[key] = max(worst.get(key, 0.0), float((got[key] - value).abs().max()))
        # sigmoid + clamp and the peak pool stayed float: the range holds and the peak test is exact
        assert got["heatmap"].min() >= 1e-4 - 1e-7 and got["heatmap"].max() <= 1 - 1e-4 + 1e-7
        assert torch.equal(got["pooled"], F.max_pool2d(got["heatmap"], 3, stride=1, padding=1))
    # measured (one-step checkpoint, 4 calibration frames, onnxruntime 1.32): max |int8 - float| heatmap 1.0e-3,
    # offset 1.6e-2, vertex 1.5e-2, size 1.5e-2; the bounds leave 5-10x of that
    assert worst["heatmap"] < 0.01, worst
    assert worst["offset"] < 0.08 and worst["vertex"] < 0.08 and worst["size"] < 0.08, worst

    # end to end through the Predictor (preprocessing, network, decoding): detections of every frame
    ims = [np.ascontiguousarray(cv2.imread(str(p))[..., ::-1]) for p in quantised.images]
    ref_pred = Predictor.from_checkpoint(quantised.ckpt, score_threshold=0.05)
    pred8 = Predictor.from_checkpoint(quantised.ckpt, runtime="onnxruntime", onnx=quantised.int8, score_threshold=0.05)
    for im in ims:  # batch 1: the export's batch
        (d8,), (d,) = pred8([im], [np.eye(3, 4)]), ref_pred([im], [np.eye(3, 4)])
        assert len(d8.score) > 0 and abs(len(d8.score) - len(d.score)) <= max(2, len(d.score) // 5)


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())["overall"]


def _assert_same(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert a == pytest.approx(b, abs=1e-6, nan_ok=True), path
    else:
        assert a == b, path


def test_eval_onnxruntime_float32_gives_the_torch_metrics_and_int8_is_scored(quantised, tmp_path):
    common = ("eval", "--checkpoint", quantised.ckpt, "--data", quantised.root, "--split", "all", "--quiet",
              "--score-threshold", 0.05)
    r = cli(*common, "--out", tmp_path / "torch")
    assert r.returncode == 0, r.stderr
    r = cli(*common, "--out", tmp_path / "ort", "--runtime", "onnxruntime", "--onnx", quantised.fp32)
    assert r.returncode == 0, r.stderr
    torch_m, ort_m = _metrics(tmp_path / "torch"), _metrics(tmp_path / "ort")
    assert torch_m["n_det"] > 0 and torch_m["n_gt"] > 0  # a comparison with detections in it
    _assert_same(ort_m, torch_m)
    settings = json.loads((tmp_path / "ort" / "metrics.json").read_text())["settings"]
    assert settings["runtime"] == "onnxruntime" and settings["onnx"] == str(quantised.fp32)

    r = cli(*common, "--out", tmp_path / "int8", "--runtime", "onnxruntime", "--onnx", quantised.int8)
    assert r.returncode == 0, r.stderr
    assert "AP3D@0.5" in r.stdout and set(_metrics(tmp_path / "int8")) == set(torch_m)

    r = cli(*common, "--out", tmp_path / "bad", "--onnx", quantised.fp32)  # --onnx without --runtime onnxruntime
    assert r.returncode == 2 and "--runtime onnxruntime" in r.stderr and "Traceback" not in r.stderr


def test_int8_export_errors_name_the_option(quantised, tmp_path):
    out = tmp_path / "m.onnx"
    r = cli("export", "--checkpoint", quantised.ckpt, "--out", out, "--int8")
    assert r.returncode == 2 and "--calib-data" in r.stderr and "Traceback" not in r.stderr and not out.exists()
    r = cli("export", "--checkpoint", quantised.ckpt, "--out", out, "--calib-data", quantised.calib)
    assert r.returncode == 2 and "--int8" in r.stderr and not out.exists()
    r = cli("export", "--checkpoint", quantised.ckpt, "--out", out, "--int8", "--calib-data", tmp_path / "nowhere")
    assert r.returncode == 2 and "--calib-data" in r.stderr and "Traceback" not in r.stderr and not out.exists()
    with pytest.raises(ValueError, match="--calib-frames"):
        calibration_inputs(quantised.calib, quantised.ckpt, (64, 64), frames=0)


def test_predict_runs_the_int8_model_on_a_video_and_threads_change_no_byte(quantised, tmp_path):
    """``predict --runtime onnxruntime --onnx model_int8.onnx`` on a video: the INT8 graph's detections, the same
    files with the stages overlapped (the default) and one after the other (--sequential)."""
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (480, 270))
    for i in range(5):
        writer.write(cv2.imread(str(quantised.images[i % len(quantised.images)])))
    writer.release()
    outs = []
    for flags in ((), ("--sequential",)):
        out = tmp_path / f"out{len(flags)}"
        r = cli("predict", "--checkpoint", quantised.ckpt, "--scene", quantised.scene, video, "--out", out,
                "--runtime", "onnxruntime", "--onnx", quantised.int8, "--score-threshold", 0, "--K", 5, "--quiet", *flags)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("predicted 5 frames (video), 25 detections")
        outs.append({str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()})
    assert outs[0].keys() == outs[1].keys() and [k for k in outs[0] if outs[0][k] != outs[1][k]] == []
    # the detections are the INT8 model's: its heads through the Predictor
    pred = Predictor.from_checkpoint(quantised.ckpt, runtime="onnxruntime", onnx=quantised.int8, K=5, score_threshold=0.0)
    image = np.ascontiguousarray(cv2.VideoCapture(str(video)).read()[1][..., ::-1])
    det = pred([image], [read_scene_camera(quantised.scene).P])[0]
    first = [json.loads(line) for line in outs[0]["detections.jsonl"].decode().splitlines()][:5]
    np.testing.assert_allclose([r["score"] for r in first], det.score, rtol=1e-6)


def read_scene_camera(scene):
    from centerloc3d.scene import load_scene

    return load_scene(scene).camera_model()
