"""Exponential moving average of a model's weights over the optimiser steps (``schedule.ema_decay``).

After every step ``w_avg <- d w_avg + (1 - d) w`` for every floating-point tensor of the state dict (parameters
and BatchNorm statistics alike), with the warm-up ``d = min(decay, (1 + n) / (10 + n))`` after ``n`` updates, so
the first updates follow the weights closely; integer buffers (BatchNorm's batch counter) are copied. The averaged
copy is what the trainer validates, draws, and saves as a checkpoint's ``model`` (what evaluation, prediction and
export load); the trained weights are kept beside it for resuming.
"""
from __future__ import annotations

import copy

import torch
from torch import nn

__all__ = ["WeightAverage"]


class WeightAverage:
    """The running average of ``model``'s weights (a copy in eval mode, without gradients)."""

    def __init__(self, model: nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"ema_decay must be in (0, 1), got {decay}")
        self.decay, self.updates = float(decay), 0
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)

    def factor(self) -> float:
        """The decay ``d`` the next update uses."""
        n = self.updates + 1
        return min(self.decay, (1.0 + n) / (10.0 + n))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Move the average toward ``model``'s current weights (same architecture)."""
        d = self.factor()
        self.updates += 1
        avg, cur = self.module.state_dict(), model.state_dict()
        floats = [k for k, v in avg.items() if v.dtype.is_floating_point]
        torch._foreach_lerp_([avg[k] for k in floats], [cur[k].detach() for k in floats], 1.0 - d)
        for k, v in avg.items():
            if not v.dtype.is_floating_point:
                v.copy_(cur[k])
