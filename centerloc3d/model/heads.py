"""Prediction heads on the fused map ``F (B, 64, H/4, W/4)`` (paper §3.3).

Every head is ``3x3 conv (head_channels) -> ReLU -> 1x1 conv (outputs)``
(CenterNet's head); the class heatmap head puts a Squeeze-and-Excitation block
between the two, on the head's own features:

    heatmap: conv3x3 -> ReLU -> SE -> conv1x1 -> sigmoid, clamped to [1e-4, 1 - 1e-4]
    offset (2), vertex (16), size (3): conv3x3 -> ReLU -> conv1x1 (linear output)
    base (2, optional, not the paper's): the same, the image vector from the centroid to the projection of the
        bottom face's centre (x, y, 0), in output cells (:mod:`centerloc3d.decode`'s ``placement='base'``)

(The official code applied the first conv, BN and ReLU each to the input rather
than in sequence, so only the ReLU's output reached the SE block; and it
re-weighted the head's *input* with the SE gate. Here the layers run in order
and SE gates the features it was computed from.)

The heatmap's last bias starts at -2.19 = -log((1 - 0.1) / 0.1) (CenterNet's
prior: every pixel starts at probability 0.1); the other last biases start at 0.

The vertex head's output is always the 8 vertices' positions in the input,
normalised to its size (the paper's target). With ``vertex_origin="image"``
(the paper's) the 1x1 conv regresses those positions themselves, which a
convolution can only read off its own features; with ``"cell"`` it regresses
each vertex's offset from the centre of the output cell it sits at, and the
head adds that cell's position (:func:`cell_positions`), so the same vehicle
anywhere in the image asks the same output of the convolution (CenterNet's
keypoint offsets). Targets, losses, decoding and ONNX outputs are the same for both.
The cell head adds in float32 at least: under bfloat16 autocast its convolution's
small offsets keep bfloat16's relative precision (an absolute position near 1 in
bfloat16 is only good to 1/256 of the input, 2.5 px at 640 px).
"""
from __future__ import annotations

import torch
from torch import nn

__all__ = ["SqueezeExcitation", "RegressionHead", "HeatmapHead", "CenterLoc3DHeads", "HEATMAP_PRIOR_BIAS",
           "VERTEX_ORIGINS", "cell_positions"]

HEATMAP_PRIOR_BIAS = -2.19
HEATMAP_EPS = 1e-4
VERTEX_ORIGINS = ("image", "cell")


def cell_positions(like: torch.Tensor) -> torch.Tensor:
    """``(1, 16, h, w)``: the centre of each output cell of ``like (B, C, h, w)`` as 8 repeated ``(u, v)`` pairs,
    normalised to the input's size (``u = (x + 0.5) / w``, ``v = (y + 0.5) / h``), in ``like``'s dtype and device."""
    h, w = like.shape[-2:]
    u = (torch.arange(w, dtype=like.dtype, device=like.device) + 0.5) / w
    v = (torch.arange(h, dtype=like.dtype, device=like.device) + 0.5) / h
    uv = torch.stack([u[None, :].expand(h, w), v[:, None].expand(h, w)])        # (2, h, w)
    return uv.repeat(8, 1, 1)[None]


class SqueezeExcitation(nn.Module):
    """Channel attention (Hu et al. 2018): ``x * sigmoid(fc2(relu(fc1(avgpool(x)))))``.

    ``(B, C, H, W) -> (B, C, H, W)``; the bottleneck has ``max(C // reduction, 1)`` channels.
    """

    def __init__(self, channels: int, reduction: int = 16):
        super().__init__()
        hidden = max(channels // reduction, 1)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.fc1 = nn.Conv2d(channels, hidden, 1)
        self.relu = nn.ReLU(inplace=True)
        self.fc2 = nn.Conv2d(hidden, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        gate = torch.sigmoid(self.fc2(self.relu(self.fc1(self.pool(x)))))  # (B, C, 1, 1)
        return x * gate


class RegressionHead(nn.Module):
    """``(B, in_channels, h, w) -> (B, out_channels, h, w)``: 3x3 conv -> ReLU -> 1x1 conv."""

    def __init__(self, in_channels: int, out_channels: int, head_channels: int = 64, bias_init: float = 0.0):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, head_channels, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)
        self.out = nn.Conv2d(head_channels, out_channels, 1)
        nn.init.constant_(self.out.bias, bias_init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.relu(self.conv(x)))


class HeatmapHead(nn.Module):
    """``(B, in_channels, h, w) -> (B, num_classes, h, w)`` in ``[1e-4, 1 - 1e-4]``.

    3x3 conv -> ReLU -> :class:`SqueezeExcitation` -> 1x1 conv -> sigmoid -> clamp
    (CenterNet's ``_sigmoid``; the clamp keeps the focal loss's logs finite).
    """

    def __init__(self, in_channels: int, num_classes: int, head_channels: int = 64, se_reduction: int = 16):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, head_channels, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)
        self.se = SqueezeExcitation(head_channels, se_reduction)
        self.out = nn.Conv2d(head_channels, num_classes, 1)
        nn.init.constant_(self.out.bias, HEATMAP_PRIOR_BIAS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        logits = self.out(self.se(self.relu(self.conv(x))))
        return torch.sigmoid(logits).clamp(HEATMAP_EPS, 1.0 - HEATMAP_EPS)


class CenterLoc3DHeads(nn.Module):
    """``F (B, in_channels, h, w)`` -> ``{"heatmap": (B, C, h, w), "offset": (B, 2, h, w),
    "vertex": (B, 16, h, w), "size": (B, 3, h, w)}`` (+ ``"base": (B, 2, h, w)`` with ``base_head``).

    heatmap: class probability of a vehicle's 3D-centroid projection; offset:
    sub-pixel offset of that point in output pixels; vertex: 8 box vertices as
    (x, y) in the output map (normalisation is the target builder's); size:
    (l, w, h) in metres; base: the projection of the bottom face's centre minus
    the centroid, in output pixels (a box placed by it on the road, z = 0, does
    not move along the road with an error of the height head).

    ``vertex_origin``: ``"image"`` (the paper's: the vertex conv regresses the
    positions) or ``"cell"`` (it regresses offsets from each cell's centre, which
    the head adds: :func:`cell_positions`); the output means the same either way.
    """

    def __init__(self, in_channels: int = 64, num_classes: int = 3, head_channels: int = 64, base_head: bool = False,
                 vertex_origin: str = "image"):
        super().__init__()
        if vertex_origin not in VERTEX_ORIGINS:
            raise ValueError(f"vertex_origin must be one of {', '.join(VERTEX_ORIGINS)}, got {vertex_origin!r}")
        self.vertex_origin = vertex_origin
        self.heatmap = HeatmapHead(in_channels, num_classes, head_channels)
        self.offset = RegressionHead(in_channels, 2, head_channels)
        self.vertex = RegressionHead(in_channels, 16, head_channels)
        self.size = RegressionHead(in_channels, 3, head_channels)
        self.base = RegressionHead(in_channels, 2, head_channels) if base_head else None

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        vertex = self.vertex(x)
        if self.vertex_origin == "cell":  # the sum in float32 at least: under bfloat16 autocast the offsets keep
            vertex = vertex.to(torch.promote_types(vertex.dtype, torch.float32))  # their precision, not the sum's
            vertex = vertex + cell_positions(vertex)
        out = {"heatmap": self.heatmap(x), "offset": self.offset(x), "vertex": vertex, "size": self.size(x)}
        if self.base is not None:
            out["base"] = self.base(x)
        return out
