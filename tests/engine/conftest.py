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
schedule: {{epochs: {epochs}, frozen_epochs: {frozen}, batch_size_frozen: 2, batch_size: 2, steps_per_epoch: {steps}, lr: {lr}, max_nonfinite_steps: 2{schedule}}}
log: {{tensorboard: {tb}, images: 1}}
"""


def tiny_train_config(root, epochs=2, lr=1e-3, tb="false", frozen=1, steps=2, schedule="") -> str:
    """YAML of a ResNet-18 run at 128x96 over ``root`` (a few seconds an epoch); ``schedule``: more
    ``schedule`` keys, e.g. ``", lr_schedule: cosine"``."""
    return CONFIG.format(root=root, epochs=epochs, lr=lr, tb=tb, frozen=frozen, steps=steps, schedule=schedule)


@pytest.fixture(scope="session")
def train_config_text():
    return tiny_train_config


@pytest.fixture(scope="session")
def engine_data(small_dataset) -> Path:
    return small_dataset("eng", 6, along=60, traffic="{vehicles: [4, 6]}")[1]


@pytest.fixture
def make_config(tmp_path, engine_data):
    def make(epochs=2, lr=1e-3, tb="false", name="cfg.yaml", schedule=""):
        path = tmp_path / name
        path.write_text(tiny_train_config(engine_data, epochs=epochs, lr=lr, tb=tb, schedule=schedule))
        return path

    return make
