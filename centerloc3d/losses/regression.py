"""Gathering head outputs at object centres and the masked L1 regression loss."""
from __future__ import annotations

import torch

L1_NORMALIZATIONS = ("object", "element")


def gather_feature(feat: torch.Tensor, ind: torch.Tensor) -> torch.Tensor:
    """Values of a dense map at flattened cell indices.

    Args:
        feat: ``(B, C, h, w)`` head output.
        ind: ``(B, K)`` long, flattened cell index ``y * w + x`` in ``[0, h * w)``.

    Returns:
        ``(B, K, C)``.
    """
    if feat.dim() != 4 or ind.dim() != 2 or ind.shape[0] != feat.shape[0]:
        raise ValueError(f"gather_feature expects feat (B, C, h, w) and ind (B, K); got {tuple(feat.shape)} and {tuple(ind.shape)}")
    b, c, h, w = feat.shape
    flat = feat.reshape(b, c, h * w)
    index = ind.long()[:, None, :].expand(b, c, ind.shape[1])
    return flat.gather(2, index).permute(0, 2, 1)


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, normalization: str = "object") -> torch.Tensor:
    """L1 loss over the valid objects of a padded batch.

    ``sum_{b,k,d} mask[b,k] |pred - target|`` divided by

    - ``'object'`` (default): the number of valid objects ``sum mask``, i.e. the
      L1 distance summed over the ``D`` components and averaged over objects.
      This is the official CenterLoc3D (and bubbliiiing CenterNet) normalisation,
      the one the paper's weights were tuned with;
    - ``'element'``: ``D * sum mask`` (xingyizhou's CenterNet ``RegL1Loss``),
      the mean absolute error per component.

    With no valid object the loss is exactly 0.

    Args:
        pred: ``(B, K, D)`` gathered predictions.
        target: ``(B, K, D)`` targets.
        mask: ``(B, K)`` 1 for real objects, 0 for padding.
        normalization: ``'object'`` or ``'element'``.

    Returns:
        Scalar tensor.
    """
    if pred.shape != target.shape or pred.shape[:2] != mask.shape:
        raise ValueError(f"masked_l1 expects pred (B, K, D), target (B, K, D), mask (B, K); got "
                         f"{tuple(pred.shape)}, {tuple(target.shape)}, {tuple(mask.shape)}")
    if normalization not in L1_NORMALIZATIONS:
        raise ValueError(f"masked_l1: normalization must be one of {L1_NORMALIZATIONS}, got {normalization!r}")
    m = mask.to(pred.dtype)
    total = ((pred - target.to(pred.dtype)).abs() * m[..., None]).sum()
    count = m.sum() * (pred.shape[-1] if normalization == "element" else 1)
    return total / count.clamp_min(1e-6)
