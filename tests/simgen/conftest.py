"""Fixtures for generator tests: a small, fast scene (scene A's view at a quarter of the resolution)."""
from pathlib import Path

import pytest

SMALL_SCENE = """name: small
description: scene A at 480x270 for fast tests
camera: {focal: 719.5325, tilt: 0.17874, pan: 0.26604, height: 10.11908, image_size: [480, 270]}
region: {along: 80, across: 25}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: 0.5}
    - {lanes: 2, direction: away, offset: 10.0}
traffic: {vehicles: [5, 8], congestion: [0.0, 0.5]}
"""


@pytest.fixture
def small_scene(tmp_path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL_SCENE)
    return path
