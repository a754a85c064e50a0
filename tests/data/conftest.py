"""A small generated dataset (the real generator, 480x270) shared by the data tests."""
import pytest



@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, small_scene_yaml):
    """Root of a 6-frame synthetic SVLD-3D dataset (yawed vehicles included)."""
    from simgen.dataset import generate

    tmp = tmp_path_factory.mktemp("tiny")
    scene = tmp / "tiny.yaml"
    scene.write_text(small_scene_yaml("tiny", traffic="{vehicles: [6, 10], yaw_std: 0.03}"))
    root = tmp / "data"
    generate(scene, 6, root, seed=5, progress=False)
    return root
