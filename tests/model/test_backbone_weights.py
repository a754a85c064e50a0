"""Loading torchvision-format ResNet state_dicts from local files."""
import warnings

import pytest
import torch

from centerloc3d.model import CenterLoc3D, load_backbone_weights
from centerloc3d.model.backbone import build_resnet

BN_SUFFIXES = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")


def torchvision_resnet50_keys():
    """The state_dict keys of ``torchvision.models.resnet50()``, written from its known structure."""
    keys = ["conv1.weight"] + [f"bn1.{s}" for s in BN_SUFFIXES]
    for layer, blocks in enumerate((3, 4, 6, 3), start=1):
        for b in range(blocks):
            prefix = f"layer{layer}.{b}"
            for i in (1, 2, 3):
                keys.append(f"{prefix}.conv{i}.weight")
                keys += [f"{prefix}.bn{i}.{s}" for s in BN_SUFFIXES]
            if b == 0:  # every stage's first bottleneck changes width (and stride) -> projection shortcut
                keys.append(f"{prefix}.downsample.0.weight")
                keys += [f"{prefix}.downsample.1.{s}" for s in BN_SUFFIXES]
    return keys + ["fc.weight", "fc.bias"]


def _randomised(state_dict):
    g = torch.Generator().manual_seed(1)
    out = {}
    for k, v in state_dict.items():
        if v.is_floating_point():
            out[k] = torch.rand(v.shape, generator=g) + 0.5  # positive: valid running_var too
        else:
            out[k] = torch.full_like(v, 7)
    return out


@pytest.fixture(scope="module")
def torchvision_file(tmp_path_factory):
    """A torchvision-format resnet50 state_dict (fc included) with random values, saved to disk."""
    sd = _randomised(build_resnet("resnet50").state_dict())
    sd["fc.weight"] = torch.randn(1000, 2048)
    sd["fc.bias"] = torch.randn(1000)
    path = tmp_path_factory.mktemp("weights") / "resnet50-torchvision.pth"
    torch.save(sd, path)
    return path, sd


def test_module_keys_equal_torchvision_resnet50(torchvision_file):
    _, sd = torchvision_file
    expected = torchvision_resnet50_keys()
    assert len(expected) == 320  # 53 convs, 53 BNs x 5, fc x 2
    assert list(sd) == expected  # same names, same order as torchvision


def test_load_copies_every_tensor_and_ignores_fc(torchvision_file):
    path, sd = torchvision_file
    backbone = build_resnet("resnet50")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file loads without a warning
        report = load_backbone_weights(backbone, path)
    assert set(report.ignored) == {"fc.weight", "fc.bias"}
    assert report.missing == () and report.unexpected == ()
    assert len(report.loaded) == 318
    for k, v in backbone.state_dict().items():
        assert torch.equal(v, sd[k]), k


def test_wrong_shape_raises_value_error_naming_file(tmp_path, torchvision_file):
    _, sd = torchvision_file
    bad = dict(sd)
    bad["layer3.0.conv2.weight"] = torch.zeros(256, 256, 1, 1)
    path = tmp_path / "bad_shapes.pth"
    torch.save(bad, path)
    backbone = build_resnet("resnet50")
    before = backbone.layer1[0].conv1.weight.clone()
    with pytest.raises(ValueError, match=r"bad_shapes\.pth.*layer3\.0\.conv2\.weight"):
        load_backbone_weights(backbone, path)
    assert torch.equal(backbone.layer1[0].conv1.weight, before)  # nothing half-loaded


def test_wrong_depth_raises_value_error_naming_file(tmp_path):
    path = tmp_path / "resnet18.pth"
    torch.save(build_resnet("resnet18").state_dict(), path)
    with pytest.raises(ValueError, match="resnet18.pth"):
        load_backbone_weights(build_resnet("resnet50"), path)


def test_file_with_no_matching_key_raises(tmp_path):
    path = tmp_path / "unrelated.pth"
    torch.save({"encoder.weight": torch.zeros(3)}, path)
    with pytest.raises(ValueError, match=r"unrelated\.pth.*no key"):
        load_backbone_weights(build_resnet("resnet18"), path)


def test_not_a_state_dict_raises(tmp_path):
    path = tmp_path / "list.pth"
    torch.save([torch.zeros(1)], path)
    with pytest.raises(ValueError, match="list.pth"):
        load_backbone_weights(build_resnet("resnet18"), path)


def test_missing_file_raises(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pth"):
        load_backbone_weights(build_resnet("resnet18"), tmp_path / "nope.pth")


def test_partial_file_warns_and_reports(tmp_path):
    sd = _randomised(build_resnet("resnet18").state_dict())
    partial = {k: v for k, v in sd.items() if not k.startswith("layer4.")}
    partial["extra.weight"] = torch.zeros(2)
    path = tmp_path / "partial.pth"
    torch.save(partial, path)
    model = CenterLoc3D(backbone="resnet18")  # a whole model: its .backbone is used
    with pytest.warns(UserWarning, match=r"partial\.pth.*missing.*layer4"):
        report = load_backbone_weights(model, path)
    assert all(k.startswith("layer4.") for k in report.missing) and report.missing
    assert report.unexpected == ("extra.weight",)
    assert torch.equal(model.backbone.conv1.weight, sd["conv1.weight"])


def test_old_file_without_num_batches_tracked_loads_silently(tmp_path):
    sd = {k: v for k, v in _randomised(build_resnet("resnet18").state_dict()).items()
          if not k.endswith("num_batches_tracked")}
    path = tmp_path / "old.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in sd.items()}}, path)  # wrapped, DataParallel names
    backbone = build_resnet("resnet18")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = load_backbone_weights(backbone, path)
    assert all(k.endswith("num_batches_tracked") for k in report.missing)
    assert torch.equal(backbone.layer2[0].downsample[1].running_var, sd["layer2.0.downsample.1.running_var"])


def test_from_config_pretrained_loads(tmp_path):
    sd = _randomised(build_resnet("resnet18").state_dict())
    path = tmp_path / "r18.pth"
    torch.save(sd, path)
    model = CenterLoc3D.from_config({"backbone": "resnet18", "pretrained": str(path)})
    assert torch.equal(model.backbone.layer4[1].conv2.weight, sd["layer4.1.conv2.weight"])
