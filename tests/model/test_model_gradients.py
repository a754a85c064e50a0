"""Gradient paths: learnable fusion, backbone freezing, the SE block of the heatmap head."""
import torch

from centerloc3d.model import CenterLoc3D, freeze_backbone
from centerloc3d.model.heads import HeatmapHead


def _loss(out):
    return sum(v.mean() for v in out.values()) + out["heatmap"].pow(2).sum()


def test_learnable_fusion_weights_receive_gradients():
    torch.manual_seed(0)
    model = CenterLoc3D(backbone="resnet18", learnable_fusion=True)
    w = model.fusion.fusion_weights()
    assert torch.allclose(w, torch.tensor([0.5, 0.2, 0.1, 0.1, 0.1]))
    assert torch.isclose(w.sum(), torch.tensor(1.0))
    _loss(model(torch.randn(1, 3, 64, 64))).backward()
    grad = model.fusion.weight_logits.grad
    assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0


def test_fixed_fusion_weights_are_a_buffer():
    model = CenterLoc3D(backbone="resnet18")
    names = [n for n, _ in model.named_parameters()]
    assert not any("weight_logits" in n or "fixed_weights" in n for n in names)
    assert "fusion.fixed_weights" in model.state_dict()


def test_freeze_backbone_stops_gradients_and_keeps_bn_statistics():
    torch.manual_seed(0)
    model = CenterLoc3D(backbone="resnet18")
    freeze_backbone(model, True)
    model.train()  # must not put the frozen BN back in training mode
    assert all(not p.requires_grad for p in model.backbone.parameters())
    assert not model.backbone.bn1.training and not model.backbone.layer3[0].downsample[1].training
    assert model.heads.training and model.fusion.levels[0][1].training
    stats = model.backbone.layer1[0].bn1.running_mean.clone()
    _loss(model(torch.randn(1, 3, 64, 64))).backward()
    assert all(p.grad is None for p in model.backbone.parameters())
    assert model.heads.size.out.weight.grad is not None and model.fpn.p6.weight.grad is not None
    assert torch.equal(model.backbone.layer1[0].bn1.running_mean, stats)

    freeze_backbone(model, False)
    assert all(p.requires_grad for p in model.backbone.parameters())
    assert model.backbone.bn1.training
    model.zero_grad()
    _loss(model(torch.randn(1, 3, 64, 64))).backward()
    assert model.backbone.conv1.weight.grad is not None


def test_se_block_changes_output_and_gets_gradients():
    torch.manual_seed(0)
    head = HeatmapHead(in_channels=8, num_classes=3, head_channels=32)
    x = torch.randn(2, 8, 16, 16)
    out = head(x)
    out.pow(2).sum().backward()
    for layer in (head.se.fc1, head.se.fc2, head.conv):
        assert layer.weight.grad is not None and layer.weight.grad.abs().sum() > 0
    with torch.no_grad():
        head.se.fc2.bias.add_(3.0)  # open the gate: the heatmap must change
        assert not torch.allclose(head(x), out)
    # the gate acts on the head's own features: bypassing SE gives a different map
    with torch.no_grad():
        no_se = torch.sigmoid(head.out(head.relu(head.conv(x)))).clamp(1e-4, 1 - 1e-4)
        assert not torch.allclose(no_se, head(x))
