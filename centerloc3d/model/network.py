"""CenterLoc3D (paper §3.3): ResNet -> RetinaNet FPN (P3-P7) -> stride-4 weighted fusion -> heads.

    images (B, 3, H, W)                      normalised RGB (H, W divisible by 32)
      backbone  -> C3, C4, C5                strides 8, 16, 32
      fpn       -> P3 ... P7                 strides 8 ... 128, fpn_channels each
      fusion    -> F (B, fused_channels, H/4, W/4) = sum_i w_i * U_i(P_i)
      heads     -> heatmap (B, C, H/4, W/4) in [1e-4, 1 - 1e-4]
                   offset (B, 2, H/4, W/4), vertex (B, 16, H/4, W/4), size (B, 3, H/4, W/4)
                   [base (B, 2, H/4, W/4): with base_head]

Input normalisation (letterbox, CenterNet mean/std) belongs to the data
pipeline: the network takes the normalised tensor.
"""
from __future__ import annotations

import torch
from torch import nn

from ..constants import OUTPUT_STRIDE  # noqa: F401  (re-exported: the maps are H/4 x W/4)
from .backbone import BACKBONES, build_backbone
from .fusion import PAPER_FUSION_WEIGHTS, ScaleFusion
from .heads import CenterLoc3DHeads
from .neck import RetinaFPN
from .weights import load_backbone_weights

__all__ = ["CenterLoc3D"]

INPUT_DIVISOR = 32


class CenterLoc3D(nn.Module):
    """The CenterLoc3D network; every argument is an explicit keyword (config: :meth:`from_config`).

    Args:
        num_classes: heatmap channels (3: car, truck, bus).
        backbone: a name of :data:`~centerloc3d.model.backbone.BACKBONES`
            (``"resnet18" | "resnet34" | "resnet50"``; add one with ``register_backbone``).
        fusion_weights: five non-negative weights for P3..P7.
        learnable_fusion: learn the fusion weights (softmax-normalised).
        fpn_channels: pyramid width (256, RetinaNet's).
        head_channels: hidden width of each head.
        fused_channels: width of the fused stride-4 map (64).
        upsample: ``"deconv"`` (default: the paper's transposed-conv chains) or
            ``"bilinear"`` (3x3 conv then bilinear, 2.5 M fewer parameters); see
            :mod:`centerloc3d.model.fusion`.
        base_head: add the ``base`` head (not the paper's): where the bottom face's centre projects, relative to
            the centroid (:class:`~centerloc3d.model.heads.CenterLoc3DHeads`), for ``eval.placement: base``.
        vertex_origin: ``"image"`` (the paper's: the vertex head regresses positions in the input) or ``"cell"``
            (offsets from each output cell's centre, which the head adds; the same output); see
            :mod:`centerloc3d.model.heads`.

    Submodules ``backbone``, ``fpn``, ``fusion``, ``heads`` can be run on their own
    (``neck`` = ``fusion(fpn(*c))``) e.g. for timing.
    """

    def __init__(self, *, num_classes: int = 3, backbone: str = "resnet50",
                 fusion_weights=PAPER_FUSION_WEIGHTS, learnable_fusion: bool = False,
                 fpn_channels: int = 256, head_channels: int = 64, fused_channels: int = 64,
                 upsample: str = "deconv", base_head: bool = False, vertex_origin: str = "image"):
        super().__init__()
        for name, value in (("num_classes", num_classes), ("fpn_channels", fpn_channels),
                            ("head_channels", head_channels), ("fused_channels", fused_channels)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.num_classes = num_classes
        self.backbone_name = backbone
        self.backbone = build_backbone(backbone)
        self.fpn = RetinaFPN(self.backbone.out_channels, fpn_channels)
        self.fusion = ScaleFusion(fpn_channels, fused_channels, fusion_weights, learnable_fusion, upsample)
        if not isinstance(base_head, bool):
            raise ValueError(f"base_head must be true or false, got {base_head!r}")
        self.heads = CenterLoc3DHeads(fused_channels, num_classes, head_channels, base_head, vertex_origin)

    #: keys :meth:`from_config` accepts besides the constructor's (``pretrained``: path or None)
    CONFIG_KEYS = ("num_classes", "backbone", "fusion_weights", "learnable_fusion", "fpn_channels",
                   "head_channels", "fused_channels", "upsample", "base_head", "vertex_origin",
                   "pretrained")

    @classmethod
    def from_config(cls, cfg: dict | None) -> "CenterLoc3D":
        """Build from the YAML ``model`` section (a plain mapping; missing keys take the defaults).

        ``pretrained``: path of a torchvision ResNet state_dict, loaded with
        :func:`~centerloc3d.model.load_backbone_weights`, or ``None``/absent.

        Raises:
            ValueError: an unknown key (named in the message) or a bad value.
        """
        cfg = dict(cfg or {})
        for key in cfg:
            if key not in cls.CONFIG_KEYS:
                raise ValueError(f"model config: unknown key {key!r} (known keys: {', '.join(cls.CONFIG_KEYS)})")
        pretrained = cfg.pop("pretrained", None)
        if "fusion_weights" in cfg:
            cfg["fusion_weights"] = tuple(cfg["fusion_weights"])
        if cfg.get("backbone", "resnet50") not in BACKBONES:
            raise ValueError(f"model config: 'backbone' must be one of {', '.join(BACKBONES)}, got {cfg['backbone']!r}")
        model = cls(**cfg)
        if pretrained is not None:
            load_backbone_weights(model, pretrained)
        return model

    def neck(self, c3: torch.Tensor, c4: torch.Tensor, c5: torch.Tensor) -> torch.Tensor:
        """``C3, C4, C5 -> F (B, fused_channels, H/4, W/4)`` (FPN + fusion)."""
        return self.fusion(self.fpn(c3, c4, c5))

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """``images (B, 3, H, W)`` -> dict of ``heatmap``, ``offset``, ``vertex``, ``size`` (+ ``base``) at ``(H/4, W/4)``."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (B, 3, H, W), got {tuple(images.shape)}")
        h, w = images.shape[-2:]
        if h % INPUT_DIVISOR or w % INPUT_DIVISOR:
            raise ValueError(f"image height and width must be divisible by {INPUT_DIVISOR}, got {tuple(images.shape)}")
        return self.heads(self.neck(*self.backbone(images)))
