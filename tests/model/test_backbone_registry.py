"""The backbone registry: one entry builds, loads and freezes a backbone."""
import pytest
from torch import nn

from centerloc3d.model import CenterLoc3D, freeze_backbone
from centerloc3d.model.backbone import BACKBONES, BackboneSpec, build_backbone, register_backbone


def test_resnets_are_registered_in_order():
    assert list(BACKBONES)[:3] == ["resnet18", "resnet34", "resnet50"]
    assert build_backbone("resnet18").backbone_spec is BACKBONES["resnet18"]


def test_unknown_and_duplicate_names_raise():
    with pytest.raises(ValueError, match="unknown backbone 'resnet7'"):
        build_backbone("resnet7")
    with pytest.raises(ValueError, match="already registered"):
        register_backbone(BackboneSpec("resnet18", nn.Identity))


def test_the_spec_freezing_rule_is_used():
    calls = []
    spec = BACKBONES["resnet18"]
    model = CenterLoc3D(backbone="resnet18")
    object.__setattr__(model.backbone, "backbone_spec",
                       BackboneSpec("probe", spec.build, freeze=lambda b, frozen: calls.append(frozen)))
    freeze_backbone(model, True)
    assert calls == [True]
