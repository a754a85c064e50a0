"""The CenterLoc3D training criterion: weighted sum of the six losses of paper section 3.3."""
from __future__ import annotations

from typing import Mapping

import torch
from torch import nn

from ..constants import OUTPUT_STRIDE
from .ciou import ciou_loss, vertices_to_rect
from .focal import focal_loss
from .regression import L1_NORMALIZATIONS, gather_feature, masked_l1
from .reprojection import reprojection_loss

LOSS_NAMES = ("heatmap", "offset", "vertex", "size", "reprojection", "ciou")
PAPER_WEIGHTS = {"heatmap": 1.0, "offset": 1.0, "vertex": 0.1, "size": 0.1, "reprojection": 0.1, "ciou": 1.0}
#: terms of optional heads (not the paper's), computed when the outputs hold the head: L1 like the offset's
EXTRA_WEIGHTS = {"base": 1.0}
STRIDE = OUTPUT_STRIDE  # the name this module has always exported


def input_size_per_image(input_size, batch: int, like: torch.Tensor) -> torch.Tensor:
    """``(B, 2)`` input sizes ``(W_in, H_in)`` from a python pair, a ``(2,)`` / ``(B, 2)`` tensor, or the
    default collate's pair of ``(B,)`` tensors."""
    if isinstance(input_size, (list, tuple)) and len(input_size) == 2 and all(torch.is_tensor(s) and s.dim() == 1 for s in input_size):
        size = torch.stack([s.to(like) for s in input_size], -1)
    else:
        size = torch.as_tensor(input_size).to(like)
    if size.shape == (2,):
        size = size.expand(batch, 2)
    if size.shape != (batch, 2):
        raise ValueError(f"input_size must be (W_in, H_in), (2,) or (B, 2); got shape {tuple(size.shape)} for B={batch}")
    return size


class CenterLoc3DLoss(nn.Module):
    """Heatmap focal + L1 (offset, vertices, dimensions) + reprojection + CIoU, weighted (paper: 1, 1, 0.1, 0.1, 0.1, 1).

    Inputs follow the data contract: ``outputs`` = ``{heatmap (B,C,h,w), offset (B,2,h,w),
    vertex (B,16,h,w) normalised by the input size, size (B,3,h,w) metres}``; ``targets`` =
    ``{heatmap, ind (B,K), mask (B,K), offset (B,K,2), vertex (B,K,16), size (B,K,3),
    base_point (B,K,2) input px, perspective (B,K), P (B,3,4) of the input image, input_size}``.

    With the optional ``base`` head (``outputs["base"] (B,2,h,w)``, ``targets["base"] (B,K,2)`` cells) a seventh
    term ``base``, L1 like the offset's, weight :data:`EXTRA_WEIGHTS` unless given.

    Normalisations: the L1 terms sum over the components and average over the
    valid objects (``l1_normalization='object'``, the official one; ``'element'``
    also divides by the number of components); reprojection is the per-object
    mean L1 over the 16 vertex coordinates in input pixels, CIoU the per-object
    loss between the enclosing rectangles of predicted and true vertices (input
    pixels), both averaged over the valid objects. With no valid object every
    regression term is exactly 0.

    Args:
        weights: per-term weights; missing names take the paper's value, unknown names raise.
        official: reproduce the official code: the reprojection target is
            detached (no gradient to the dimensions through it) and the CIoU is
            computed without gradient (it only shifts the total).
        l1_normalization: ``'object'`` or ``'element'`` (see :func:`masked_l1`).
        focal_alpha, focal_beta: focal loss exponents.
        class_weights: per-class weights of the heatmap's peaks (one per class, default all 1; see
            :func:`focal_loss`): >1 for a rare class so that its channel learns to fire.
        occlusion_weight: ``g`` >= 0 (default 0, the paper's loss): each object's heatmap peak weighs
            ``1 + g (1 - visibility)`` (``targets["visibility"] (B,K)``, the fraction of its pixels not hidden;
            1 where labels carry none; where two objects share a cell, the larger weight), so that a car half
            hidden behind another is not given up. Not the paper's.
    """

    def __init__(self, *, weights: Mapping[str, float] | None = None, official: bool = False,
                 l1_normalization: str = "object", focal_alpha: float = 2.0, focal_beta: float = 4.0,
                 class_weights=None, occlusion_weight: float = 0.0):
        super().__init__()
        unknown = sorted(set(weights or {}) - set(LOSS_NAMES) - set(EXTRA_WEIGHTS))
        if unknown:
            raise ValueError(f"CenterLoc3DLoss: unknown loss weight '{unknown[0]}' (expected names: {', '.join(LOSS_NAMES + tuple(EXTRA_WEIGHTS))})")
        self.weights = {**PAPER_WEIGHTS, **EXTRA_WEIGHTS, **{k: float(v) for k, v in (weights or {}).items()}}
        if l1_normalization not in L1_NORMALIZATIONS:
            raise ValueError(f"CenterLoc3DLoss: l1_normalization must be one of {L1_NORMALIZATIONS}, got {l1_normalization!r}")
        self.official = bool(official)
        self.l1_normalization = l1_normalization
        self.focal_alpha, self.focal_beta = float(focal_alpha), float(focal_beta)
        if class_weights is not None:
            try:
                class_weights = [float(v) for v in class_weights]
            except (TypeError, ValueError):
                raise ValueError(f"CenterLoc3DLoss: class_weights must be a list of numbers, got {class_weights!r}") from None
            if not class_weights or any(not (v > 0 and v < float("inf")) for v in class_weights):
                raise ValueError(f"CenterLoc3DLoss: class_weights must be positive and finite, got {class_weights}")
        self.class_weights = class_weights
        try:
            occlusion_weight = float(occlusion_weight)
        except (TypeError, ValueError):
            raise ValueError(f"CenterLoc3DLoss: occlusion_weight must be a number, got {occlusion_weight!r}") from None
        if not 0.0 <= occlusion_weight < float("inf"):
            raise ValueError(f"CenterLoc3DLoss: occlusion_weight must be >= 0 and finite, got {occlusion_weight}")
        self.occlusion_weight = occlusion_weight

    @classmethod
    def from_config(cls, cfg: Mapping | None) -> "CenterLoc3DLoss":
        """Build from the YAML ``loss`` section: keys ``weights`` (mapping), ``official``,
        ``l1_normalization``, ``focal_alpha``, ``focal_beta``, ``class_weights``, ``occlusion_weight``. Unknown keys
        raise ``ValueError``."""
        cfg = dict(cfg or {})
        allowed = ("weights", "official", "l1_normalization", "focal_alpha", "focal_beta", "class_weights",
                   "occlusion_weight")
        for key in cfg:
            if key not in allowed:
                raise ValueError(f"loss config: unknown key '{key}' (expected: {', '.join(allowed)})")
        if cfg.get("weights") is not None and not isinstance(cfg["weights"], Mapping):
            raise ValueError(f"loss config: 'weights' must be a mapping, got {type(cfg['weights']).__name__}")
        return cls(**cfg)

    def extra_repr(self) -> str:
        return (f"weights={self.weights}, official={self.official}, l1_normalization={self.l1_normalization!r}, "
                f"class_weights={self.class_weights}, occlusion_weight={self.occlusion_weight}")

    def peak_weights(self, heat: torch.Tensor, targets: Mapping) -> torch.Tensor:
        """``(B, C, h, w)``: ``1 + occlusion_weight (1 - visibility)`` at each object's peak cell (the larger where
        two share one), 1 elsewhere."""
        if "visibility" not in targets:
            raise ValueError("CenterLoc3DLoss: occlusion_weight needs targets['visibility'] (B, K) "
                             "(centerloc3d.data.encode_targets writes it)")
        b, c, h, w = heat.shape
        mask = targets["mask"].to(torch.float32)
        weight = 1.0 + self.occlusion_weight * (1.0 - targets["visibility"].to(torch.float32).clamp(0.0, 1.0))
        cell = targets["cls"].long() * (h * w) + targets["ind"].long()                 # (B, K) in C * h * w
        out = torch.ones(b, c * h * w, dtype=torch.float32, device=heat.device)
        out.scatter_reduce_(1, cell, torch.where(mask > 0, weight, torch.ones_like(weight)), reduce="amax")
        return out.reshape(b, c, h, w)

    def forward(self, outputs: Mapping[str, torch.Tensor], targets: Mapping) -> tuple[torch.Tensor, dict]:
        """Returns ``(total, {name: detached scalar for each term and 'total'})``."""
        heat = outputs["heatmap"]
        b, _, h, w = heat.shape
        ind = targets["ind"].long()
        mask = targets["mask"].to(heat.dtype)
        k = ind.shape[1]
        norm = self.l1_normalization
        peaks = self.peak_weights(heat, targets) if self.occlusion_weight > 0 else None
        ignore = targets.get("ignore")  # ignore regions (pseudo-labelled frames); all-zero maps change nothing
        ignore = ignore if ignore is not None and bool(ignore.any()) else None
        losses = {"heatmap": focal_loss(heat, targets["heatmap"], self.focal_alpha, self.focal_beta,
                                        class_weights=self.class_weights, peak_weights=peaks, ignore=ignore)}

        offset = gather_feature(outputs["offset"], ind)
        vertex = gather_feature(outputs["vertex"], ind)
        size = gather_feature(outputs["size"], ind)
        losses["offset"] = masked_l1(offset, targets["offset"], mask, norm)
        losses["vertex"] = masked_l1(vertex, targets["vertex"], mask, norm)
        losses["size"] = masked_l1(size, targets["size"], mask, norm)

        # per-object geometric terms on the valid objects only (padding has no usable base point)
        valid = mask > 0
        count = valid.sum().clamp_min(1).to(heat.dtype)
        scale = input_size_per_image(targets.get("input_size", (STRIDE * w, STRIDE * h)), b, vertex)
        scale = scale[:, None, None, :].expand(b, k, 1, 2)[valid]                    # (N, 1, 2)
        vert_pred = vertex.reshape(b, k, 8, 2)[valid] * scale                        # (N, 8, 2) input px
        vert_true = targets["vertex"].to(vertex.dtype).reshape(b, k, 8, 2)[valid] * scale
        P = targets["P"].to(vertex.dtype)[:, None].expand(b, k, 3, 4)[valid]
        reproj = reprojection_loss(vert_pred, size[valid], targets["base_point"][valid], targets["perspective"][valid],
                                   P, detach_target=self.official)
        losses["reprojection"] = reproj.sum() / count
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.official):
            ciou = ciou_loss(vertices_to_rect(vert_pred), vertices_to_rect(vert_true))
            losses["ciou"] = ciou.sum() / count

        if "base" in outputs:
            losses["base"] = masked_l1(gather_feature(outputs["base"], ind), targets["base"], mask, norm)
        total = sum(self.weights[name] * term for name, term in losses.items())
        log = {name: term.detach() for name, term in losses.items()}
        log["total"] = total.detach()
        return total, log
