"""Training and predicting with ``model.vertex_origin: cell`` (the head: tests/model/test_vertex_origin.py)."""
import numpy as np
import pytest

from centerloc3d.engine.config import ConfigError, load_train_config


def test_a_config_with_a_bad_origin_names_the_file_and_the_key(make_config):
    path = make_config(epochs=1)
    with pytest.raises(ConfigError, match=r"cfg\.yaml.*model\.vertex_origin.*'pixel'"):
        load_train_config(path, {"model": {"vertex_origin": "pixel"}})
    assert load_train_config(path, {"model": {"vertex_origin": "cell"}}).model["vertex_origin"] == "cell"


def test_a_cell_origin_checkpoint_predicts_with_its_own_head(make_config, tmp_path):
    """Trained with ``vertex_origin: cell``, the checkpoint carries the setting: its Predictor rebuilds the cell head
    and decodes finite vertices, and its ONNX export gives the torch vertex map (cell positions included)."""
    from centerloc3d.engine.inference import Predictor
    from centerloc3d.engine.train import train

    run = tmp_path / "run"
    train(load_train_config(make_config(epochs=1), {"model": {"vertex_origin": "cell"}}), run, progress=False)
    predictor = Predictor.from_checkpoint(run / "best.pt", score_threshold=0.0)
    assert predictor.model.heads.vertex_origin == "cell"
    image = np.full((270, 480, 3), 90, np.uint8)
    P = np.array([[1000.0, 240.0, 0.0, 0.0], [0.0, 135.0, -1000.0, 10000.0], [0.0, 1.0, 0.0, 0.0]])
    det = predictor([image], [P])[0]
    assert len(det) > 0 and np.isfinite(det.vertex2d).all()
    # the ONNX export adds the same cell positions (traced at the export's input size), at batch 1 and 2
    pytest.importorskip("onnxruntime")
    import torch

    from centerloc3d.engine.inference import load_model
    from centerloc3d.engine.onnx_export import OnnxRuntimeRunner, export_checkpoint

    out = export_checkpoint(run / "best.pt", tmp_path / "cell.onnx", dynamic_batch=True)
    model, cfg = load_model(run / "best.pt")
    w, h = cfg["data"]["input_size"]
    for n in (1, 2):
        x = torch.randn(n, 3, h, w, generator=torch.Generator().manual_seed(n))
        with torch.no_grad():
            ref = model(x)["vertex"]
        np.testing.assert_allclose(OnnxRuntimeRunner(out)(x)["vertex"].numpy(), ref.numpy(), atol=1e-4, rtol=0)
