"""Several CenterLoc3D networks of one architecture run as one: their head maps averaged.

    ensemble = CenterLoc3DEnsemble([model_a, model_b])  # the same architecture (CenterLoc3D.from_config of one section)
    out = ensemble(images)                                # out[k] = (model_a(images)[k] + model_b(images)[k]) / 2

Every map is the members' arithmetic mean, cell by cell: the heatmap's probabilities, the offsets, the vertex
positions, the sizes (and the ``base`` offsets). Peaks are found on the mean heatmap (the decoding's 3x3 max-pool
of the mean, not a mean of the members' pools), so a vehicle that every member sees at the same cell gives one
detection whose every quantity is the members' mean, and one that only some see gives a weaker one. This is
CenterNet's flip-test averaging applied across independently trained networks (a "deep ensemble"): it reduces
the spread between training draws (seeds, kernels, float rounding), at the cost of one forward pass per member.
"""
from __future__ import annotations

import torch
from torch import nn

__all__ = ["CenterLoc3DEnsemble"]


class CenterLoc3DEnsemble(nn.Module):
    """The mean of ``members``' outputs (a sequence of at least 2 :class:`~centerloc3d.model.CenterLoc3D` of the
    same architecture: the same output maps, shapes and channels). ``heads`` is the first member's (what the ONNX
    export reads the optional outputs from)."""

    def __init__(self, members):
        super().__init__()
        members = list(members)
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        self.members = nn.ModuleList(members)

    @property
    def heads(self):
        return self.members[0].heads

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """``images (B, 3, H, W)`` -> the members' mean of each output map (``heatmap``, ``offset``, ...)."""
        outputs = [member(images) for member in self.members]
        keys = set(outputs[0])
        for i, out in enumerate(outputs[1:], 1):
            if set(out) != keys:
                raise ValueError(f"ensemble member {i} outputs {sorted(out)}, member 0 {sorted(keys)}: "
                                 f"the members must share one architecture")
        return {k: torch.stack([out[k] for out in outputs]).mean(dim=0) for k in outputs[0]}
