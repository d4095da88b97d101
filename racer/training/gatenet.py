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
        n = config.convs
        self.enc = nn.ModuleList([_block(3 if k == 0 else ch[k - 1], ch[k], n[k]) for k in range(4)])
        self.pool = nn.MaxPool2d(2)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.lateral = nn.ModuleList([nn.Sequential(nn.Conv2d(ch[k + 1], ch[k], 3, padding=1), nn.ReLU(inplace=True)) for k in range(3)])
        self.dec = nn.ModuleList([_block(ch[k], ch[k], n[k]) for k in range(3)])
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


def grow_from(model: GateNet, state: dict[str, torch.Tensor], old: GateNetConfig) -> int:
    """Loads the weights of a smaller network (config `old`: as many or fewer channels and
    convolutions at every level, the same input size) into `model` so that it computes exactly
    what the old one did, and fine-tuning starts from there:
    - a convolution `old` lacks starts as the identity (Dirac kernel, zero bias); it follows a
      ReLU, so its input is non-negative and passes unchanged;
    - a new channel keeps its fresh random weights, and every old channel's weights from a new
      input channel are zero, so new channels reach no old one until training moves them.
    Returns how many convolutions were added."""
    new = model.config
    if old.input_size_px != new.input_size_px:
        raise ValueError(f"cannot grow {old.name!r} into {new.name!r}: input sizes differ")
    if any(a > b for a, b in zip(old.channels, new.channels)):
        raise ValueError(f"cannot grow {old.name!r} into {new.name!r}: it would lose channels")
    if any(a > b for a, b in zip(old.convs, new.convs)):
        raise ValueError(f"cannot grow {old.name!r} into {new.name!r}: it would lose convolutions")
    own = model.state_dict()  # shares the parameters' storage: writing it writes the model
    unknown = [k for k in state if k not in own]
    if unknown:
        raise ValueError(f"cannot grow {old.name!r} into {new.name!r}: weights {unknown[:3]} have no place")
    added = 0
    with torch.no_grad():
        for k, t in own.items():
            if k not in state:
                if k.endswith(".weight"):
                    nn.init.dirac_(t)
                    added += 1
                else:
                    t.zero_()
                continue
            v = state[k]
            if t.dim() == 4:
                t[: v.shape[0], v.shape[1] :] = 0.0
                t[: v.shape[0], : v.shape[1]] = v
            else:
                t[: v.shape[0]] = v
    return added


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
