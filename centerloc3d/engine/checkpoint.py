"""Checkpoints: written atomically, read with ``torch.load(..., weights_only=True)``.

A checkpoint holds only tensors and plain Python values (the NumPy random
state is stored as a tensor), so the safe loader reads it.
"""
from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from ..io.files import atomic_path

#: the key of an ensemble checkpoint (``centerloc3d ensemble``: the members' weights under ``model`` as
#: ``members.<i>.<name>``; this key says how many and where they came from; :mod:`centerloc3d.engine.ensemble`)
ENSEMBLE_KEY = "ensemble"


def is_ensemble(state: dict) -> bool:
    """Whether a loaded checkpoint is an ensemble of several trained networks."""
    return ENSEMBLE_KEY in state


def rng_state() -> dict:
    """The global random states of Python, NumPy and torch."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {"python": random.getstate(), "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)),
                                                   "pos": int(pos), "has_gauss": int(has_gauss), "cached": float(cached)},
            "torch": torch.get_rng_state()}


def set_rng_state(state: dict) -> None:
    random.setstate(_tuples(state["python"]))
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    torch.set_rng_state(state["torch"])


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


#: what ``best.pt`` keeps of a training state: the weights validated and what reads them (predict, eval,
#: export, ``--init-from``, ensembles); resuming reads ``last.pt``, the only file with the optimiser's state
BEST_KEYS = ("model", "config", "epoch", "step", "best")


def best_state(state: dict) -> dict:
    """The inference part of a training state (:data:`BEST_KEYS`): a third of its size with Adam's moments left out."""
    return {k: state[k] for k in BEST_KEYS}


def save_checkpoint(path, state: dict) -> None:
    """``torch.save`` to a temporary file, then rename: a killed run never leaves a partial checkpoint."""
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path, mmap: bool = False) -> dict:
    """Load a checkpoint safely (``weights_only=True``); errors name the file.

    ``mmap``: map the file instead of reading it (tensors are read when first
    used): for inference, which needs the model's weights and config but not
    the optimizer state a training checkpoint also holds.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as exc:  # unpickling errors have many types
        raise ValueError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None


def model_state(model: torch.nn.Module) -> dict:
    """The state dict of a model, unwrapped from DistributedDataParallel."""
    return getattr(model, "module", model).state_dict()
