"""Input checks shared by the metrics (messages show the received shape)."""
from __future__ import annotations

import numpy as np


def as_rows(x, width: int, name: str, allow_empty: bool = True) -> np.ndarray:
    """``x`` as a float64 ``(N, width)`` array; an empty input of any shape becomes ``(0, width)``.

    A single row ``(width,)`` is *not* promoted (ambiguous for a pairwise metric); pass ``(1, width)``.
    """
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0 and allow_empty:
        return a.reshape(0, width)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got non-finite values in rows {np.flatnonzero(~np.all(np.isfinite(a), 1))[:5].tolist()}")
    return a


def as_vector(x, name: str, n: int | None = None) -> np.ndarray:
    """``x`` as a 1-D array (dtype kept), optionally of length ``n``."""
    a = np.asarray(x)
    if a.size == 0:
        a = a.reshape(0)
    if a.ndim != 1 or (n is not None and len(a) != n):
        want = f"({n},)" if n is not None else "(N,)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def check_nonnegative(a: np.ndarray, cols, name: str) -> None:
    """Raise when a column in ``cols`` of ``a`` holds a negative value (sizes)."""
    bad = np.any(a[:, cols] < 0, axis=1)
    if np.any(bad):
        raise ValueError(f"{name}: sizes must be >= 0, got negative sizes in rows {np.flatnonzero(bad)[:5].tolist()}")
