"""A small generated dataset (the real generator, 480x270) shared by the data tests."""
import pytest



@pytest.fixture(scope="session")
def tiny_dataset(small_dataset):
    """Root of a 6-frame synthetic SVLD-3D dataset (yawed vehicles included)."""
    return small_dataset("tiny", 6, seed=5, traffic="{vehicles: [6, 10], yaw_std: 0.03}")[1]
