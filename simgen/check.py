"""``simgen check``: validate a dataset: files exist, every label reprojects, the official vertex order holds.

The checks live in :mod:`centerloc3d.io.check` (shared with ``centerloc3d
data check``); the generator's datasets are held to its exact labels
(0.01 px) and must have the train and val splits it writes.
"""
from __future__ import annotations

from centerloc3d.io.check import CheckReport, check_dataset as _check_dataset

__all__ = ["CheckReport", "check_dataset"]


def check_dataset(root, tolerance_px: float = 0.01, tolerance_m: float = 1e-3) -> CheckReport:
    """Check every annotation of a generated dataset ``root``; problems are collected, never raised."""
    return _check_dataset(root, tolerance_px=tolerance_px, tolerance_m=tolerance_m, require_splits=("train", "val"))
