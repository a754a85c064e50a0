"""The CornerNet / CenterNet penalty-reduced focal loss on class heatmaps."""
from __future__ import annotations

import torch


def focal_loss(pred: torch.Tensor, gt: torch.Tensor, alpha: float = 2.0, beta: float = 4.0,
               eps: float = 1e-6, class_weights=None, peak_weights: torch.Tensor | None = None,
               ignore: torch.Tensor | None = None) -> torch.Tensor:
    """Penalty-reduced pixel-wise focal loss (CornerNet eq. 1, CenterNet, paper section 3.3).

    With ``p`` the predicted probability and ``y`` the Gaussian-splatted target::

        pos (y == 1):  -(1 - p)^alpha log(p)
        neg (y < 1):   -(1 - y)^beta p^alpha log(1 - p)
        loss = (sum w_c pos + sum neg) / max(number of positives, 1)

    so with no positive the loss is the (finite) negative part alone. ``w_c`` (default 1) weights the
    peaks of class ``c``: a rare class's few peaks are otherwise outweighed by the negatives of its
    channel everywhere else (its scores stay low and it is never detected).

    Args:
        pred: ``(B, C, h, w)`` probabilities (after the sigmoid); clamped to
            ``[eps, 1 - eps]`` before the logarithms (half precision is computed in float32).
        gt: ``(B, C, h, w)`` target heatmap in ``[0, 1]``, peaks exactly 1.
        alpha: focusing exponent on the prediction (2 in the paper).
        beta: exponent of the penalty reduction around the peaks (4 in the paper).
        eps: clamp for the probabilities.
        class_weights: ``(C,)`` weights of the positive term per class, or None (all 1).
        peak_weights: ``(B, C, h, w)`` weights of the positive term per cell (read at the peaks only), or None (all 1).
        ignore: ``(B, h, w)``, 1 where no negative is counted in any class (ignore regions), 0 elsewhere, or None;
            the positives (and their count) are unchanged.

    Returns:
        Scalar tensor.
    """
    if pred.shape != gt.shape:
        raise ValueError(f"focal_loss expects pred and gt of one shape (B, C, h, w); got {tuple(pred.shape)} and {tuple(gt.shape)}")
    if pred.dtype in (torch.float16, torch.bfloat16):  # 1 - eps must stay below 1
        pred = pred.float()
    p = pred.clamp(eps, 1.0 - eps)
    gt = gt.to(p.dtype)
    pos = gt.eq(1).to(p.dtype)
    neg = 1.0 - pos
    pos_loss = torch.log(p) * torch.pow(1.0 - p, alpha) * pos
    if class_weights is not None:
        w = torch.as_tensor(class_weights, dtype=p.dtype, device=p.device)
        if w.shape != (p.shape[1],):
            raise ValueError(f"focal_loss: class_weights needs one weight per class ({p.shape[1]}), got shape {tuple(w.shape)}")
        pos_loss = pos_loss * w[None, :, None, None]
    if peak_weights is not None:
        if peak_weights.shape != p.shape:
            raise ValueError(f"focal_loss: peak_weights must have the heatmap's shape {tuple(p.shape)}, "
                             f"got {tuple(peak_weights.shape)}")
        pos_loss = pos_loss * peak_weights.to(p.dtype)
    if ignore is not None:
        if ignore.shape != (p.shape[0], *p.shape[2:]):
            raise ValueError(f"focal_loss: ignore must have shape (B, h, w) = {(p.shape[0], *p.shape[2:])}, "
                             f"got {tuple(ignore.shape)}")
        neg = neg * (1.0 - ignore.to(p.dtype))[:, None]
    neg_loss = torch.log(1.0 - p) * torch.pow(p, alpha) * torch.pow(1.0 - gt, beta) * neg
    num_pos = pos.sum().clamp_min(1.0)
    return -(pos_loss.sum() + neg_loss.sum()) / num_pos
