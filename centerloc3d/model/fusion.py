"""Bring P3-P7 to stride 4 and fuse them: ``F = sum_i w_i * U_i(P_i)`` (paper §3.3).

Two upsamplers ``U_i`` (``upsample=``):

``"deconv"`` (default, the paper's / official code's)
    chains of ConvTranspose2d(k=4, s=2, p=1) + BN + ReLU, one per factor of 2,
    halving the width down to ``out_channels``: P3 256->64; P4 256->128->64;
    P5 256->128->64->64; P6, P7 likewise with one and two more 64->64 steps.
    3.28 M parameters, 3.46 G MACs at 512x512; with it the whole network has
    the paper's 34.95 M parameters (see :mod:`centerloc3d.model.complexity`).
    For H/32 odd, P6/P7 (ceil-sized) overshoot after doubling and are cropped
    at the bottom/right (stride-2 convs are anchored at the top-left pixel, so
    the crop keeps the alignment).

``"bilinear"`` (cheaper alternative)
    3x3 conv (``in_channels -> out_channels``, no bias) + BN + ReLU at the
    level's own resolution, then bilinear interpolation (``align_corners=False``)
    to ``(H/4, W/4)``: 0.74 M parameters, 0.80 G MACs for the five levels.

Weights: fixed (a buffer, used as given; the paper's ``(0.5, 0.2, 0.1, 0.1, 0.1)``)
or ``learnable=True``: ``w = softmax(theta)`` with ``theta`` initialised to
``log(w0)``, so training starts from ``w0 / sum(w0)`` and the weights stay
positive and sum to 1.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["ScaleFusion", "PAPER_FUSION_WEIGHTS"]

PAPER_FUSION_WEIGHTS = (0.5, 0.2, 0.1, 0.1, 0.1)
_UPSAMPLE_MODES = ("deconv", "bilinear")


def _conv_bn_relu(in_ch: int, out_ch: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, 3, padding=1, bias=False), nn.BatchNorm2d(out_ch), nn.ReLU(inplace=True))


def _deconv_chain(in_ch: int, out_ch: int, doublings: int) -> nn.Sequential:
    """Official widths: each step halves (relative to ``in_ch``) but never below ``out_ch``."""
    layers, ch = [], in_ch
    for i in range(doublings):
        nxt = out_ch if doublings == 1 else max(in_ch // 2 ** (i + 1), out_ch)
        layers += [nn.ConvTranspose2d(ch, nxt, 4, stride=2, padding=1), nn.BatchNorm2d(nxt), nn.ReLU(inplace=True)]
        ch = nxt
    return nn.Sequential(*layers)


class ScaleFusion(nn.Module):
    """``[P3 (B, c, H/8, W/8), ..., P7 (B, c, H/128, W/128)] -> F (B, out_channels, H/4, W/4)``.

    Args:
        in_channels: pyramid width ``c``.
        out_channels: width of ``F`` (64 in the paper).
        weights: one non-negative weight per level, P3 first.
        learnable: learn the weights (softmax-normalised, see module docstring).
        upsample: ``"deconv"`` (default) or ``"bilinear"``.
    """

    def __init__(self, in_channels: int = 256, out_channels: int = 64,
                 weights=PAPER_FUSION_WEIGHTS, learnable: bool = False, upsample: str = "deconv"):
        super().__init__()
        weights = tuple(float(w) for w in weights)
        if len(weights) != 5:
            raise ValueError(f"fusion_weights must have 5 entries (P3..P7), got {len(weights)}: {weights}")
        if any(not math.isfinite(w) or w < 0 for w in weights) or sum(weights) <= 0:
            raise ValueError(f"fusion_weights must be finite, non-negative and not all zero, got {weights}")
        if learnable and min(weights) <= 0:
            raise ValueError(f"learnable fusion starts from softmax(log w): every weight must be > 0, got {weights}")
        if upsample not in _UPSAMPLE_MODES:
            raise ValueError(f"upsample must be one of {', '.join(_UPSAMPLE_MODES)}, got {upsample!r}")
        self.upsample = upsample
        self.learnable = learnable
        self.out_channels = out_channels
        if upsample == "bilinear":
            self.levels = nn.ModuleList(_conv_bn_relu(in_channels, out_channels) for _ in range(5))
        else:
            self.levels = nn.ModuleList(_deconv_chain(in_channels, out_channels, k + 1) for k in range(5))
        w = torch.tensor(weights, dtype=torch.float32)
        if learnable:
            self.weight_logits = nn.Parameter(w.log())
        else:
            self.register_buffer("fixed_weights", w)

    def fusion_weights(self) -> torch.Tensor:
        """The five weights in use, ``(5,)`` (P3 first); differentiable when learnable."""
        return self.weight_logits.softmax(0) if self.learnable else self.fixed_weights

    def forward(self, pyramid: list[torch.Tensor]) -> torch.Tensor:
        if len(pyramid) != 5:
            raise ValueError(f"expected 5 pyramid levels P3..P7, got {len(pyramid)}")
        h, w = pyramid[0].shape[-2] * 2, pyramid[0].shape[-1] * 2  # stride 8 -> stride 4
        weights = self.fusion_weights()
        fused = None
        for i, (level, p) in enumerate(zip(self.levels, pyramid)):
            u = level(p)
            if self.upsample == "bilinear":
                u = F.interpolate(u, size=(h, w), mode="bilinear", align_corners=False)
            else:
                u = u[..., :h, :w]
            fused = weights[i] * u if fused is None else fused + weights[i] * u
        return fused
