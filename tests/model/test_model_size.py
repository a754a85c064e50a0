"""Parameter and MAC counts against the paper (ResNet-50, 512x512: 34.95 M, 28.61 G).

The faithful network (RetinaNet FPN + the official transposed-conv upsampling,
``upsample="deconv"``) has the paper's parameter count. Its MACs, counting every
convolution, are 31.67 G (+10.7 %); the paper's 28.61 G leaves the transposed
convolutions out (torchstat counts 0 for them), which ``exclude=`` reproduces
(28.22 G). See :mod:`centerloc3d.model.complexity`.
"""
import pytest
import torch
from torch import nn

from centerloc3d.model import CenterLoc3D, count_macs, count_macs_by_part, count_parameters
from centerloc3d.model.backbone import build_resnet

PAPER_PARAMS = 34.95e6
PAPER_MACS = 28.61e9


@pytest.fixture(scope="module")
def resnet50_model():
    torch.manual_seed(0)
    return CenterLoc3D(backbone="resnet50").eval()


def test_parameter_count_matches_paper(resnet50_model):
    n = count_parameters(resnet50_model)
    assert abs(n / PAPER_PARAMS - 1) < 0.05
    assert n == 34_935_772  # documented in centerloc3d.model.complexity


def test_backbone_has_torchvision_resnet50_size_without_fc():
    # torchvision resnet50: 25,557,032 parameters, of which fc has 2048 * 1000 + 1000
    assert count_parameters(build_resnet("resnet50")) == 25_557_032 - 2_049_000


def test_macs_at_512_match_paper(resnet50_model):
    total, per_module = count_macs(resnet50_model, (512, 512), per_module=True)
    assert abs(total / PAPER_MACS - 1) < 0.15
    deconv = sum(v for k, v in per_module.items()
                 if isinstance(resnet50_model.get_submodule(k), nn.ConvTranspose2d))
    no_deconv = count_macs(resnet50_model, (512, 512), exclude=(nn.ConvTranspose2d,))
    assert no_deconv == total - deconv
    assert abs(no_deconv / PAPER_MACS - 1) < 0.02  # the paper's way of counting
    backbone = sum(v for k, v in per_module.items() if k.startswith("backbone."))
    assert abs(backbone / 21.35e9 - 1) < 0.01  # 4.09 G at 224 x (512 / 224)^2


def test_count_macs_simple_layers():
    net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ConvTranspose2d(8, 4, 4, stride=2, padding=1),
                        nn.Flatten(), nn.Linear(4 * 8 * 8, 5))

    class Wrap(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, x):
            return self.net(x)

    m = Wrap()
    # conv: 8*4*4 outputs (4x4 input) * 27; deconv: 8*4*4 inputs * 4*16; linear: 5 * 1024
    assert count_macs(m, (4, 4)) == 128 * 27 + 128 * 64 + 5 * 256
    assert m.training  # mode restored


def test_macs_by_part_sum_to_total_and_match_readme(resnet50_model):
    total = count_macs(resnet50_model, (512, 512))
    parts = count_macs_by_part(resnet50_model, (512, 512))
    assert list(parts) == ["backbone", "fpn", "fusion", "heads"]  # nothing outside the four parts
    assert sum(parts.values()) == total
    # the README's "Network" table (scripts/bench_model.py --table-only), G to 3 decimals
    assert [round(v / 1e9, 3) for v in parts.values()] == [21.353, 4.422, 3.456, 2.441]
    assert [round(count_parameters(getattr(resnet50_model, p)) / 1e6, 3) for p in parts] == [23.508, 7.997, 3.280, 0.150]
    no_deconv = count_macs_by_part(resnet50_model, (512, 512), exclude=(nn.ConvTranspose2d,))
    assert sum(no_deconv.values()) == count_macs(resnet50_model, (512, 512), exclude=(nn.ConvTranspose2d,))
    assert no_deconv["backbone"] == parts["backbone"] and no_deconv["fusion"] < parts["fusion"]


def test_macs_by_part_single_conv_by_hand():
    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.stem = nn.Conv2d(3, 4, 3, stride=2, padding=1)   # 6x6 -> 3x3
            self.tail = nn.Conv2d(4, 2, 1)

        def forward(self, x):
            return self.tail(torch.relu(self.stem(x)))

    m = Net()
    # stem: 4 * 3 * 3 outputs, each 3 * 3 * 3 multiply-accumulates = 36 * 27 = 972
    # tail: 2 * 3 * 3 outputs, each 4 * 1 * 1 = 18 * 4 = 72
    assert count_macs_by_part(m, (6, 6), parts=("stem", "tail")) == {"stem": 972, "tail": 72}
    assert count_macs_by_part(m, (6, 6), parts=("stem",)) == {"stem": 972, "other": 72}
    assert count_macs(m, (6, 6)) == 972 + 72
    with pytest.raises(ValueError, match="'head'"):
        count_macs_by_part(m, (6, 6), parts=("stem", "head"))
