"""Load a torchvision-format ResNet ``state_dict`` from a local file into the backbone.

No weights are downloaded: ``path`` is a file written by ``torch.save`` of a
``torchvision.models.resnet*().state_dict()`` (for example the official
``resnet50-0676ba61.pth``). It is read with
``torch.load(path, map_location="cpu", weights_only=True)``. A checkpoint
wrapping the mapping under ``"state_dict"`` or ``"model"`` is unwrapped, and a
``"module."`` (DataParallel) or ``"backbone."`` prefix is stripped.
"""
from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from pathlib import Path

import torch
from torch import nn

__all__ = ["LoadReport", "load_backbone_weights"]

_IGNORED_PREFIXES = ("fc.",)  # the classifier is not part of the backbone (a backbone's spec may say otherwise)


@dataclasses.dataclass(frozen=True)
class LoadReport:
    """What :func:`load_backbone_weights` did (all tuples of state_dict key names).

    loaded: keys copied into the backbone.
    missing: backbone keys the file lacks (they keep their current values).
    unexpected: file keys the backbone does not have (not loaded).
    ignored: file keys skipped on purpose (``fc.*``).
    """

    path: str
    loaded: tuple[str, ...]
    missing: tuple[str, ...]
    unexpected: tuple[str, ...]
    ignored: tuple[str, ...]

    def summary(self) -> str:
        """One line, e.g. ``'x.pth: loaded 320 tensors, 0 missing, 0 unexpected, 2 ignored (fc.*)'``."""
        text = (f"{self.path}: loaded {len(self.loaded)} tensors, {len(self.missing)} missing, "
                f"{len(self.unexpected)} unexpected, {len(self.ignored)} ignored (fc.*)")
        if self.missing:
            text += f"; missing: {_preview(self.missing)}"
        if self.unexpected:
            text += f"; unexpected: {_preview(self.unexpected)}"
        return text


def _preview(keys, n: int = 6) -> str:
    keys = list(keys)
    return ", ".join(keys[:n]) + (f", ... ({len(keys) - n} more)" if len(keys) > n else "")


def _unwrap(obj, path: Path) -> dict[str, torch.Tensor]:
    if isinstance(obj, Mapping):
        for wrapper in ("state_dict", "model"):
            if wrapper in obj and isinstance(obj[wrapper], Mapping):
                obj = obj[wrapper]
                break
    if not isinstance(obj, Mapping) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ValueError(f"{path}: not a state_dict (expected a mapping of names to tensors, got {type(obj).__name__})")
    out = {}
    for key, value in obj.items():
        for prefix in ("module.", "backbone."):
            if key.startswith(prefix):
                key = key[len(prefix):]
        out[key] = value
    return out


def load_backbone_weights(model_or_backbone: nn.Module, path) -> LoadReport:
    """Copy a torchvision ResNet ``state_dict`` stored at ``path`` into a backbone.

    Args:
        model_or_backbone: a :class:`~centerloc3d.model.CenterLoc3D` (its ``.backbone`` is used)
            or a :class:`~centerloc3d.model.backbone.ResNetBackbone`.
        path: local file written by ``torch.save(state_dict)``.

    Returns:
        :class:`LoadReport`. Missing or unexpected keys are also reported with
        :func:`warnings.warn` (``num_batches_tracked`` alone missing, as in
        pre-1.0 torchvision files, is not worth a warning).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError (message names the file): the file is not a state_dict, a
            tensor's shape differs from the backbone's, or no key matched
            (wrong architecture or not a ResNet file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"backbone weights file not found: {path}")
    backbone = getattr(model_or_backbone, "backbone", model_or_backbone)
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle errors, non-torch files, disallowed globals
        raise ValueError(f"{path}: cannot be read as a torch state_dict ({type(exc).__name__}: {exc})") from None
    file_sd = _unwrap(raw, path)
    own_sd = backbone.state_dict()

    prefixes = getattr(getattr(backbone, "backbone_spec", None), "ignored_prefixes", _IGNORED_PREFIXES)
    ignored = tuple(k for k in file_sd if k.startswith(prefixes))
    candidate = {k: v for k, v in file_sd.items() if not k.startswith(prefixes)}
    matched = [k for k in candidate if k in own_sd]
    unexpected = tuple(k for k in candidate if k not in own_sd)
    missing = tuple(k for k in own_sd if k not in candidate)

    mismatched = [f"{k}: file {tuple(candidate[k].shape)} vs model {tuple(own_sd[k].shape)}"
                  for k in matched if candidate[k].shape != own_sd[k].shape]
    if mismatched:
        raise ValueError(f"{path}: {len(mismatched)} tensor shape(s) do not match the backbone "
                         f"(wrong ResNet depth?): {_preview(mismatched, 4)}")
    if not matched:
        raise ValueError(f"{path}: no key matches the backbone ({len(file_sd)} keys in the file, "
                         f"e.g. {_preview(list(file_sd), 4) or 'none'}); expected torchvision ResNet names "
                         f"such as conv1.weight, layer1.0.conv1.weight")

    with torch.no_grad():
        for k in matched:
            own_sd[k].copy_(candidate[k])  # state_dict tensors share storage with the module
    report = LoadReport(str(path), tuple(matched), missing, unexpected, ignored)
    serious_missing = [k for k in missing if not k.endswith("num_batches_tracked")]
    if serious_missing or unexpected:
        warnings.warn(f"load_backbone_weights: {report.summary()}", stacklevel=2)
    return report
