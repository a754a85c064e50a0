"""Ensemble checkpoints (``centerloc3d ensemble``): several trained checkpoints of one architecture saved as one.

An ensemble checkpoint is a checkpoint like any other to everything that runs a model (``predict``, ``eval``,
``pseudo-label``, ``calibrate-sizes``, ``export``, the Python :class:`~centerloc3d.engine.inference.Predictor`): its
network is a :class:`~centerloc3d.model.ensemble.CenterLoc3DEnsemble` whose head maps are the members' mean. It
holds

- ``model``: the members' weights, ``members.<i>.<name>`` (the ensemble module's state dict);
- ``config``: the first member's training config (input, decoding, operating point), with ``eval.size_scale`` the
  members' mean factors (:func:`mean_size_scale`);
- ``ensemble``: ``{"members": N, "sources": [{"path", "sha256", "seed"}, ...]}``, where each member came from.

The members must agree on what makes their maps comparable: the ``model`` section (the architecture) and the
input (``data.input_size``, ``resize``, ``crop``, ``far_stretch``); anything else (the eval section's operating
point, for instance) is the first member's. An ensemble cannot be trained further (``--init-from`` refuses it):
fine-tune the members and build the ensemble again.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..constants import CLASS_NAMES
from ..decode import size_scale_matrix
from ..io.files import file_digest
from .checkpoint import ENSEMBLE_KEY, is_ensemble, save_checkpoint
from .inference import input_settings, model_section, training_state

__all__ = ["mean_size_scale", "write_ensemble"]


def mean_size_scale(scales, class_names=CLASS_NAMES) -> dict | None:
    """The members' mean size calibration: per class, the mean of each member's ``(l, w, h)`` factors, a member
    without one for the class counting as ``(1, 1, 1)``; None when no member is calibrated.

    ``scales``: one ``eval.size_scale`` per member (``{class: (l, w, h)}`` or None). The mean factor multiplies the
    mean of the members' sizes, which is the mean of their calibrated sizes where their sizes agree; to measure
    the ensemble's own sizes, run ``centerloc3d calibrate-sizes`` on the ensemble.
    """
    matrices = [size_scale_matrix(s, class_names) for s in scales]
    calibrated = {name for s in scales if s for name in s}
    if not calibrated:
        return None
    mean = np.mean([np.ones((len(class_names), 3)) if m is None else m for m in matrices], axis=0)
    return {name: [float(v) for v in mean[i]] for i, name in enumerate(class_names) if name in calibrated}


def _check_members(paths: list[Path], states: list[dict]) -> None:
    """Every member a plain training checkpoint of the first's architecture and input; errors name file and key."""
    first_model, first_input = model_section(states[0]["config"]), input_settings(states[0]["config"].get("data", {}))
    first_anchor = states[0]["config"].get("eval", {}).get("size_anchor", "bottom")
    for path, state in zip(paths, states):
        if is_ensemble(state):
            raise ValueError(f"{path}: already an ensemble ({state[ENSEMBLE_KEY]['members']} members): "
                             f"pass its members' checkpoints instead")
    for path, state in zip(paths[1:], states[1:]):
        cfg = state["config"]
        model = model_section(cfg)
        for key in sorted(set(model) | set(first_model)):
            if model.get(key) != first_model.get(key):
                raise ValueError(f"{path}: model.{key} is {model.get(key)!r}, {paths[0]} has {first_model.get(key)!r}: "
                                 f"an ensemble's members share one architecture")
        inputs = input_settings(cfg.get("data", {}))
        for key, value in inputs.items():
            if value != first_input[key]:
                raise ValueError(f"{path}: data.{key} is {value!r}, {paths[0]} has {first_input[key]!r}: an "
                                 f"ensemble's members see one input")
        anchor = cfg.get("eval", {}).get("size_anchor", "bottom")
        if cfg.get("eval", {}).get("size_scale") and anchor != first_anchor:
            raise ValueError(f"{path}: eval.size_anchor is {anchor!r}, {paths[0]} has {first_anchor!r}: the mean size "
                             f"calibration needs one anchor")


def write_ensemble(checkpoints, out) -> dict:
    """Write the ensemble of ``checkpoints`` (at least 2 paths of ``centerloc3d train`` checkpoints) to ``out``
    (atomically; may not be one of them) and return its ``ensemble`` record."""
    paths = [Path(c) for c in checkpoints]
    if len(paths) < 2:
        raise ValueError(f"an ensemble needs at least 2 checkpoints, got {len(paths)}")
    out = Path(out)
    if any(out.resolve() == p.resolve() for p in paths if p.exists()):
        raise ValueError(f"--out {out}: is one of the members; write the ensemble to another file")
    states = [training_state(p) for p in paths]
    _check_members(paths, states)
    config = dict(states[0]["config"])
    config["eval"] = dict(config.get("eval") or {})
    config["eval"]["size_scale"] = mean_size_scale([s["config"].get("eval", {}).get("size_scale") for s in states])
    record = {"members": len(paths),
              "sources": [{"path": str(p), "sha256": file_digest(p), "seed": s["config"].get("seed")}
                          for p, s in zip(paths, states)]}
    weights = {f"members.{i}.{name}": tensor for i, s in enumerate(states) for name, tensor in s["model"].items()}
    save_checkpoint(out, {"model": weights, "config": config, ENSEMBLE_KEY: record})
    return record
