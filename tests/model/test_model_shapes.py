"""Output shapes, value ranges and input checks of CenterLoc3D (one forward per configuration)."""
import pytest
import torch

from centerloc3d.model import CenterLoc3D
from centerloc3d.model.heads import HEATMAP_PRIOR_BIAS


def _check_outputs(out, batch, num_classes, h, w):
    assert set(out) == {"heatmap", "offset", "vertex", "size"}
    assert out["heatmap"].shape == (batch, num_classes, h, w)
    assert out["offset"].shape == (batch, 2, h, w)
    assert out["vertex"].shape == (batch, 16, h, w)
    assert out["size"].shape == (batch, 3, h, w)
    for v in out.values():
        assert v.dtype == torch.float32 and torch.isfinite(v).all()
    hm = out["heatmap"]
    assert hm.min() >= 1e-4 and hm.max() <= 1 - 1e-4


def test_resnet18_128_shapes_and_ranges():
    torch.manual_seed(0)
    model = CenterLoc3D(backbone="resnet18").eval()
    with torch.no_grad():
        out = model(torch.randn(1, 3, 128, 128))
    _check_outputs(out, 1, 3, 32, 32)
    # the -2.19 prior bias puts the initial heatmap near 0.1
    assert 0.02 < out["heatmap"].mean() < 0.3


def test_resnet50_256_shapes_and_ranges():
    torch.manual_seed(0)
    model = CenterLoc3D(backbone="resnet50", num_classes=2).eval()
    assert model.backbone.out_channels == (512, 1024, 2048)
    with torch.no_grad():
        out = model(torch.randn(1, 3, 256, 256))
    _check_outputs(out, 1, 2, 64, 64)


@pytest.mark.parametrize("upsample", ["deconv", "bilinear"])
def test_non_square_input_with_odd_stride32_size(upsample):
    # 96 / 32 = 3 (odd): P6, P7 are ceil-sized; the fused map must still be exactly H/4 x W/4
    model = CenterLoc3D(backbone="resnet18", upsample=upsample).eval()
    with torch.no_grad():
        out = model(torch.randn(1, 3, 96, 160))
    _check_outputs(out, 1, 3, 24, 40)


def test_backbone_feature_strides_and_channels():
    model = CenterLoc3D(backbone="resnet18")
    c3, c4, c5 = model.backbone(torch.randn(1, 3, 64, 128))
    assert c3.shape == (1, 128, 8, 16) and c4.shape == (1, 256, 4, 8) and c5.shape == (1, 512, 2, 4)
    pyramid = model.fpn(c3, c4, c5)
    assert [tuple(p.shape[-2:]) for p in pyramid] == [(8, 16), (4, 8), (2, 4), (1, 2), (1, 1)]
    assert all(p.shape[1] == 256 for p in pyramid)


def test_heatmap_prior_bias():
    model = CenterLoc3D(backbone="resnet18")
    assert torch.allclose(model.heads.heatmap.out.bias, torch.full((3,), HEATMAP_PRIOR_BIAS))
    assert HEATMAP_PRIOR_BIAS == -2.19


@pytest.mark.parametrize("shape", [(1, 3, 100, 128), (1, 3, 128, 120), (1, 1, 128, 128), (3, 128, 128)])
def test_bad_input_shape_raises_with_shape(shape):
    model = CenterLoc3D(backbone="resnet18")
    with pytest.raises(ValueError, match=r"\(.*\)"):
        model(torch.zeros(shape))
