"""``centerloc3d export`` (ONNX) and ``predict --runtime onnxruntime``: parity with torch on generated frames, the cache, errors."""
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from centerloc3d.data.dataset import normalize_image  # noqa: E402
from centerloc3d.data.transforms import to_input_size  # noqa: E402
from centerloc3d.engine.inference import Predictor, _bare_sample, load_model  # noqa: E402
from centerloc3d.engine.onnx_export import OnnxRuntimeRunner, cache_path, export_checkpoint  # noqa: E402
from centerloc3d.io.files import file_digest  # noqa: E402

EXE = Path(sys.executable).with_name("centerloc3d")


@pytest.fixture(scope="module")
def trained(one_step_checkpoint, tmp_path_factory):
    """A scene, 4 generated frames and a checkpoint trained one step on them (as tests/engine/test_predict.py)."""
    scene, root, ckpt = one_step_checkpoint("onnxscene")
    return SimpleNamespace(scene=scene, root=root, ckpt=ckpt, tmp=tmp_path_factory.mktemp("onnx"),
                           images=sorted((root / "JPEGImages").glob("*.jpg")))


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=300)


def _inputs(trained, n):
    """Normalised network inputs of the first ``n`` generated frames, with the checkpoint's data settings."""
    import cv2

    pred = Predictor.from_checkpoint(trained.ckpt)
    ims = [np.ascontiguousarray(cv2.imread(str(p))[..., ::-1]) for p in trained.images[:n]]
    samples = [to_input_size(_bare_sample(im, np.eye(3, 4)), pred.input_size, pred.resize, pred.crop) for im in ims]
    return torch.stack([normalize_image(s.image) for s in samples])


def test_exported_heads_match_torch_dynamic_batch_1_and_3(trained, tmp_path):
    out = tmp_path / "model.onnx"
    r = cli("export", "--checkpoint", trained.ckpt, "--format", "onnx", "--out", out, "--dynamic-batch")
    assert r.returncode == 0, r.stderr
    model, _ = load_model(trained.ckpt)
    runner = OnnxRuntimeRunner(out)
    assert runner.batch is None and runner.metadata["centerloc3d.checkpoint_sha256"] == file_digest(trained.ckpt)
    for n in (1, 3):
        x = _inputs(trained, n)
        with torch.no_grad():
            ref = model(x)
        got = runner(x)
        assert set(got) == {"heatmap", "offset", "vertex", "size", "pooled"}
        for key, value in ref.items():
            assert got[key].shape == value.shape
            np.testing.assert_allclose(got[key].numpy(), value.numpy(), atol=1e-4, rtol=0, err_msg=key)
        # the in-graph peak pool is the 3x3 max-pool of the graph's own heatmap (exact: the peak test is pooled == heatmap)
        assert torch.equal(got["pooled"], F.max_pool2d(got["heatmap"], 3, stride=1, padding=1))
        assert got["heatmap"].min() >= 1e-4 - 1e-7 and got["heatmap"].max() <= 1 - 1e-4 + 1e-7  # sigmoid + clamp inside


def _records(out: Path) -> dict:
    by_frame = {}
    for line in (out / "detections.jsonl").read_text().splitlines():
        rec = json.loads(line)
        by_frame.setdefault(rec["frame"], []).append(rec)
    return by_frame


def test_predict_onnxruntime_gives_the_torch_detections(trained, tmp_path):
    model = tmp_path / "model.onnx"
    assert cli("export", "--checkpoint", trained.ckpt, "--out", model, "--dynamic-batch").returncode == 0
    folder = trained.root / "JPEGImages"
    common = ("--checkpoint", trained.ckpt, "--calib", trained.root / "Calib" / "onnxscene.xml",
              "--score-threshold", 0, "--K", 8, "--batch", 3, "--quiet", "--no-video")
    r_t = cli("predict", folder, *common, "--out", tmp_path / "torch", "--runtime", "torch", "--device", "cpu")
    r_o = cli("predict", folder, *common, "--out", tmp_path / "ort", "--runtime", "onnxruntime", "--onnx", model)
    # without --onnx: the checkpoint exported on the fly (dynamic batch for --batch 3) into a cache file beside it
    ckpt = tmp_path / "ckpt" / "best.pt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(trained.ckpt.read_bytes())
    r_c = cli("predict", folder, *common[2:], "--checkpoint", ckpt, "--out", tmp_path / "cached", "--runtime", "onnxruntime")
    assert r_t.returncode == 0, r_t.stderr
    assert r_o.returncode == 0, r_o.stderr
    assert r_c.returncode == 0, r_c.stderr
    assert [f.name for f in ckpt.parent.glob("*.onnx")] == [cache_path(ckpt, (128, 96), True).name]
    t, o = _records(tmp_path / "torch"), _records(tmp_path / "ort")
    assert _records(tmp_path / "cached") == o
    assert sorted(t) == sorted(o) and len(t) == 4
    for frame in t:
        assert len(t[frame]) == len(o[frame]) == 8
        assert [r["type"] for r in t[frame]] == [r["type"] for r in o[frame]]
        np.testing.assert_allclose([r["score"] for r in o[frame]], [r["score"] for r in t[frame]], atol=1e-4, rtol=0)
        np.testing.assert_allclose([r["box3d"] for r in o[frame]], [r["box3d"] for r in t[frame]], atol=1e-3, rtol=0)
        np.testing.assert_allclose([r["vertex2d"] for r in o[frame]], [r["vertex2d"] for r in t[frame]], atol=1e-2, rtol=0)


def test_cache_is_reused_and_rebuilt_when_the_checkpoint_changes(trained, tmp_path):
    ckpt = tmp_path / "best.pt"
    ckpt.write_bytes(trained.ckpt.read_bytes())
    p1 = Predictor.from_checkpoint(ckpt, runtime="onnxruntime")
    cached = cache_path(ckpt, p1.input_size, False)
    assert cached.is_file() and cached.parent == ckpt.parent and p1.runner.path == cached
    stamp = cached.stat().st_mtime_ns
    os.utime(cached, ns=(stamp - 10**9, stamp - 10**9))  # any rewrite would move the time forward
    p2 = Predictor.from_checkpoint(ckpt, runtime="onnxruntime")
    assert p2.runner.path == cached and cached.stat().st_mtime_ns == stamp - 10**9
    assert cache_path(ckpt, p1.input_size, True) != cached  # batch mode is part of the key

    # change the checkpoint's weights: a new cache file, which runs the new weights
    state = torch.load(ckpt, weights_only=True)
    key = "heads.size.out.bias"  # the last layer of the size head: every size grows by 1 m
    state["model"][key] = state["model"][key] + 1.0
    torch.save(state, ckpt)
    p3 = Predictor.from_checkpoint(ckpt, runtime="onnxruntime")
    assert p3.runner.path != cached and p3.runner.path.is_file()
    assert p3.runner.metadata["centerloc3d.checkpoint_sha256"] == file_digest(ckpt)
    x = _inputs(trained, 1)
    diff = p3.runner(x)["size"] - p1.runner(x)["size"]
    np.testing.assert_allclose(diff.numpy(), 1.0, atol=1e-4)
    # an explicit --onnx of the old checkpoint is refused
    with pytest.raises(ValueError, match="--onnx"):
        Predictor.from_checkpoint(ckpt, runtime="onnxruntime", onnx=cached)


def test_errors_name_the_option(trained, tmp_path):
    image = trained.images[0]
    base = ("predict", image, "--checkpoint", trained.ckpt, "--scene", trained.scene, "--out", tmp_path / "o")
    r = cli(*base, "--runtime", "tensorrt")
    assert r.returncode == 2 and "--runtime" in r.stderr and "tensorrt" in r.stderr
    r = cli(*base, "--runtime", "onnxruntime", "--onnx", tmp_path / "missing.onnx")
    assert r.returncode == 2 and "--onnx" in r.stderr and "missing.onnx" in r.stderr and "Traceback" not in r.stderr
    r = cli("export", "--checkpoint", trained.ckpt, "--out", tmp_path / "m.onnx", "--input-size", 100, 96)
    assert r.returncode == 2 and "--input-size" in r.stderr and "32" in r.stderr and not (tmp_path / "m.onnx").exists()
    # a batch-1 export given batches of 3
    fixed = export_checkpoint(trained.ckpt, tmp_path / "b1.onnx")
    r = cli("predict", trained.root / "JPEGImages", "--checkpoint", trained.ckpt, "--scene", trained.scene, "--out",
            tmp_path / "o2", "--runtime", "onnxruntime", "--onnx", fixed, "--batch", 3, "--quiet", "--no-video")
    assert r.returncode == 2 and "--dynamic-batch" in r.stderr and "Traceback" not in r.stderr
    with pytest.raises(ValueError, match="--runtime"):
        Predictor.from_checkpoint(trained.ckpt, runtime="openvino")


def test_cached_export_builds_the_network_only_when_the_cache_is_missing(trained, tmp_path):
    from centerloc3d.engine.checkpoint import load_checkpoint
    from centerloc3d.engine.inference import model_from_state, training_state
    from centerloc3d.engine.onnx_export import cached_export

    ckpt = tmp_path / "best.pt"
    ckpt.write_bytes(trained.ckpt.read_bytes())
    state = training_state(ckpt)  # memory-mapped: the same tensors as a full read
    full = load_checkpoint(ckpt)
    assert state["model"].keys() == full["model"].keys()
    assert all(torch.equal(state["model"][k], full["model"][k]) for k in full["model"])
    built = []

    def make_model():
        built.append(1)
        return model_from_state(state)

    size = tuple(full["config"]["data"]["input_size"])
    first = cached_export(ckpt, make_model, size, False)
    again = cached_export(ckpt, make_model, size, False)
    assert first == again == cache_path(ckpt, size, False) and first.is_file() and len(built) == 1
