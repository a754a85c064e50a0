"""ResNet-18/34/50 feature extractor with torchvision's exact parameter names.

The module tree is the one of ``torchvision.models.resnet`` (``conv1``, ``bn1``,
``layer1`` ... ``layer4`` of :class:`BasicBlock` / :class:`Bottleneck`, each
first block's ``downsample.0`` conv and ``downsample.1`` BN) so a torchvision
``state_dict`` loads key for key (see :mod:`centerloc3d.model.weights`). The
classifier (``avgpool``, ``fc``) is omitted: the network only needs

    C3 (B, c3, H/8,  W/8)    layer2 output
    C4 (B, c4, H/16, W/16)   layer3 output
    C5 (B, c5, H/32, W/32)   layer4 output

with (c3, c4, c5) = (128, 256, 512) for resnet18/34 and (512, 1024, 2048) for
resnet50. The stem is torchvision's (7x7/2 conv, 3x3/2 max-pool with padding 1;
the official CenterLoc3D code used padding 0 + ceil_mode, which gives the same
sizes at 512x512 but shifts features by one pixel and does not match the
pretrained weights' training).

Freezing for the paper's schedule (:func:`centerloc3d.model.freeze_backbone`)
sets :attr:`ResNetBackbone.frozen`; while it is set, :meth:`ResNetBackbone.train`
keeps every BatchNorm in eval mode (running statistics stay those of the
pretrained weights).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable

import torch
from torch import nn

from .freeze import freeze_parameters

__all__ = ["BasicBlock", "Bottleneck", "ResNetBackbone", "RESNET_SPECS", "build_resnet",
           "BackboneSpec", "BACKBONES", "register_backbone", "build_backbone"]


def _conv3x3(in_ch: int, out_ch: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(in_ch, out_ch, kernel_size=3, stride=stride, padding=1, bias=False)


def _conv1x1(in_ch: int, out_ch: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(in_ch, out_ch, kernel_size=1, stride=stride, bias=False)


class BasicBlock(nn.Module):
    """Two 3x3 convs + identity (ResNet-18/34). ``(B, inplanes, H, W) -> (B, planes, H/s, W/s)``."""

    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None):
        super().__init__()
        self.conv1 = _conv3x3(inplanes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = _conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample
        self.stride = stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """1x1 - 3x3 (stride here, torchvision "v1.5") - 1x1 + identity (ResNet-50).

    ``(B, inplanes, H, W) -> (B, 4 * planes, H/s, W/s)``.
    """

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None):
        super().__init__()
        self.conv1 = _conv1x1(inplanes, planes)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = _conv3x3(planes, planes, stride)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = _conv1x1(planes, planes * self.expansion)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample
        self.stride = stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


#: name -> (block class, blocks per stage)
RESNET_SPECS: dict[str, tuple[type, tuple[int, int, int, int]]] = {
    "resnet18": (BasicBlock, (2, 2, 2, 2)),
    "resnet34": (BasicBlock, (3, 4, 6, 3)),
    "resnet50": (Bottleneck, (3, 4, 6, 3)),
}


class ResNetBackbone(nn.Module):
    """ResNet trunk returning ``(C3, C4, C5)`` at strides 8, 16, 32.

    Args:
        block: :class:`BasicBlock` or :class:`Bottleneck`.
        layers: number of blocks in ``layer1`` ... ``layer4``.

    Attributes:
        out_channels: ``(c3, c4, c5)``.
        frozen: set by :func:`centerloc3d.model.freeze_backbone`; keeps BN in eval mode.
    """

    def __init__(self, block: type, layers: tuple[int, int, int, int]):
        super().__init__()
        if len(layers) != 4:
            raise ValueError(f"layers must have 4 entries, got {layers!r}")
        self.inplanes = 64
        self.frozen = False
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(block, 64, layers[0])
        self.layer2 = self._make_layer(block, 128, layers[1], stride=2)
        self.layer3 = self._make_layer(block, 256, layers[2], stride=2)
        self.layer4 = self._make_layer(block, 512, layers[3], stride=2)
        self.out_channels = (128 * block.expansion, 256 * block.expansion, 512 * block.expansion)
        for m in self.modules():  # torchvision's initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _make_layer(self, block: type, planes: int, blocks: int, stride: int = 1) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            downsample = nn.Sequential(
                _conv1x1(self.inplanes, planes * block.expansion, stride),
                nn.BatchNorm2d(planes * block.expansion),
            )
        layers = [block(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * block.expansion
        layers += [block(self.inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def train(self, mode: bool = True) -> "ResNetBackbone":
        """Like :meth:`nn.Module.train`, but BN layers stay in eval mode while :attr:`frozen`."""
        super().train(mode)
        if self.frozen:
            for m in self.modules():
                if isinstance(m, nn.modules.batchnorm._BatchNorm):
                    m.eval()
        return self

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``x (B, 3, H, W) -> (C3 (B, c3, H/8, W/8), C4 (B, c4, H/16, W/16), C5 (B, c5, H/32, W/32))``."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        c3 = self.layer2(self.layer1(x))
        c4 = self.layer3(c3)
        c5 = self.layer4(c4)
        return c3, c4, c5


def build_resnet(name: str) -> ResNetBackbone:
    """``"resnet18" | "resnet34" | "resnet50"`` -> randomly initialised :class:`ResNetBackbone`."""
    if name not in RESNET_SPECS:
        raise ValueError(f"unknown backbone {name!r} (expected one of {', '.join(RESNET_SPECS)})")
    block, layers = RESNET_SPECS[name]
    return ResNetBackbone(block, layers)


# --------------------------------------------------------------------------- the registry
@dataclass(frozen=True)
class BackboneSpec:
    """A backbone :class:`~centerloc3d.model.CenterLoc3D` can be built with (``backbone="name"``).

    Attributes:
        name: the name configs use (``model.backbone``).
        build: ``() -> nn.Module``, randomly initialised; its ``forward(x (B, 3, H, W))``
            returns ``(C3, C4, C5)`` at strides 8, 16, 32 and its ``out_channels``
            is ``(c3, c4, c5)``.
        key_layout: the parameter names of the pretrained ``state_dict`` files it
            loads (:func:`~centerloc3d.model.load_backbone_weights`), e.g. ``"torchvision resnet"``.
        ignored_prefixes: keys of such a file that are not part of the backbone
            (its classifier), skipped on purpose when loading.
        freeze: ``(backbone, frozen: bool) -> None``, the freezing rule of the
            paper's schedule (:func:`~centerloc3d.model.freeze_backbone`).
    """

    name: str
    build: Callable[[], nn.Module]
    key_layout: str = "torchvision resnet"
    ignored_prefixes: tuple[str, ...] = ("fc.",)
    freeze: Callable[[nn.Module, bool], None] = freeze_parameters


#: name -> spec, in registration order (what ``model.backbone`` may name)
BACKBONES: dict[str, BackboneSpec] = {}


def register_backbone(spec: BackboneSpec) -> BackboneSpec:
    """Add ``spec`` to :data:`BACKBONES` (a new backbone is one call of this); a taken name raises ValueError."""
    if spec.name in BACKBONES:
        raise ValueError(f"backbone {spec.name!r} is already registered")
    BACKBONES[spec.name] = spec
    return spec


def build_backbone(name: str) -> nn.Module:
    """The registered backbone ``name``, randomly initialised; its spec is kept as ``.backbone_spec``."""
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r} (expected one of {', '.join(BACKBONES)})")
    spec = BACKBONES[name]
    module = spec.build()
    module.backbone_spec = spec
    return module


for _name in RESNET_SPECS:
    register_backbone(BackboneSpec(_name, partial(build_resnet, _name)))


# Re-exported for ``from centerloc3d.model.backbone import ...``; they live in their own files.
from .freeze import freeze_backbone  # noqa: E402
from .weights import LoadReport, load_backbone_weights  # noqa: E402

__all__ += ["freeze_backbone", "load_backbone_weights", "LoadReport"]
