"""`racer export`: a GateNet checkpoint to ONNX with a static input shape.

The decoder's upsample-and-convolve pairs become transposed convolutions (racer/training/onnx_fold.py,
exact). The ONNX file carries its configuration in the metadata (`racer.gatenet.config`), so the runtime
can check a model against what it is fed. The export is checked with the ONNX checker and run
once through onnxruntime against torch: the largest difference must stay within 1e-4.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import torch

from racer.errors import RacerError
from racer.training.gatenet import GateNet, build_gatenet
from racer.training.onnx_fold import fold_upsampling_convs
from racer.training.train import load_checkpoint
from racer.vision.runtime import WEIGHTS_DIGEST_KEY, weights_digest

OPSET = 17
PARITY_TOLERANCE = 1e-4
INPUT_NAME = "image"
OUTPUT_NAME = "gate_probability"


class ExportError(RacerError):
    """The export failed its checks."""


@dataclass(frozen=True)
class ExportResult:
    onnx_path: Path
    weights_path: Path | None
    max_abs_diff: float
    input_size_px: int


def flush_denormals(model: torch.nn.Module) -> int:
    """Sets weights below float32's smallest normal number to zero; returns how many. Weight
    decay leaves thousands of them, and CPUs compute with denormals many times slower (the
    shipped lite model ran 28 ms instead of 4 on onnxruntime before this)."""
    tiny = torch.finfo(torch.float32).tiny
    n = 0
    with torch.no_grad():
        for p in model.parameters():
            small = (p.abs() < tiny) & (p != 0)
            n += int(small.sum())
            p[small] = 0.0
    return n


def export_model(model: torch.nn.Module, onnx_path: Path, weights_path: Path | None = None, seed: int = 0) -> ExportResult:
    model = model.eval().to(memory_format=torch.contiguous_format)
    bad = [name for name, p in model.state_dict().items() if p.is_floating_point() and not bool(torch.isfinite(p).all())]
    if bad:
        raise ExportError(f"{onnx_path}: the checkpoint's weights are not all finite ({', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''})")
    flush_denormals(model)
    size = model.config.input_size_px
    example = torch.rand(1, 3, size, size, generator=torch.Generator().manual_seed(seed))
    onnx_path = Path(onnx_path)
    onnx_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = onnx_path.with_suffix(".onnx.part")
    with warnings.catch_warnings():
        # The TorchScript-based exporter is deprecated in favour of the dynamo one; it still
        # gives the smallest plain graph for this network, which TensorRT and onnxruntime take.
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (example,), str(tmp), input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
                          opset_version=OPSET, dynamo=False, do_constant_folding=True)
    proto = onnx.load(str(tmp))
    fold_upsampling_convs(proto)  # exact; the parity check below measures it
    state = model.state_dict()
    digest = hashlib.sha256(b"".join(state[k].detach().numpy().tobytes() for k in sorted(state))).hexdigest()
    meta = {"racer.gatenet.config": json.dumps(model.config.to_dict()),
            "racer.input": "RGB float32 in [0, 1], NCHW, the 1200x720 frame centre-cropped to 720x720 and resized",
            "racer.weights_sha256": digest}  # of the torch weights, for the checkpoint it came from
    meta[WEIGHTS_DIGEST_KEY] = weights_digest(proto)  # what every load checks
    for k, v in meta.items():
        p = proto.metadata_props.add()
        p.key, p.value = k, v
    onnx.checker.check_model(proto, full_check=True)
    onnx.save(proto, str(tmp))
    diff = parity(model, tmp, example.numpy())
    if not diff <= PARITY_TOLERANCE:  # NaN too: a model whose output is not a number matches nothing
        tmp.unlink(missing_ok=True)
        raise ExportError(f"{onnx_path}: onnxruntime differs from torch by {diff:.2e} (> {PARITY_TOLERANCE:g})")
    tmp.replace(onnx_path)
    if weights_path is not None:
        weights_path = Path(weights_path)
        torch.save({"config": model.config.to_dict(), "model": state}, weights_path)
    return ExportResult(onnx_path, weights_path, diff, size)


def parity(model: torch.nn.Module, onnx_path: Path, x: np.ndarray) -> float:
    import onnxruntime as ort

    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    out = sess.run(None, {INPUT_NAME: x.astype(np.float32)})[0]
    return float(np.max(np.abs(out - ref)))


def export_checkpoint(checkpoint: Path, onnx_path: Path, weights_path: Path | None = None) -> ExportResult:
    from racer.vision.config import GateNetConfig

    ck = load_checkpoint(checkpoint)
    model = build_gatenet(GateNetConfig.from_dict(ck["config"]))
    model.load_state_dict(ck["model"])
    return export_model(model, onnx_path, weights_path)
