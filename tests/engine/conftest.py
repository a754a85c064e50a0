"""A handful of generated frames and a tiny training config for the engine tests."""
from pathlib import Path

import pytest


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
def engine_data(tmp_path_factory, small_scene_yaml) -> Path:
    from simgen.dataset import generate

    tmp = tmp_path_factory.mktemp("engine")
    scene = tmp / "eng.yaml"
    scene.write_text(small_scene_yaml("eng", along=60, traffic="{vehicles: [4, 6]}"))
    generate(scene, 6, tmp / "data", seed=0, progress=False)
    return tmp / "data"


@pytest.fixture
def make_config(tmp_path, engine_data):
    def make(epochs=2, lr=1e-3, tb="false", name="cfg.yaml"):
        path = tmp_path / name
        path.write_text(CONFIG.format(root=engine_data, epochs=epochs, lr=lr, tb=tb))
        return path

    return make
