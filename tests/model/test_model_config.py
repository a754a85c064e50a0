"""CenterLoc3D.from_config: a plain mapping (the YAML 'model' section) -> module."""
import pytest
import torch

from centerloc3d.model import CenterLoc3D


def test_from_config_builds_with_given_values():
    model = CenterLoc3D.from_config({"num_classes": 2, "backbone": "resnet18", "fusion_weights": [0.2] * 5,
                                     "learnable_fusion": True, "fpn_channels": 64, "head_channels": 32,
                                     "fused_channels": 32, "upsample": "bilinear", "pretrained": None})
    assert model.backbone_name == "resnet18" and model.num_classes == 2
    assert model.fpn.out_channels == 64 and model.fusion.out_channels == 32
    assert model.heads.offset.conv.out_channels == 32
    assert torch.allclose(model.fusion.fusion_weights(), torch.full((5,), 0.2))
    with torch.no_grad():
        out = model.eval()(torch.randn(1, 3, 64, 64))
    assert out["heatmap"].shape == (1, 2, 16, 16)


def test_from_config_empty_gives_paper_defaults():
    model = CenterLoc3D.from_config({"backbone": "resnet18"})
    assert model.num_classes == 3 and model.fusion.upsample == "deconv" and not model.fusion.learnable
    assert model.fusion.fusion_weights().tolist() == pytest.approx([0.5, 0.2, 0.1, 0.1, 0.1])


def test_from_config_unknown_key_names_it():
    with pytest.raises(ValueError, match="fusion_weigths"):
        CenterLoc3D.from_config({"backbone": "resnet18", "fusion_weigths": [0.5, 0.2, 0.1, 0.1, 0.1]})


@pytest.mark.parametrize("cfg, match", [
    ({"backbone": "resnet101"}, "resnet101"),
    ({"backbone": "resnet18", "fusion_weights": [0.5, 0.5]}, "5 entries"),
    ({"backbone": "resnet18", "fusion_weights": [0.5, -0.2, 0.1, 0.1, 0.1]}, "non-negative"),
    ({"backbone": "resnet18", "fusion_weights": [1, 0, 0, 0, 0], "learnable_fusion": True}, "> 0"),
    ({"backbone": "resnet18", "upsample": "nearest"}, "nearest"),
    ({"backbone": "resnet18", "num_classes": 0}, "num_classes"),
])
def test_from_config_bad_values_raise(cfg, match):
    with pytest.raises(ValueError, match=match):
        CenterLoc3D.from_config(cfg)


def test_constructor_takes_keywords_only():
    with pytest.raises(TypeError):
        CenterLoc3D(3, "resnet18")
