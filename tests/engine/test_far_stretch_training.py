"""``data.far_stretch`` through training, the Predictor and the config: the same map everywhere, boxes back in the
original pixels."""
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from centerloc3d.scene import load_scene


def test_train_config_takes_and_refuses_far_stretch():
    from centerloc3d.config_schema import ConfigError
    from centerloc3d.engine.config import load_train_config

    configs = Path(__file__).parents[2] / "configs"
    assert load_train_config(configs / "demo.yaml").data.far_stretch is None  # off by default
    cfg = configs / "demo_real.yaml"
    assert load_train_config(cfg).data.far_stretch == (1.3, 0.35)  # make demo-real's
    assert load_train_config(cfg, {"data": {"far_stretch": [1.5, 0.085]}}).data.far_stretch == (1.5, 0.085)
    for bad, says in (([0.5, 0.1], "top >= 1"), ([1.5, 2.0], "<= 1"), ([1.5], "data.far_stretch")):
        with pytest.raises(ConfigError, match="data.far_stretch") as err:
            load_train_config(cfg, {"data": {"far_stretch": bad}})
        assert says in str(err.value)


def test_predictor_of_a_stretched_checkpoint_decodes_its_stretched_input_back_to_the_frame(one_step_checkpoint, tmp_path):
    """A checkpoint whose config has data.far_stretch: the Predictor reads it, feeds the network the stretched input,
    and its boxes are the decoding of that input with the stretched camera, mapped back to the frame's pixels (the
    same 3D boxes; 2D points through the inverse map); without the key the input and the detections differ."""
    from centerloc3d.data.dataset import normalize_image
    from centerloc3d.data.transforms import input_matrix, warp_image
    from centerloc3d.decode import decode
    from centerloc3d.engine.checkpoint import save_checkpoint
    from centerloc3d.engine.inference import Predictor

    scene, root, ckpt = one_step_checkpoint("stretch")
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    state["config"]["data"] = {**state["config"]["data"], "far_stretch": [2.0, 0.3]}
    stretched = tmp_path / "stretched.pt"
    save_checkpoint(stretched, state)
    P = load_scene(scene).camera_model().P
    image = cv2.imread(str(sorted((root / "JPEGImages").glob("*.jpg"))[0]))[..., ::-1].copy()

    pred = Predictor.from_checkpoint(stretched, K=30, score_threshold=0.0)
    plain = Predictor.from_checkpoint(ckpt, K=30, score_threshold=0.0)
    assert pred.far_stretch == (2.0, 0.3) and plain.far_stretch is None
    det = pred([image], [P])[0]

    A = input_matrix((image.shape[1], image.shape[0]), pred.input_size, pred.resize, pred.crop, (2.0, 0.3))
    x = normalize_image(warp_image(image, A, pred.input_size))[None]
    with torch.no_grad():
        out = pred.runner(x)
    ref = decode(out, torch.from_numpy(A @ P)[None], torch.from_numpy(A)[None], K=30, score_threshold=0.0,
                 one_class_per_peak=pred.one_class_per_peak)[0]
    assert len(det) == len(ref) == 30
    np.testing.assert_allclose(det.box3d, ref.box3d, atol=1e-9)
    np.testing.assert_allclose(det.centroid2d, ref.centroid2d, atol=1e-9)
    np.testing.assert_allclose(det.vertex2d, ref.vertex2d, atol=1e-9)
    # the boxes' 3D centres project onto the returned 2D centroids in the frame (original pixels, not input pixels)
    from centerloc3d.geometry import project_points

    np.testing.assert_allclose(project_points(P, det.center3d), det.centroid2d, atol=1e-6)
    other = plain([image], [P])[0]
    assert not np.allclose(other.box3d, det.box3d)


def test_training_with_far_stretch_runs_and_records_it(small_dataset, train_config_text, tmp_path):
    """One step of training with the stretch: the run's checkpoint carries it, so evaluation and prediction use it."""
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.inference import Predictor
    from centerloc3d.engine.train import train

    _, root = small_dataset("stretch_train", 3, tilt=0.30, along=60, traffic="{vehicles: [4, 8]}")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(train_config_text(root, epochs=1, frozen=0, steps=1))
    train(load_train_config(cfg, {"data": {"far_stretch": [1.5, 0.2]}}), tmp_path / "run", progress=False)
    state = torch.load(tmp_path / "run" / "best.pt", map_location="cpu", weights_only=True)
    assert list(state["config"]["data"]["far_stretch"]) == [1.5, 0.2]
    assert Predictor.from_checkpoint(tmp_path / "run" / "best.pt").far_stretch == (1.5, 0.2)
