"""RetinaNet-style feature pyramid (P3-P7) on the backbone's C3, C4, C5.

    lateral_i = 1x1 conv(C_i)                     i = 3, 4, 5
    M5 = lateral_5;  M4 = lateral_4 + up2(M5);  M3 = lateral_3 + up2(M4)   (nearest)
    P_i = 3x3 conv(M_i)                           i = 3, 4, 5
    P6 = 3x3 stride-2 conv(C5)                    (RetinaNet: on C5, not on P5)
    P7 = 3x3 stride-2 conv(ReLU(P6))

Shapes for input ``(B, 3, H, W)``: P3 ``(B, c, H/8, W/8)``, P4 ``H/16``, P5
``H/32``, P6 ``ceil(H/64)``, P7 ``ceil(H/128)``, all with ``c = out_channels``
(256 by default, as RetinaNet and the official code). Top-down upsampling uses
``size=`` of the finer map, so any H, W divisible by 32 works.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["RetinaFPN"]


class RetinaFPN(nn.Module):
    """``(C3, C4, C5) -> [P3, P4, P5, P6, P7]``, each with ``out_channels`` channels.

    Args:
        in_channels: ``(c3, c4, c5)`` of the backbone.
        out_channels: pyramid width (default 256).
    """

    def __init__(self, in_channels: tuple[int, int, int], out_channels: int = 256):
        super().__init__()
        c3, c4, c5 = in_channels
        self.out_channels = out_channels
        self.lateral3 = nn.Conv2d(c3, out_channels, 1)
        self.lateral4 = nn.Conv2d(c4, out_channels, 1)
        self.lateral5 = nn.Conv2d(c5, out_channels, 1)
        self.output3 = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.output4 = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.output5 = nn.Conv2d(out_channels, out_channels, 3, padding=1)
        self.p6 = nn.Conv2d(c5, out_channels, 3, stride=2, padding=1)
        self.p7 = nn.Conv2d(out_channels, out_channels, 3, stride=2, padding=1)
        for m in self.modules():  # RetinaNet / detectron2 FPN initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_uniform_(m.weight, a=1)
                nn.init.zeros_(m.bias)

    def forward(self, c3: torch.Tensor, c4: torch.Tensor, c5: torch.Tensor) -> list[torch.Tensor]:
        """``C3 (B, c3, H/8, W/8), C4 (B, c4, H/16, W/16), C5 (B, c5, H/32, W/32)`` -> ``[P3, ..., P7]``."""
        m5 = self.lateral5(c5)
        m4 = self.lateral4(c4) + F.interpolate(m5, size=c4.shape[-2:], mode="nearest")
        m3 = self.lateral3(c3) + F.interpolate(m4, size=c3.shape[-2:], mode="nearest")
        p6 = self.p6(c5)
        p7 = self.p7(F.relu(p6))
        return [self.output3(m3), self.output4(m4), self.output5(m5), p6, p7]
