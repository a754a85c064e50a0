"""Fixtures for generator tests: a small, fast scene (scene A's view at a quarter of the resolution)."""
from pathlib import Path

import pytest


@pytest.fixture
def small_scene(tmp_path, small_scene_yaml) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(small_scene_yaml("small", traffic="{vehicles: [5, 8], congestion: [0.0, 0.5]}"))
    return path
