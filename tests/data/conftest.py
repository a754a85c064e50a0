"""A small generated dataset (the real generator, 480x270) shared by the data tests."""
import pytest

SCENE = """name: tiny
camera: {focal: 719.5325, tilt: 0.17874, pan: 0.26604, height: 10.11908, image_size: [480, 270]}
region: {along: 80, across: 25}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: 0.5}
    - {lanes: 2, direction: away, offset: 10.0}
traffic: {vehicles: [6, 10], yaw_std: 0.03}
"""


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Root of a 6-frame synthetic SVLD-3D dataset (yawed vehicles included)."""
    from simgen.dataset import generate

    tmp = tmp_path_factory.mktemp("tiny")
    scene = tmp / "tiny.yaml"
    scene.write_text(SCENE)
    root = tmp / "data"
    generate(scene, 6, root, seed=5, progress=False)
    return root
