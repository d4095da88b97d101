"""GateNet in torch (training and export only; flying runs the ONNX export)."""

from __future__ import annotations

import torch
from torch import nn

from racer.vision.config import GateNetConfig


def _block(c_in: int, c_out: int, n: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for k in range(n):
        layers += [nn.Conv2d(c_in if k == 0 else c_out, c_out, 3, padding=1), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class GateNet(nn.Module):
    """U-Net with element-wise-sum skips: encoder levels at full, 1/2, 1/4 and 1/8 resolution;
    the decoder upsamples, maps to the skip's channels, adds the skip and convolves."""

    def __init__(self, config: GateNetConfig) -> None:
        super().__init__()
        self.config = config
        ch = config.channels
        n = config.convs_per_level
        self.enc = nn.ModuleList([_block(3 if k == 0 else ch[k - 1], ch[k], n) for k in range(4)])
        self.pool = nn.MaxPool2d(2)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.lateral = nn.ModuleList([nn.Sequential(nn.Conv2d(ch[k + 1], ch[k], 3, padding=1), nn.ReLU(inplace=True)) for k in range(3)])
        self.dec = nn.ModuleList([_block(ch[k], ch[k], n) for k in range(3)])
        self.head = nn.Conv2d(ch[0], 1, 1)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for k, enc in enumerate(self.enc):
            x = enc(x if k == 0 else self.pool(x))
            skips.append(x)
        x = skips[3]
        for k in (2, 1, 0):
            x = self.dec[k](self.lateral[k](self.up(x)) + skips[k])
        return self.head(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3, S, S) RGB in [0, 1] to (N, 1, S, S) gate probability."""
        return torch.sigmoid(self.logits(x))


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
