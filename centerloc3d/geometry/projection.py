"""Projection and back-projection with a 3x4 matrix: the one set of formulas.

Every function here is written once and works on both NumPy arrays and torch
tensors (duck-typed; this module imports neither torch nor pyrender), so the
losses and the data pipeline use exactly the formulas the camera model uses.

Shapes: ``P`` is ``(..., 3, 4)``, points are ``(..., N, 3)`` or ``(..., N, 2)``;
leading dimensions broadcast. Units: pixels and metres.
"""
from __future__ import annotations

import sys

import numpy as np


def array_module(x):
    """The array library of ``x``: ``numpy`` or ``torch`` (already imported by the caller)."""
    module = type(x).__module__.split(".")[0]
    if module == "torch":
        return sys.modules["torch"]
    return np


def _entry(P, i: int, j: int):
    """Entry ``p_ij`` (0-based) of ``P (..., 3, 4)`` shaped ``(..., 1)`` to broadcast over points."""
    return P[..., i, j][..., None]


def project_points(P, points, return_depth: bool = False):
    """Project world points to pixels.

    Args:
        P: ``(..., 3, 4)`` world-to-image matrix.
        points: ``(..., N, 3)`` world points (metres).
        return_depth: also return the projective depth ``s`` (``> 0`` in front
            of the camera for a matrix with a positive-determinant left block).

    Returns:
        ``(..., N, 2)`` pixel coordinates (and ``(..., N)`` depths).
    """
    if points.shape[-1] != 3 or P.shape[-2:] != (3, 4):
        raise ValueError(f"project_points expects P (..., 3, 4) and points (..., N, 3); got {tuple(P.shape)} and {tuple(points.shape)}")
    xp = array_module(points)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    s = _entry(P, 2, 0) * x + _entry(P, 2, 1) * y + _entry(P, 2, 2) * z + _entry(P, 2, 3)
    u = (_entry(P, 0, 0) * x + _entry(P, 0, 1) * y + _entry(P, 0, 2) * z + _entry(P, 0, 3)) / s
    v = (_entry(P, 1, 0) * x + _entry(P, 1, 1) * y + _entry(P, 1, 2) * z + _entry(P, 1, 3)) / s
    uv = xp.stack([u, v], -1)
    return (uv, s) if return_depth else uv


def backproject_points(P, uv, z, return_depth: bool = False):
    """Back-project pixels onto the horizontal plane at height ``z`` (paper eq. 6).

    Args:
        P: ``(..., 3, 4)`` world-to-image matrix.
        uv: ``(..., N, 2)`` pixel coordinates.
        z: plane height in metres: a scalar or an array broadcasting to ``(..., N)``.
        return_depth: also return the projective depth of the solution; a
            point at or beyond the horizon gives a depth ``<= 0`` (the
            solution then lies behind the camera and must not be used).

    Returns:
        ``(..., N, 3)`` world points (and ``(..., N)`` depths).
    """
    if uv.shape[-1] != 2 or P.shape[-2:] != (3, 4):
        raise ValueError(f"backproject_points expects P (..., 3, 4) and uv (..., N, 2); got {tuple(P.shape)} and {tuple(uv.shape)}")
    xp = array_module(uv)
    u, v = uv[..., 0], uv[..., 1]
    p = {(i, j): _entry(P, i, j) for i in range(3) for j in range(4)}
    b1 = u * (p[2, 2] * z + p[2, 3]) - (p[0, 2] * z + p[0, 3])
    b2 = v * (p[2, 2] * z + p[2, 3]) - (p[1, 2] * z + p[1, 3])
    a11, a12 = p[0, 0] - p[2, 0] * u, p[0, 1] - p[2, 1] * u
    a21, a22 = p[1, 0] - p[2, 0] * v, p[1, 1] - p[2, 1] * v
    d = a11 * a22 - a12 * a21
    x = (b1 * a22 - b2 * a12) / d
    y = (-b1 * a21 + b2 * a11) / d
    zz = z + 0 * x
    world = xp.stack([x, y, zz], -1)
    if not return_depth:
        return world
    s = p[2, 0] * x + p[2, 1] * y + p[2, 2] * zz + p[2, 3]
    return world, s


def transform_projection(A, P):
    """The matrix of a camera after an image transform: ``A (..., 3, 3) @ P (..., 3, 4)``.

    Any resize, letterbox, crop, flip or perspective warp of the image maps
    pixel ``x`` to ``A x`` (homogeneous); the projection becomes ``A P``.
    """
    return A @ P
