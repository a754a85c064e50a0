"""A handful of generated frames for the engine tests (the tiny training config: tests/conftest.py)."""
from pathlib import Path

import pytest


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
