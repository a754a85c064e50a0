"""Exponential moving average of a model's weights over the optimiser steps (``schedule.ema_decay``).

torch's :class:`~torch.optim.swa_utils.AveragedModel` keeps the average (parameters and buffers, BatchNorm
statistics included: ``use_buffers``); its first update copies the weights, each later one moves the average by
``w_avg <- d w_avg + (1 - d) w`` with the warm-up ``d = min(decay, (1 + n) / (10 + n))`` after ``n`` updates, so the
early updates follow the weights closely; integer buffers (BatchNorm's batch counter) are copied. The averaged
copy is what the trainer validates, draws, and saves as a checkpoint's ``model`` (what evaluation, prediction and
export load); the trained weights are kept beside it for resuming.
"""
from __future__ import annotations

import torch
from torch import nn
from torch.optim.swa_utils import AveragedModel

__all__ = ["WeightAverage"]


def _warm_up_decay(decay: float, n: int) -> float:
    """The factor ``d`` of the update after ``n`` updates (``n >= 1``; the first update is a copy)."""
    return min(decay, (1.0 + n) / (10.0 + n))


class WeightAverage:
    """The running average of ``model``'s weights: ``module`` (a copy without gradients), ``updates`` (count)."""

    def __init__(self, model: nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"ema_decay must be in (0, 1), got {decay}")
        self.decay = float(decay)
        self.averaged = AveragedModel(model, multi_avg_fn=self._lerp, use_buffers=True)
        for p in self.averaged.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def _lerp(self, averaged: list[torch.Tensor], current: list[torch.Tensor], n: torch.Tensor) -> None:
        """AveragedModel's ``multi_avg_fn``: one group of tensors of one dtype."""
        if averaged[0].dtype.is_floating_point:
            torch._foreach_lerp_(averaged, current, 1.0 - _warm_up_decay(self.decay, int(n)))
        else:
            torch._foreach_copy_(averaged, current)

    @property
    def module(self) -> nn.Module:
        return self.averaged.module

    @property
    def updates(self) -> int:
        return int(self.averaged.n_averaged)

    @updates.setter
    def updates(self, n: int) -> None:
        self.averaged.n_averaged.fill_(int(n))

    def factor(self) -> float:
        """The decay ``d`` the next update uses (0 for the first: a copy)."""
        return 0.0 if self.updates == 0 else _warm_up_decay(self.decay, self.updates)

    def update(self, model: nn.Module) -> None:
        """Move the average toward ``model``'s current weights (same architecture)."""
        self.averaged.update_parameters(model)
