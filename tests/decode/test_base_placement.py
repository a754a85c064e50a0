"""The optional base head: its target (the image of the bottom face's centre), the 'base' placement of decode,
its loss term, its config check and its ONNX output."""
import numpy as np
import pytest
import torch

from centerloc3d.data.targets import STRIDE
from centerloc3d.decode import decode
from centerloc3d.geometry import CameraModel, bottom_center_2d, box_vertices, project_points

IN_W, IN_H = 640, 320
SRC = (1920, 1080)
CAMERA = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, SRC)  # scene A: a 10.1 m mast
A = np.diag([IN_W / SRC[0], IN_H / SRC[1], 1.0])
P_IN = A @ CAMERA.P
BOXES = [((5.0, 45.0), (4.2, 1.8, 1.5)), ((20.0, 100.0), (3.6, 1.7, 1.3)), ((8.0, 70.0), (9.0, 2.5, 3.2))]


def _projected(centre_xy, dims):
    l, w, h = dims
    v = box_vertices((*centre_xy, h / 2), dims, 0.0)
    return project_points(P_IN, v), project_points(P_IN, np.array([[*centre_xy, h / 2]]))[0], \
        project_points(P_IN, np.array([[*centre_xy, 0.0]]))[0]


def test_bottom_center_2d_is_the_image_of_the_bottom_face_centre():
    for xy, dims in BOXES:
        uv, _, foot = _projected(xy, dims)
        np.testing.assert_allclose(bottom_center_2d(uv[None])[0], foot, atol=1e-9)
        # not the mean of the projected bottom corners (perspective): the test would not tell them apart otherwise
        assert np.abs(uv[:4].mean(0) - foot).max() > 1e-4
    # seen edge-on (all four corners on one image line): the corners' mean, no division by zero
    edge_on = np.zeros((1, 8, 2))
    edge_on[0, :4] = [(0.0, 5.0), (4.0, 5.0), (3.0, 5.0), (1.0, 5.0)]
    np.testing.assert_allclose(bottom_center_2d(edge_on), [(2.0, 5.0)])
    assert bottom_center_2d(np.zeros((0, 8, 2))).shape == (0, 2)


def _outputs(boxes, height_error=0.0, with_base=True):
    """Exact head maps of ``boxes`` (peaks at their centroid cells); the size head's h off by ``height_error`` m."""
    h, w = IN_H // STRIDE, IN_W // STRIDE
    out = {"heatmap": torch.full((1, 3, h, w), 0.01), "offset": torch.zeros(1, 2, h, w),
           "vertex": torch.zeros(1, 16, h, w), "size": torch.ones(1, 3, h, w)}
    if with_base:
        out["base"] = torch.zeros(1, 2, h, w)
    for k, (xy, dims) in enumerate(boxes):
        uv, centroid, foot = _projected(xy, dims)
        x, y = (int(v) for v in np.floor(centroid / STRIDE))
        out["heatmap"][0, 0, y, x] = 0.9 - 0.1 * k
        out["offset"][0, :, y, x] = torch.tensor(centroid / STRIDE - (x, y))
        out["vertex"][0, :, y, x] = torch.tensor((uv / (IN_W, IN_H)).reshape(-1))
        out["size"][0, :, y, x] = torch.tensor([dims[0], dims[1], dims[2] + height_error])
        if with_base:
            out["base"][0, :, y, x] = torch.tensor((foot - centroid) / STRIDE)
    return out


def _decode(out, **kw):
    return decode(out, torch.tensor(P_IN)[None], torch.tensor(A)[None], K=10, score_threshold=0.5, **kw)[0]


def test_base_placement_recovers_the_boxes_and_ignores_a_height_error():
    exact = _decode(_outputs(BOXES), placement="base")
    truth = np.array([(*xy, d[2] / 2) for xy, d in BOXES])
    np.testing.assert_allclose(exact.center3d, truth, atol=1e-6)
    np.testing.assert_allclose(_decode(_outputs(BOXES)).center3d, truth, atol=1e-6)  # the paper's, on exact heads
    dh = 0.3
    base = _decode(_outputs(BOXES, dh), placement="base")
    paper = _decode(_outputs(BOXES, dh))
    np.testing.assert_allclose(base.center3d[:, :2], truth[:, :2], atol=1e-6)  # the foot stays on the road
    np.testing.assert_allclose(base.center3d[:, 2], truth[:, 2] + dh / 2, atol=1e-9)
    # the paper's decoding slides the box along its ray toward the camera by (dh / 2) r / (H - h / 2) exactly
    # (r: the true centre's ground distance from the camera's foot; similar triangles of the ray)
    cam = CAMERA.center
    for (xy, dims), got in zip(BOXES, paper.center3d):
        r = np.hypot(xy[0] - cam[0], xy[1] - cam[1])
        toward = r - np.hypot(got[0] - cam[0], got[1] - cam[1])
        assert toward == pytest.approx((dh / 2) * r / (cam[2] - dims[2] / 2), rel=1e-6)
    # centroid2d is the projection of the returned centre (original pixels), as for the paper's decoding
    np.testing.assert_allclose(base.centroid2d, CAMERA.project(base.center3d), atol=1e-6)


def test_placement_errors_name_the_option():
    with pytest.raises(ValueError, match="base head"):
        _decode(_outputs(BOXES, with_base=False), placement="base")
    with pytest.raises(ValueError, match="placement"):
        _decode(_outputs(BOXES), placement="bottom")


def test_loss_has_a_base_term_equal_to_its_l1():
    from centerloc3d.losses import CenterLoc3DLoss

    from tests.losses.test_criterion import make_batch, make_outputs  # noqa: E402

    t, perfect = make_batch()
    b, k = t["ind"].shape
    t["base"] = torch.randn(b, k, 2, generator=torch.Generator().manual_seed(1))
    out = make_outputs(perfect)
    out["base"] = torch.zeros(b, 2, *out["offset"].shape[-2:], requires_grad=True)
    crit = CenterLoc3DLoss()
    total, log = crit(out, t)
    mask = t["mask"] > 0
    expect = t["base"][mask].abs().sum() / mask.sum()  # L1 summed over (u, v), averaged over the objects
    assert float(log["base"]) == pytest.approx(float(expect), rel=1e-6)
    without = {name: v for name, v in out.items() if name != "base"}
    total0, log0 = crit(without, t)
    assert "base" not in log0
    assert float(total.detach()) - float(total0.detach()) == pytest.approx(float(expect), abs=2e-4)  # weight 1 by default (float32 sums)
    total.backward()
    assert out["base"].grad is not None and out["base"].grad.abs().sum() > 0
    assert float(CenterLoc3DLoss(weights={"base": 0.5})(out, t)[1]["base"]) == pytest.approx(float(expect), rel=1e-6)


def test_config_refuses_base_placement_without_the_head(tmp_path):
    from centerloc3d.config_schema import ConfigError
    from centerloc3d.engine.config import load_train_config

    cfg = tmp_path / "c.yaml"
    cfg.write_text("data: {train: [{root: r}], val: [{root: v}]}\nmodel: {backbone: resnet18}\neval: {placement: base}\n")
    with pytest.raises(ConfigError, match="eval.placement"):
        load_train_config(cfg)
    ok = load_train_config(cfg, {"model": {"base_head": True}})
    assert ok.eval.placement == "base" and ok.model["base_head"] is True
    with pytest.raises(ConfigError, match="placement"):
        load_train_config(cfg, {"eval": {"placement": "bottom"}})


def test_network_base_head_and_its_onnx_output(tmp_path):
    from centerloc3d.engine.onnx_export import OnnxRuntimeRunner, export_model
    from centerloc3d.model import CenterLoc3D

    torch.manual_seed(0)
    with pytest.raises(ValueError, match="base_head"):
        CenterLoc3D(backbone="resnet18", base_head=1)
    model = CenterLoc3D(backbone="resnet18", fpn_channels=32, fused_channels=16, head_channels=16,
                        upsample="bilinear", base_head=True).eval()
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        out = model(x)
    assert out["base"].shape == (1, 2, 16, 24)
    runner = OnnxRuntimeRunner(export_model(model, tmp_path / "m.onnx", (96, 64)))
    got = runner(x)
    assert list(got) == ["heatmap", "offset", "vertex", "size", "pooled", "base"]
    np.testing.assert_allclose(got["base"].numpy(), out["base"].numpy(), atol=1e-4)
