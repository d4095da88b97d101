"""GateNet configurations, free of torch so that the runtime can read them.

The paper's network: a 4-level U-Net with [64, 128, 256, 256] filters of 3x3, element-wise-sum
skip connections, ReLU everywhere but the sigmoid output, fed a 360x360 image (the 1200x720
frame centre-cropped to 720x720 and resized). `width` scales every filter count and
`input_size_px` the input; the "lite" configuration is sized for real time on two CPU cores.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


ENCODERS = ("plain", "efficientnet-lite0")
MASK_SHOWS = ("silhouette", "face")


@dataclass(frozen=True)
class GateNetConfig:
    name: str
    input_size_px: int
    filters: tuple[int, int, int, int] = (64, 128, 256, 256)
    width: float = 1.0
    # One count for every level, or four (full resolution first): the decoder's level k has as
    # many convolutions as the encoder's. Extra convolutions at the coarse levels cost little
    # time and widen what each output pixel sees.
    convs_per_level: int | tuple[int, int, int, int] = 2
    # "plain": the paper's U-Net; "efficientnet-lite0": the first five stages of an
    # ImageNet-pretrained EfficientNet-Lite0 (to 1/16 resolution) as the encoder and a light
    # decoder (racer.training.gatenet.EfficientLiteGateNet); filters and convs do not apply.
    encoder: str = "plain"
    # What the masks it was trained on mark of a gate (racer.training.dataset.mask_shows), and
    # so what it marks: "silhouette" (face and sides, data up to format 4) or "face" (the
    # face's band, format 5). Not the network's shape: the PnP reads it (racer.vision.pnp;
    # a face network still shows the silhouette's opening: PerceptionPipeline.silhouette_corners).
    mask_shows: str = "silhouette"

    def __post_init__(self) -> None:
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {', '.join(ENCODERS)}, got {self.encoder!r}")
        if self.mask_shows not in MASK_SHOWS:
            raise ValueError(f"mask_shows must be one of {', '.join(MASK_SHOWS)}, got {self.mask_shows!r}")
        if self.input_size_px % 8 or self.input_size_px < 32:
            raise ValueError(f"input_size_px must be a multiple of 8 and at least 32, got {self.input_size_px}")
        if not 0 < self.width <= 4:
            raise ValueError(f"width must be in (0, 4], got {self.width}")
        if isinstance(self.convs_per_level, int) and not isinstance(self.convs_per_level, bool):
            counts: tuple = (self.convs_per_level,)
        elif isinstance(self.convs_per_level, tuple) and len(self.convs_per_level) == 4:
            counts = self.convs_per_level
        else:
            raise ValueError(f"convs_per_level must be an int or four ints, got {self.convs_per_level!r}")
        if any(not isinstance(n, int) or n < 1 for n in counts):
            raise ValueError(f"convs_per_level must be at least 1 at every level, got {self.convs_per_level!r}")

    @property
    def convs(self) -> tuple[int, int, int, int]:
        """Convolutions at each level, full resolution first."""
        n = self.convs_per_level
        return (n, n, n, n) if isinstance(n, int) else n

    @property
    def channels(self) -> tuple[int, ...]:
        return tuple(max(4, int(round(f * self.width))) for f in self.filters)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> GateNetConfig:
        return cls(name=str(d["name"]), input_size_px=int(d["input_size_px"]), filters=tuple(int(f) for f in d["filters"]),  # type: ignore[arg-type]
                   width=float(d["width"]), convs_per_level=_counts(d["convs_per_level"]), encoder=str(d.get("encoder", "plain")),
                   mask_shows=str(d.get("mask_shows", "silhouette")))

    def weights_fit(self, other: GateNetConfig) -> bool:
        """Each weight has the same shape in both: the same network but for its name and input
        size (every configuration is fully convolutional), whatever their masks showed."""
        return replace(self, name=other.name, input_size_px=other.input_size_px, mask_shows=other.mask_shows) == other


def _counts(value: object) -> int | tuple[int, int, int, int]:
    """convs_per_level from JSON or a checkpoint: an int, or four as a list or tuple."""
    if isinstance(value, (list, tuple)):
        return tuple(int(v) for v in value)  # type: ignore[return-value]
    return int(value)  # type: ignore[arg-type]


PAPER = GateNetConfig("paper", 360)
# Ours, for two CPU cores: 160 px input; 1/8 of the paper's filters at full and half
# resolution, where every channel is costly, and more at the coarse levels (48 and 64 at 1/4 and
# 1/8), with two and three convolutions there, where they are cheap and widen what each output
# pixel sees. Version 3 (8, 16, 32, 32, one convolution a level) took 2.7-2.8 ms; this takes
# 3.8-4.1 ms (benches/bench_gatenet.py) and grew from it (racer.training.gatenet.grow_from).
LITE = GateNetConfig("lite", 160, filters=(8, 16, 48, 64), width=1.0, convs_per_level=(1, 1, 2, 3))

# Ours: the lite input with a pretrained encoder, for what ImageNet features bring across the
# reality gap (issue 13).
LITE_EFFNET = GateNetConfig("lite-effnet", 160, encoder="efficientnet-lite0")

# Ours: the same network fed 224 px, for small far gates and corners finer than the 160 px
# output's 4.5 frame pixels (the encoder is fully convolutional: lite-effnet's weights start it).
LITE_EFFNET_224 = GateNetConfig("lite-effnet-224", 224, encoder="efficientnet-lite0")

# Ours: fed 288 px, an output pixel 2.5 frame pixels, for corners nearer the 3 px asked of them.
LITE_EFFNET_288 = GateNetConfig("lite-effnet-288", 288, encoder="efficientnet-lite0")

CONFIGS = {c.name: c for c in (PAPER, LITE, LITE_EFFNET, LITE_EFFNET_224, LITE_EFFNET_288)}
