"""What a checkpoint holds, without building its network (``centerloc3d info --checkpoint``).

A checkpoint of ``centerloc3d train`` is one of three kinds: a training state (``last.pt``: the optimiser's
state too, so ``--resume`` continues from it), the weights of the best epoch (``best.pt``, also what
``calibrate-sizes`` writes), or an ensemble (``centerloc3d ensemble``). The summary says which, how far it was
trained, the network and input it expects, its operating point, its size calibration and its members.
"""
from __future__ import annotations

from pathlib import Path

from .checkpoint import ENSEMBLE_KEY, is_ensemble
from .inference import input_settings, model_section, training_state


def summarise_checkpoint(path) -> dict:
    """A plain-data summary of the checkpoint at ``path`` (JSON-serialisable); errors name the file."""
    path = Path(path)
    state = training_state(path)  # memory-mapped: only the tensors' sizes are read here
    config = state["config"]
    ev = config.get("eval") or {}
    kind = "ensemble" if is_ensemble(state) else "training state" if "optimizer" in state else "weights"
    summary = {
        "path": str(path), "bytes": path.stat().st_size, "kind": kind,
        "epochs_trained": None if state.get("epoch") is None else int(state["epoch"]) + 1,
        "steps": state.get("step"), "best_val_loss": state.get("best"), "seed": config.get("seed"),
        "model": model_section(config),
        "weights": int(sum(t.numel() for t in state["model"].values())),
        "input": input_settings(config.get("data") or {}),
        "trained_on": [s.get("root") for s in (config.get("data") or {}).get("train") or [] if isinstance(s, dict)],
        "operating_point": {"predict_threshold": ev.get("predict_threshold"), "max_distance": ev.get("max_distance"),
                            "placement": ev.get("placement")},
        "size_scale": ev.get("size_scale"), "size_anchor": ev.get("size_anchor"),
        "size_calibration": None, "ensemble": None,
    }
    calibration = state.get("size_calibration")
    if calibration:
        summary["size_calibration"] = {
            "reference": calibration.get("reference"), "frames": calibration.get("frames"),
            "classes": {name: {"detected": c.get("detected"), "factors": c.get("factors"), "why": c.get("why")}
                        for name, c in (calibration.get("classes") or {}).items()}}
    if kind == "ensemble":
        record = state[ENSEMBLE_KEY]
        summary["ensemble"] = {"members": int(record["members"]), "sources": list(record.get("sources") or [])}
    return summary


def format_summary(s: dict) -> str:
    """The summary of :func:`summarise_checkpoint` as lines of text."""
    lines = [f"checkpoint: {s['path']} ({s['bytes'] / 1e6:.1f} MB)"]
    how = {"training state": "a training state: --resume continues from it",
           "weights": "the weights of one network (no optimiser state: predict, eval, export, --init-from, ensemble)",
           "ensemble": f"an ensemble of {(s['ensemble'] or {}).get('members')} networks (their head maps averaged)"}
    lines.append(f"  kind:       {how[s['kind']]}")
    if s["epochs_trained"] is not None:
        loss = "" if s["best_val_loss"] is None else f", best validation loss {s['best_val_loss']:.4f}"
        lines.append(f"  trained:    {s['epochs_trained']} epoch(s) in its run, {s['steps']} steps{loss} (seed {s['seed']})")
    model = ", ".join(f"{k} {v}" for k, v in s["model"].items()) or "the defaults"
    lines.append(f"  network:    {model}; {s['weights'] / 1e6:.2f} M values in its state dict")
    i = s["input"]
    lines.append(f"  input:      {i['input_size'][0]}x{i['input_size'][1]} ({i['resize']}), crop {i['crop']}, "
                 f"far_stretch {i['far_stretch']}")
    if s["trained_on"]:
        lines.append(f"  trained on: {', '.join(str(r) for r in s['trained_on'])}")
    op = s["operating_point"]
    reach = "the whole road" if op["max_distance"] is None else f"within {op['max_distance']} m of the camera's foot"
    lines.append(f"  predicts:   score >= {op['predict_threshold']}, boxes {reach}, placement {op['placement']}")
    if s["size_scale"]:
        factors = "; ".join(f"{name} x {', '.join(f'{f:.3f}' for f in fs)}" for name, fs in s["size_scale"].items())
        lines.append(f"  sizes:      (l, w, h) {factors} (anchor {s['size_anchor']})")
    else:
        lines.append("  sizes:      as the network decodes them (no size calibration)")
    if s["size_calibration"]:
        c = s["size_calibration"]
        lines.append(f"  calibrated: against {c['reference']} on {c['frames']}")
        for name, cls in c["classes"].items():
            lines.append(f"    {name}: {cls['detected']} detections, "
                         + (f"factors {', '.join(f'{f:.3f}' for f in cls['factors'])}" if cls["factors"] else
                            f"not scaled ({cls['why']})"))
    if s["ensemble"]:
        for k, src in enumerate(s["ensemble"]["sources"]):
            lines.append(f"    member {k}: {src.get('path')} (seed {src.get('seed')}, sha256 {str(src.get('sha256'))[:12]})")
    return "\n".join(lines)
