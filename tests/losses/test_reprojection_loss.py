"""Reprojection loss: zero on the true box of a real camera, gradients, the official (detached) behaviour."""
import numpy as np
import pytest
import torch

from centerloc3d.geometry import CameraModel, box_vertices, project_points
from centerloc3d.losses import reprojection_loss

CENTERS = np.array([[5.0, 60.0, 0.75], [-2.0, 110.0, 1.4], [9.0, 90.0, 1.2]])
DIMS = np.array([[4.5, 1.8, 1.5], [11.0, 2.6, 2.8], [4.0, 1.7, 2.4]])


@pytest.fixture
def scene():
    """Scene A's camera and three true boxes (right, left, right) as float64 tensors."""
    P = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080)).P
    persp = np.where(CENTERS[:, 0] >= 0, 1.0, -1.0)
    verts2d = project_points(P, box_vertices(CENTERS, DIMS, 0.0, np.where(persp > 0, "right", "left")))
    n = len(CENTERS)
    return dict(vertex=torch.tensor(verts2d), dims=torch.tensor(DIMS), base=torch.tensor(verts2d[:, 1]),
                persp=torch.tensor(persp), P=torch.tensor(P).expand(n, 3, 4).clone())


def test_zero_on_true_box(scene):
    loss = reprojection_loss(scene["vertex"], scene["dims"], scene["base"], scene["persp"], scene["P"])
    assert loss.shape == (3,)
    assert loss.max().item() < 1e-7


def test_wrong_dimensions_give_positive_loss(scene):
    loss = reprojection_loss(scene["vertex"], scene["dims"] * 1.2, scene["base"], scene["persp"], scene["P"])
    assert (loss > 1.0).all()


def test_float32_inputs(scene):
    args = [scene[k].float() for k in ("vertex", "dims", "base", "persp", "P")]
    assert reprojection_loss(*args).max().item() < 0.05


def test_gradcheck_vertex_and_dims(scene):
    vertex = (scene["vertex"] + torch.linspace(-3, 3, 48, dtype=torch.float64).reshape(3, 8, 2)).requires_grad_(True)
    dims = (scene["dims"] * 1.1).requires_grad_(True)
    fn = lambda v, d: reprojection_loss(v, d, scene["base"], scene["persp"], scene["P"])  # noqa: E731
    assert torch.autograd.gradcheck(fn, (vertex, dims))


def test_gradient_reaches_dims_unless_detached(scene):
    vertex = scene["vertex"].clone().requires_grad_(True)
    dims = (scene["dims"] * 0.9).requires_grad_(True)
    reprojection_loss(vertex, dims, scene["base"], scene["persp"], scene["P"]).sum().backward()
    assert dims.grad is not None and (dims.grad.abs().sum(-1) > 0).all()

    vertex = scene["vertex"].clone().requires_grad_(True)
    dims = (scene["dims"] * 0.9).requires_grad_(True)
    loss = reprojection_loss(vertex, dims, scene["base"], scene["persp"], scene["P"], detach_target=True)
    loss.sum().backward()
    assert dims.grad is None or dims.grad.abs().sum() == 0
    assert vertex.grad.abs().sum() > 0


def test_bad_shapes_raise(scene):
    with pytest.raises(ValueError, match="vertex_pred"):
        reprojection_loss(scene["vertex"].reshape(3, 16), scene["dims"], scene["base"], scene["persp"], scene["P"])
