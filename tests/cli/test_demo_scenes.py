"""scripts/demo.py's scene files: each camera calibrated by VWL from its own lane lines, the training frames'
traffic replaced (--train-traffic) while the held-out frames keep the scenes' own."""
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("train_traffic", [{"vehicles": [8, 16]}, {}], ids=["richer", "scenes-own"])
def test_training_and_held_out_scenes_share_the_calibrated_camera_and_differ_only_in_traffic(tmp_path, monkeypatch,
                                                                                           train_traffic, script):
    demo = script("demo")
    monkeypatch.setattr(demo, "OUT", tmp_path)
    held_out, training = demo.calibrate_scenes(None, train_traffic)
    assert set(held_out) == set(training) == set(demo.SCENES)
    for name in demo.SCENES:
        source = load_scene(ROOT / "scenes" / f"{name}.yaml")
        test, train = load_scene(held_out[name]), load_scene(training[name])
        assert held_out[name] == tmp_path / "scenes" / f"{name}.yaml"
        assert (training[name] == held_out[name]) == (not train_traffic)
        # one camera, read from the VWL calibration file, equal to the scene's true camera (exact marks)
        true, a, b = source.camera_model(), test.camera_model(), train.camera_model()
        np.testing.assert_allclose(a.P, b.P, rtol=0, atol=0)
        np.testing.assert_allclose(a.P / a.P[2, 3], true.P / true.P[2, 3], rtol=1e-6, atol=1e-6)
        assert test.traffic == source.traffic
        expected = tuple(train_traffic.get("vehicles", (source.traffic.vehicles.low, source.traffic.vehicles.high)))
        assert (train.traffic.vehicles.low, train.traffic.vehicles.high) == expected
        assert train.traffic.mix == source.traffic.mix and train.region == source.region
