"""Reprojection loss: predicted 2D vertices against the projection of the box built from the predicted dimensions."""
from __future__ import annotations

import torch

from ..geometry.boxes import box_from_base_point
from ..geometry.projection import project_points


def reprojected_vertices(dims: torch.Tensor, base_point: torch.Tensor, perspective: torch.Tensor, P: torch.Tensor) -> torch.Tensor:
    """Projected vertices of the boxes standing on the road at the base point.

    The base point (vertex 1) is back-projected to the road (z = 0) with ``P``
    and the box of dimensions ``dims`` (yaw 0) is built from it in the official
    vertex order (:func:`centerloc3d.geometry.box_from_base_point`), then
    projected with ``P`` (:func:`centerloc3d.geometry.project_points`).

    Args:
        dims: ``(N, 3)`` ``(l, w, h)`` metres.
        base_point: ``(N, 2)`` pixels.
        perspective: ``(N,)`` signs, +1 right, -1 left.
        P: ``(N, 3, 4)`` world-to-image matrices of the same pixels.

    Returns:
        ``(N, 8, 2)`` pixels; differentiable in ``dims`` (and the other inputs).
    """
    vertices3d = box_from_base_point(P, base_point, dims, perspective)
    return project_points(P, vertices3d)


def reprojection_loss(vertex_pred: torch.Tensor, dims_pred: torch.Tensor, base_point: torch.Tensor,
                      perspective: torch.Tensor, P: torch.Tensor, detach_target: bool = False) -> torch.Tensor:
    """Per-object mean L1 between predicted vertices and the reprojection of the predicted box (paper section 3.3).

    The target is :func:`reprojected_vertices` of ``dims_pred`` at the true base
    point, so the loss ties the vertex head and the dimension head together.

    Args:
        vertex_pred: ``(N, 8, 2)`` predicted vertices (pixels of the image ``P`` maps to).
        dims_pred: ``(N, 3)`` predicted ``(l, w, h)`` (m).
        base_point: ``(N, 2)`` true base point (vertex 1) in the same pixels.
        perspective: ``(N,)`` float signs (+1 right, -1 left).
        P: ``(N, 3, 4)`` projection matrix of each object's image.
        detach_target: compute the target without gradient, as the official
            implementation did (its target came from NumPy): then no gradient
            reaches ``dims_pred`` through this loss.

    Returns:
        ``(N,)`` mean over the 16 coordinates of ``|vertex_pred - target|`` (pixels).
    """
    n = vertex_pred.shape[0]
    if (vertex_pred.shape[1:] != (8, 2) or dims_pred.shape != (n, 3) or base_point.shape != (n, 2)
            or perspective.shape != (n,) or P.shape != (n, 3, 4)):
        raise ValueError("reprojection_loss expects vertex_pred (N, 8, 2), dims_pred (N, 3), base_point (N, 2), "
                         f"perspective (N,), P (N, 3, 4); got {tuple(vertex_pred.shape)}, {tuple(dims_pred.shape)}, "
                         f"{tuple(base_point.shape)}, {tuple(perspective.shape)}, {tuple(P.shape)}")
    dtype = vertex_pred.dtype
    args = (base_point.to(dtype), perspective.to(dtype), P.to(dtype))
    if detach_target:
        with torch.no_grad():
            target = reprojected_vertices(dims_pred.detach().to(dtype), *args)
    else:
        target = reprojected_vertices(dims_pred.to(dtype), *args)
    return (vertex_pred - target).abs().mean(dim=(-2, -1))
