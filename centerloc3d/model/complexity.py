"""Parameter and multiply-accumulate counts, without external tools.

:func:`count_macs` runs one forward pass on zeros and sums, per leaf
``Conv2d`` / ``ConvTranspose2d`` / ``Linear`` call:

    Conv2d           out_elements * (in_channels / groups) * kh * kw
    ConvTranspose2d  in_elements  * (out_channels / groups) * kh * kw
    Linear           out_elements * in_features

(biases, BN, activations, pooling and interpolation are not counted: <1 % here).
:func:`count_macs_by_part` groups the same counts by top-level submodule.
Measured with ``.venv/bin/python scripts/bench_model.py --table-only`` (add
``--upsample bilinear`` for the figures in brackets; ResNet-50, 512x512, 3 classes):

    part        parameters   MACs (deconv default)
    backbone    23.508 M     21.353 G
    FPN          7.997 M      4.422 G
    fusion       3.280 M      3.456 G    (upsample="bilinear": 0.738 M, 0.805 G)
    heads        0.150 M      2.441 G
    total       34.936 M     31.672 G    (upsample="bilinear": 32.393 M, 29.021 G)
    paper       34.95 M      28.61 G

The parameter count is the paper's (-0.04 %; the official code's heads, with a
BN and a 3x3 last conv, add the remaining 13 k). The paper's 28.61 G is that
network *without* its transposed convolutions (31.672 - 3.456 = 28.216 G, plus
~0.2 G for the official 3x3 last head convs, plus bias/BN terms): the tool it
used (``torchstat``, imported by the official code) has no ConvTranspose2d
case in its FLOPs counter and counts 0 for it. Counting every conv,
the faithful network has 31.67 G MACs (+10.7 %); ``count_macs(...,
exclude=(nn.ConvTranspose2d,))`` reproduces the paper's way (28.22 G, -1.4 %).
"""
from __future__ import annotations

import torch
from torch import nn

__all__ = ["count_parameters", "count_macs", "count_macs_by_part"]


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    """Number of parameter elements (buffers such as BN statistics excluded)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


def count_macs(model: nn.Module, input_size=(512, 512), batch: int = 1, per_module: bool = False,
               exclude: tuple[type, ...] = ()):
    """Multiply-accumulates of one forward pass on ``(batch, 3, *input_size)`` zeros.

    Args:
        exclude: layer types not to count (e.g. ``(nn.ConvTranspose2d,)`` as torchstat).

    Returns:
        int total, or with ``per_module=True`` ``(total, {module name: macs})``.
    """
    counts: dict[str, int] = {}
    hooks = []

    def make_hook(name):
        def hook(module, inputs, output):
            if isinstance(module, nn.Conv2d):
                k = module.in_channels // module.groups * module.kernel_size[0] * module.kernel_size[1]
                n = output.numel() * k
            elif isinstance(module, nn.ConvTranspose2d):
                k = module.out_channels // module.groups * module.kernel_size[0] * module.kernel_size[1]
                n = inputs[0].numel() * k
            else:  # Linear
                n = output.numel() * module.in_features
            counts[name] = counts.get(name, 0) + int(n)
        return hook

    for name, module in model.named_modules():
        if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)) and not isinstance(module, exclude):
            hooks.append(module.register_forward_hook(make_hook(name)))
    was_training = model.training
    try:
        param = next(model.parameters(), None)
        device = param.device if param is not None else torch.device("cpu")
        model.eval()
        with torch.no_grad():
            model(torch.zeros(batch, 3, *input_size, device=device))
    finally:
        for h in hooks:
            h.remove()
        model.train(was_training)
    total = sum(counts.values())
    return (total, counts) if per_module else total


def count_macs_by_part(model: nn.Module, input_size=(512, 512), batch: int = 1,
                       parts: tuple[str, ...] = ("backbone", "fpn", "fusion", "heads"),
                       exclude: tuple[type, ...] = ()) -> dict[str, int]:
    """:func:`count_macs` (same forward pass and hooks) split by top-level submodule.

    Args:
        parts: names of direct children of ``model`` (``CenterLoc3D``: backbone,
            fpn, fusion, heads).

    Returns:
        ``{part: macs}`` in the order of ``parts``, plus ``"other"`` when some counted
        layer lies in none of them, so the values always sum to :func:`count_macs`'s total.

    Raises:
        ValueError: a name in ``parts`` is not a direct child of ``model``.
    """
    children = dict(model.named_children())
    missing = [p for p in parts if p not in children]
    if missing:
        raise ValueError(f"count_macs_by_part: {', '.join(map(repr, missing))} not a top-level submodule "
                         f"(have: {', '.join(children) or 'none'})")
    _, per_module = count_macs(model, input_size, batch, per_module=True, exclude=exclude)
    by_part = dict.fromkeys(parts, 0)
    other = 0
    for name, n in per_module.items():
        top = name.split(".", 1)[0]
        if top in by_part:
            by_part[top] += n
        else:
            other += n
    if other:
        by_part["other"] = other
    return by_part
