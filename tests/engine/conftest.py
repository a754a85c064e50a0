"""A handful of generated frames and a tiny training config for the engine tests."""
from pathlib import Path

import pytest

SCENE = """name: eng
camera: {focal: 719.5325, tilt: 0.17874, pan: 0.26604, height: 10.11908, image_size: [480, 270]}
region: {along: 60, across: 25}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: 0.5}
    - {lanes: 2, direction: away, offset: 10.0}
traffic: {vehicles: [4, 6]}
"""

CONFIG = """seed: 3
data:
  train: [{{root: {root}}}]
  input_size: [128, 96]
  resize: resize
  max_objects: 16
  workers: 0
model: {{backbone: resnet18}}
schedule: {{epochs: {epochs}, frozen_epochs: 1, batch_size_frozen: 2, batch_size: 2, steps_per_epoch: 2, lr: {lr}, max_nonfinite_steps: 2}}
log: {{tensorboard: {tb}, images: 1}}
"""


@pytest.fixture(scope="session")
def engine_data(tmp_path_factory) -> Path:
    from simgen.dataset import generate

    tmp = tmp_path_factory.mktemp("engine")
    scene = tmp / "eng.yaml"
    scene.write_text(SCENE)
    generate(scene, 6, tmp / "data", seed=0, progress=False)
    return tmp / "data"


@pytest.fixture
def make_config(tmp_path, engine_data):
    def make(epochs=2, lr=1e-3, tb="false", name="cfg.yaml"):
        path = tmp_path / name
        path.write_text(CONFIG.format(root=engine_data, epochs=epochs, lr=lr, tb=tb))
        return path

    return make
