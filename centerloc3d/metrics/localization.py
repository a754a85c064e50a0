"""Localisation and dimension precision / error of matched vehicles (paper section 5.2).

For matched detection/truth pairs (one row each):

- ``P_loc = 1 - (|x_p - x_g| / (D_rx / 2) + |y_p - y_g| / (D_ry / 2))`` (a
  fraction; the paper prints it x 100 %), with ``D_ry`` the length of the
  observed road region along the road (y) and ``D_rx`` its width across it (x);
- ``E_loc = |x_p - x_g| + |y_p - y_g|`` (m); z is not part of either;
- ``P_dim = 1 - sum_{k in l, w, h} |k_p - k_g| / k_g``, ``E_dim = sum |k_p - k_g|`` (m).

The precisions can be negative for very poor predictions; they are not clipped.
"""
from __future__ import annotations

import numpy as np

from ._checks import as_rows


def _pair(pred, true, width: int, names=("pred", "true")):
    p, t = as_rows(pred, width, names[0]), as_rows(true, width, names[1])
    if p.shape != t.shape:
        raise ValueError(f"{names[0]} and {names[1]} must have the same shape, got {p.shape} and {t.shape}")
    return p, t


def region_array(region, n: int) -> np.ndarray:
    """``(D_ry, D_rx)`` or ``(N, 2)`` per row -> ``(N, 2)``, all > 0."""
    r = np.asarray(region, dtype=np.float64)
    if r.shape == (2,):
        r = np.broadcast_to(r, (n, 2))
    if r.shape != (n, 2):
        raise ValueError(f"region must be (D_ry, D_rx) or have shape ({n}, 2), got {r.shape}")
    if not np.all(np.isfinite(r) & (r > 0)):
        raise ValueError(f"region sizes (D_ry, D_rx) must be finite and > 0, got {r[~np.all(r > 0, 1)][:3].tolist()}")
    return r


def localization_abs_errors(pred_xyz, true_xyz) -> np.ndarray:
    """Per-axis absolute position errors ``|x_p - x_g|, |y_p - y_g|, |z_p - z_g|``.

    Args:
        pred_xyz, true_xyz: ``(N, 3)`` centres (m).

    Returns:
        ``(N, 3)`` (m).
    """
    p, t = _pair(pred_xyz, true_xyz, 3, ("pred_xyz", "true_xyz"))
    return np.abs(p - t)


def localization_error(pred_xyz, true_xyz) -> np.ndarray:
    """E_loc: ``|x_p - x_g| + |y_p - y_g|`` per pair.

    Args:
        pred_xyz, true_xyz: ``(N, 3)`` centres (m).

    Returns:
        ``(N,)`` (m).
    """
    return localization_abs_errors(pred_xyz, true_xyz)[:, :2].sum(1)


def localization_precision(pred_xyz, true_xyz, region) -> np.ndarray:
    """P_loc as a fraction: ``1 - (|dx| / (D_rx / 2) + |dy| / (D_ry / 2))``.

    Args:
        pred_xyz, true_xyz: ``(N, 3)`` centres (m).
        region: ``(D_ry, D_rx)`` (m, along and across the road, > 0), or ``(N, 2)`` per pair.

    Returns:
        ``(N,)`` fractions (1 = exact).
    """
    err = localization_abs_errors(pred_xyz, true_xyz)
    r = region_array(region, len(err))
    return 1.0 - (err[:, 0] / (0.5 * r[:, 1]) + err[:, 1] / (0.5 * r[:, 0]))


def _dims(pred_lwh, true_lwh):
    p, t = _pair(pred_lwh, true_lwh, 3, ("pred_lwh", "true_lwh"))
    if np.any(t <= 0):
        raise ValueError(f"true_lwh must be > 0, got {t[~np.all(t > 0, 1)][:3].tolist()}")
    return p, t


def dimension_abs_errors(pred_lwh, true_lwh) -> np.ndarray:
    """Per-dimension absolute errors ``|l_p - l_g|, |w_p - w_g|, |h_p - h_g|``.

    Args:
        pred_lwh, true_lwh: ``(N, 3)`` (m).

    Returns:
        ``(N, 3)`` (m).
    """
    p, t = _dims(pred_lwh, true_lwh)
    return np.abs(p - t)


def dimension_error(pred_lwh, true_lwh) -> np.ndarray:
    """E_dim: ``sum_{l, w, h} |k_p - k_g|`` per pair; ``(N, 3)`` -> ``(N,)`` (m)."""
    return dimension_abs_errors(pred_lwh, true_lwh).sum(1)


def dimension_precision(pred_lwh, true_lwh) -> np.ndarray:
    """P_dim as a fraction: ``1 - sum_{l, w, h} |k_p - k_g| / k_g``; ``(N, 3)`` -> ``(N,)``."""
    p, t = _dims(pred_lwh, true_lwh)
    return 1.0 - np.sum(np.abs(p - t) / t, axis=1)
