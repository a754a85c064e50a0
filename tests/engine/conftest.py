"""A handful of generated frames for the engine tests (the tiny training config: tests/conftest.py)."""
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def one_step_checkpoint(tmp_path_factory, small_dataset, train_config_text):
    """``make(name) -> (scene yaml, dataset root, best.pt)``: 4 frames of the small test scene tilted to 0.30 rad
    (the horizon above the image: every pixel back-projects in front of the camera) and a checkpoint trained
    one step on them."""
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.train import train

    def make(name: str):
        tmp = tmp_path_factory.mktemp(name)
        scene, root = small_dataset(name, 4, tilt=0.30, along=60, traffic="{vehicles: [4, 8]}")
        cfg = tmp / "cfg.yaml"
        cfg.write_text(train_config_text(root, epochs=1, frozen=0, steps=1))
        run = tmp / "run"
        train(load_train_config(cfg), run, progress=False)
        (run / "last.pt").unlink()  # the same weights as best.pt after one epoch; spare the disk
        return scene, root, run / "best.pt"

    return make


@pytest.fixture(scope="session")
def engine_data(small_dataset) -> Path:
    return small_dataset("eng", 6, along=60, traffic="{vehicles: [4, 6]}")[1]


@pytest.fixture
def make_config(tmp_path, engine_data, train_config_text):
    def make(epochs=2, lr=1e-3, tb="false", name="cfg.yaml", schedule=""):
        path = tmp_path / name
        path.write_text(train_config_text(engine_data, epochs=epochs, lr=lr, tb=tb, schedule=schedule))
        return path

    return make
