"""Freeze / unfreeze the backbone for the paper's two-phase schedule (frozen 60 epochs, then trained)."""
from __future__ import annotations

from torch import nn

__all__ = ["freeze_backbone", "freeze_parameters"]


def freeze_backbone(model: nn.Module, frozen: bool = True) -> nn.Module:
    """Stop (``frozen=True``) or restore (``False``) training of the backbone.

    Frozen means: every backbone parameter has ``requires_grad = False`` and its
    BatchNorm layers run in eval mode (running statistics are used and not
    updated), also after a later ``model.train()``, because the backbone's
    :meth:`~centerloc3d.model.backbone.ResNetBackbone.train` honours the flag.
    Unfreezing restores ``requires_grad`` and the BN mode of the model's current
    ``training`` state.

    Args:
        model: a :class:`~centerloc3d.model.CenterLoc3D` (its ``.backbone``) or a backbone itself.
        frozen: the new state.

    Returns:
        ``model``, for chaining.

    Note:
        Build the optimizer over all parameters (Adam skips those without a
        gradient) or rebuild it after unfreezing.
    """
    backbone = getattr(model, "backbone", model)
    spec = getattr(backbone, "backbone_spec", None)  # set by centerloc3d.model.backbone.build_backbone
    (freeze_parameters if spec is None else spec.freeze)(backbone, frozen)
    return model


def freeze_parameters(backbone: nn.Module, frozen: bool = True) -> None:
    """The default freezing rule: every parameter's ``requires_grad``, and the backbone's ``frozen`` flag
    (its ``train()`` keeps BatchNorm in eval mode while it is set)."""
    for p in backbone.parameters():
        p.requires_grad_(not frozen)
    backbone.frozen = bool(frozen)
    backbone.train(backbone.training)  # re-apply the BN rule to the current mode
