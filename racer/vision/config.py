"""GateNet configurations, free of torch so that the runtime can read them.

The paper's network: a 4-level U-Net with [64, 128, 256, 256] filters of 3x3, element-wise-sum
skip connections, ReLU everywhere but the sigmoid output, fed a 360x360 image (the 1200x720
frame centre-cropped to 720x720 and resized). `width` scales every filter count and
`input_size_px` the input; the "lite" configuration is sized for real time on two CPU cores.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class GateNetConfig:
    name: str
    input_size_px: int
    filters: tuple[int, int, int, int] = (64, 128, 256, 256)
    width: float = 1.0
    convs_per_level: int = 2

    def __post_init__(self) -> None:
        if self.input_size_px % 8 or self.input_size_px < 32:
            raise ValueError(f"input_size_px must be a multiple of 8 and at least 32, got {self.input_size_px}")
        if not 0 < self.width <= 4:
            raise ValueError(f"width must be in (0, 4], got {self.width}")
        if self.convs_per_level < 1:
            raise ValueError("convs_per_level must be at least 1")

    @property
    def channels(self) -> tuple[int, ...]:
        return tuple(max(4, int(round(f * self.width))) for f in self.filters)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> GateNetConfig:
        return cls(name=str(d["name"]), input_size_px=int(d["input_size_px"]), filters=tuple(int(f) for f in d["filters"]),  # type: ignore[arg-type]
                   width=float(d["width"]), convs_per_level=int(d["convs_per_level"]))


PAPER = GateNetConfig("paper", 360)
# Ours: 1/8 of the paper's filters, one convolution a level, 160 px input; about 4 ms on two
# CPU cores with onnxruntime (benches/bench_gatenet.py), which leaves room in a 60 Hz frame.
LITE = GateNetConfig("lite", 160, width=0.125, convs_per_level=1)

CONFIGS = {c.name: c for c in (PAPER, LITE)}
