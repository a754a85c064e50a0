"""Complete-IoU loss between axis-aligned rectangles (Zheng et al., AAAI 2020)."""
from __future__ import annotations

import math

import torch


def vertices_to_rect(vertices: torch.Tensor) -> torch.Tensor:
    """Enclosing axis-aligned rectangle of projected box vertices.

    Args:
        vertices: ``(N, 8, 2)`` (or ``(..., M, 2)``) pixel coordinates ``(u, v)``.

    Returns:
        ``(N, 4)`` ``(x1, y1, x2, y2)`` = ``(min u, min v, max u, max v)``;
        differentiable (the gradient goes to the extreme vertices).
    """
    if vertices.dim() < 2 or vertices.shape[-1] != 2:
        raise ValueError(f"vertices_to_rect expects vertices (N, 8, 2); got {tuple(vertices.shape)}")
    lo = vertices.amin(dim=-2)
    hi = vertices.amax(dim=-2)
    return torch.cat([lo, hi], dim=-1)


def ciou_loss(boxes_pred: torch.Tensor, boxes_gt: torch.Tensor, eps: float = 1e-7, detach_alpha: bool = True) -> torch.Tensor:
    """CIoU loss ``1 - IoU + rho^2 / c^2 + alpha v`` per pair of rectangles.

    ``rho`` is the distance between the centres, ``c`` the diagonal of the
    smallest enclosing rectangle, ``v = 4 / pi^2 (atan(w_g / h_g) - atan(w_p / h_p))^2``
    and ``alpha = v / (1 - IoU + v)``. As in the CIoU paper, ``alpha`` is a
    trade-off weight treated as a constant (no gradient) unless ``detach_alpha``
    is False. ``eps`` keeps every division finite (degenerate and identical boxes).

    Args:
        boxes_pred: ``(N, 4)`` ``(x1, y1, x2, y2)`` with ``x2 >= x1, y2 >= y1``.
        boxes_gt: ``(N, 4)`` same layout.
        eps: added to the union, to ``c^2`` and to the heights in the ratios.
        detach_alpha: treat ``alpha`` as a constant (the paper's gradient).

    Returns:
        ``(N,)`` losses in ``[0, 3)``; 0 for identical boxes (up to ``eps``).
    """
    if boxes_pred.shape != boxes_gt.shape or boxes_pred.shape[-1] != 4:
        raise ValueError(f"ciou_loss expects boxes_pred (N, 4) and boxes_gt (N, 4); got {tuple(boxes_pred.shape)} and {tuple(boxes_gt.shape)}")
    boxes_gt = boxes_gt.to(boxes_pred.dtype)
    px1, py1, px2, py2 = boxes_pred.unbind(-1)
    gx1, gy1, gx2, gy2 = boxes_gt.unbind(-1)
    wp, hp = (px2 - px1).clamp_min(0.0), (py2 - py1).clamp_min(0.0)
    wg, hg = (gx2 - gx1).clamp_min(0.0), (gy2 - gy1).clamp_min(0.0)
    iw = (torch.minimum(px2, gx2) - torch.maximum(px1, gx1)).clamp_min(0.0)
    ih = (torch.minimum(py2, gy2) - torch.maximum(py1, gy1)).clamp_min(0.0)
    inter = iw * ih
    union = wp * hp + wg * hg - inter + eps
    iou = inter / union
    cw = torch.maximum(px2, gx2) - torch.minimum(px1, gx1)
    ch = torch.maximum(py2, gy2) - torch.minimum(py1, gy1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((px1 + px2 - gx1 - gx2) ** 2 + (py1 + py2 - gy1 - gy2) ** 2) / 4.0
    v = (4.0 / math.pi ** 2) * (torch.atan(wg / (hg + eps)) - torch.atan(wp / (hp + eps))) ** 2
    if detach_alpha:
        with torch.no_grad():
            alpha = v / (1.0 - iou + v + eps)
    else:
        alpha = v / (1.0 - iou + v + eps)
    return 1.0 - iou + rho2 / c2 + alpha * v
