"""`racer quantize`: a GateNet ONNX model to int8 for the CPU.

onnxruntime's static quantisation in the QOperator format (QLinearConv and friends; weights
int8 per output channel, activations uint8), calibrated on frames of a rendered data set's
training split, pre-processed exactly as the flight feeds GateNet. EfficientNet-Lite was made
for this (ReLU6, no squeeze-excite); on one core with AVX512-VNNI it runs in about half the
float model's time. The file keeps the float model's configuration, says what it is
(`racer.gatenet.quantized`) and carries the checksum of its own weights, as every load checks.
TensorRT takes QDQ graphs, not QOperator ones: a GPU keeps the float model
(racer/vision/runtime.py, GateNetRuntime with no model path).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from racer.errors import RacerError
from racer.training.dataset import iter_pairs, list_pairs
from racer.vision.preprocess import to_network
from racer.vision.runtime import QUANTIZED_KEY, WEIGHTS_DIGEST_KEY, GateNetRuntime, weights_digest

CALIBRATION_FRAMES = 256  # ours: frames spread evenly over the training split; more changed nothing on validation


class QuantizeError(RacerError):
    """The model or the calibration data cannot make an int8 model."""


@dataclass(frozen=True)
class QuantizeResult:
    out_path: Path
    frames: int
    bytes_in: int
    bytes_out: int


def calibration_inputs(data: Path, size_px: int, n_frames: int = CALIBRATION_FRAMES) -> list[np.ndarray]:
    """`n_frames` network inputs from the training split of a rendered data set, spread evenly
    over it (every environment and block), as the flight pre-processes a frame."""
    if not (Path(data) / "dataset.json").is_file():  # a folder of images/ and masks/ (the real gates') is evaluation only
        raise QuantizeError(f"{data}: not a rendered racer data set (no dataset.json); calibrate on `racer dataset make` output, never on real images")
    try:
        json.loads((Path(data) / "dataset.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise QuantizeError(f"{Path(data) / 'dataset.json'}: unreadable ({exc.__class__.__name__}); expected the JSON `racer dataset make` writes") from None
    pairs = list_pairs(Path(data), "train")
    if not pairs:
        raise QuantizeError(f"{data}: the training split holds no frames to calibrate on")
    pick = sorted({int(i) for i in np.linspace(0, len(pairs) - 1, min(n_frames, len(pairs)))})
    return [to_network(img, size_px) for _, img, _ in iter_pairs([pairs[i] for i in pick])]


def quantize_model(model: Path, data: Path, out: Path, n_frames: int = CALIBRATION_FRAMES, reduce_range: bool = False) -> QuantizeResult:
    """The int8 model of `model` calibrated on `data`'s training split, written to `out`
    (the caller has checked it may be written: racer/outputs.py's new_file); checked by
    loading it as the flight does before it replaces `out`. `reduce_range`: weights in 7 bits
    (-64..63), which the u8 x s8 multiply-adds of x86 CPUs without VNNI cannot saturate at 16
    bits (on renders the 8-bit file still matched the float file better: models/README.md)."""
    import onnx
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    model, out = Path(model), Path(out)
    source = GateNetRuntime(model, backend="onnxruntime-cpu")  # the same checks as a flight's load
    if source.quantized:
        raise QuantizeError(f"{model}: already quantised; give the float model it came from")
    inputs = calibration_inputs(data, source.input_size_px, n_frames)
    source_proto = onnx.load(str(model))
    input_name = source_proto.graph.input[0].name

    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter(inputs)

        def get_next(self) -> dict | None:
            x = next(self._it, None)
            return None if x is None else {input_name: x}

    with tempfile.TemporaryDirectory() as d:
        pre, raw = Path(d) / "pre.onnx", Path(d) / "int8.onnx"
        try:
            quant_pre_process(str(model), str(pre), skip_symbolic_shape=True)  # the shapes are static; and no sympy needed
            quantize_static(str(pre), str(raw), Frames(), quant_format=QuantFormat.QOperator, activation_type=QuantType.QUInt8,
                            weight_type=QuantType.QInt8, per_channel=True, reduce_range=reduce_range)
            proto = onnx.load(str(raw))
        except Exception as exc:  # noqa: BLE001 - onnxruntime's quantiser fails in many ways; say so in one line
            raise QuantizeError(f"{model}: onnxruntime could not quantise it ({exc.__class__.__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''})") from None
    meta = {p.key: p.value for p in source_proto.metadata_props if p.key != WEIGHTS_DIGEST_KEY}
    meta[QUANTIZED_KEY] = json.dumps({"format": "QOperator", "weights": "int7 per channel (reduce_range)" if reduce_range else "int8 per channel", "activations": "uint8", "calibration_frames": len(inputs),
                                      "source_sha256": hashlib.sha256(model.read_bytes()).hexdigest()})
    meta[WEIGHTS_DIGEST_KEY] = weights_digest(proto)
    del proto.metadata_props[:]
    for k, v in sorted(meta.items()):
        p = proto.metadata_props.add()
        p.key, p.value = k, v
    fd, tmp_name = tempfile.mkstemp(dir=out.parent, prefix=out.name + ".", suffix=".part")  # a new file: never through a link
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(proto.SerializeToString())
        GateNetRuntime(tmp, backend="onnxruntime-cpu", threads=1)  # loads, checks its checksum, one finite trial inference
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)  # gone once replaced; else what failed leaves nothing behind
    return QuantizeResult(out, len(inputs), model.stat().st_size, out.stat().st_size)
