"""GateNet model files that lie: corrupted weights are caught by the checksum export writes and
every load checks; a graph that declares one output shape and computes another is caught by the
trial inference before anything flies. No torch: these build ONNX graphs directly."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from racer.vision.runtime import DEFAULT_MODEL, WEIGHTS_DIGEST_KEY, GateNetRuntime, ModelError, weights_digest


def test_the_shipped_model_carries_and_passes_its_weights_checksum():
    proto = onnx.load(str(DEFAULT_MODEL))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta[WEIGHTS_DIGEST_KEY] == weights_digest(proto)
    GateNetRuntime(DEFAULT_MODEL, threads=1)


def test_a_model_with_altered_weights_is_refused_at_load(tmp_path):
    proto = onnx.load(str(DEFAULT_MODEL))
    t = max(proto.graph.initializer, key=lambda t: np.prod(t.dims))
    a = numpy_helper.to_array(t).copy()
    a.flat[: 100] += 0.01  # 400 bytes changed: still a valid graph that would fly
    t.CopyFrom(numpy_helper.from_array(a, t.name))
    bad = tmp_path / "altered.onnx"
    onnx.save(proto, str(bad))
    with pytest.raises(ModelError, match="checksum"):
        GateNetRuntime(bad, threads=1)


def _lying_graph(path, real_size: int, declared: int) -> None:
    """A graph that declares (1, 1, declared, declared) but pools its input to real_size."""
    k = declared // real_size
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, declared, declared])
    y = helper.make_tensor_value_info("gate_probability", TensorProto.FLOAT, [1, 1, declared, declared])
    nodes = [helper.make_node("ReduceMean", ["image"], ["m"], axes=[1], keepdims=1),
             helper.make_node("MaxPool", ["m"], ["gate_probability"], kernel_shape=[k, k], strides=[k, k])]
    graph = helper.make_graph(nodes, "liar", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))


def test_a_graph_whose_output_is_not_what_it_declares_is_refused(tmp_path):
    path = tmp_path / "liar.onnx"
    _lying_graph(path, 80, 160)
    with pytest.raises(ModelError, match="trial inference"):
        GateNetRuntime(path, threads=1)
    honest = tmp_path / "honest.onnx"
    _lying_graph(honest, 160, 160)
    rt = GateNetRuntime(honest, threads=1)  # the same graph when it does what it says runs
    assert rt.probabilities(np.zeros((720, 1200, 3), np.uint8)).shape == (160, 160)


def test_a_runtime_that_yields_the_cpu_computes_the_same_at_idle_priority(tmp_path):
    """yield_cpu (real-time flight): GateNet runs in a thread of its own at SCHED_IDLE where
    the OS has it, with the same output; a bad model still fails at load in the caller."""
    import os
    import sys

    plain, idle = GateNetRuntime(), GateNetRuntime(yield_cpu=True)
    x = np.random.default_rng(0).random((1, 3, plain.input_size_px, plain.input_size_px), dtype=np.float32)
    np.testing.assert_array_equal(plain.infer(x), idle.infer(x))
    if sys.platform.startswith("linux"):
        assert idle._impl.priority == "idle"
        assert os.sched_getscheduler(idle._impl._thread.native_id) == os.SCHED_IDLE
    with pytest.raises(ModelError, match="fed"):
        idle.infer(x[:, :, :8])
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelError):
        GateNetRuntime(bad, yield_cpu=True)


def test_a_graph_that_outputs_integers_is_refused(tmp_path):
    path = tmp_path / "ints.onnx"
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 64, 64])
    y = helper.make_tensor_value_info("gate_probability", TensorProto.INT64, [1, 1, 64, 64])
    nodes = [helper.make_node("ReduceMean", ["image"], ["m"], axes=[1], keepdims=1), helper.make_node("Cast", ["m"], ["gate_probability"], to=TensorProto.INT64)]
    model = helper.make_model(helper.make_graph(nodes, "ints", [x], [y]), opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    with pytest.raises(ModelError, match="int64 probabilities, expected float32"):
        GateNetRuntime(path, threads=1)


def test_the_shipped_int8_model_is_the_float_one_quantised_and_flies_by_default_on_the_cpu():
    import hashlib
    import json

    from racer.vision.runtime import DEFAULT_CPU_MODEL, QUANTIZED_KEY

    proto = onnx.load(str(DEFAULT_CPU_MODEL))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta[WEIGHTS_DIGEST_KEY] == weights_digest(proto)  # its own weights' checksum
    q = json.loads(meta[QUANTIZED_KEY])
    assert q["format"] == "QOperator" and q["source_sha256"] == hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest()
    assert any(t.data_type == TensorProto.INT8 for t in proto.graph.initializer)
    default = GateNetRuntime(backend="onnxruntime-cpu")
    assert default.path == DEFAULT_CPU_MODEL and default.quantized and default.threads == 1
    float_rt = GateNetRuntime(DEFAULT_MODEL, backend="onnxruntime-cpu")
    assert not float_rt.quantized and float_rt.threads == 2 and float_rt.config == default.config
    # the same masks to within the quantisation's error on rendered frames of an unseen hall
    from racer.bench import render_cases

    a = np.array([float_rt.probabilities(c.frame_rgb) for c in render_cases(6, seed=3)])
    b = np.array([default.probabilities(c.frame_rgb) for c in render_cases(6, seed=3)])
    assert (a > 0.5).sum() > 1000  # gates are seen
    assert np.abs(a - b).mean() < 0.02 and ((a > 0.5) != (b > 0.5)).mean() < 0.02


def test_quantize_writes_an_int8_model_that_loads_and_refuses_to_overwrite(tmp_path):
    import subprocess
    import sys

    from racer.training.dataset import make_dataset
    from racer.training.quantize import QuantizeError, calibration_inputs

    data = tmp_path / "data"
    make_dataset(data, 40, seed=3, block=10)
    assert len(calibration_inputs(data, 160, 8)) == 8
    out = tmp_path / "int8.onnx"
    cmd = [sys.executable, "-m", "racer", "quantize", "--model", str(DEFAULT_MODEL), "--data", str(data), "--out", str(out), "--frames", "8"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-500:]
    rt = GateNetRuntime(out, threads=1)
    assert rt.quantized and rt.config == GateNetRuntime(DEFAULT_MODEL, threads=1).config
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "already there" in again.stderr and "Traceback" not in again.stderr
    int8_again = subprocess.run(cmd[:5] + [str(out)] + cmd[6:8] + ["--out", str(tmp_path / "twice.onnx")], capture_output=True, text=True, timeout=300)
    assert int8_again.returncode == 2 and "already quantised" in int8_again.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "int8.onnx"]  # no temporary file left behind
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "dataset.json").write_text("{not json")
    with pytest.raises(QuantizeError, match="unreadable"):
        calibration_inputs(broken, 160)
    real_like = tmp_path / "real"
    for sub in ("images", "masks"):
        (real_like / sub).mkdir(parents=True)
    with pytest.raises(QuantizeError, match="never on real images"):
        calibration_inputs(real_like, 160)  # the real-gate layout is for evaluation only


def test_reduce_range_keeps_the_weights_in_7_bits(tmp_path):
    import json

    import onnx
    from onnx import numpy_helper

    from racer.training.dataset import make_dataset
    from racer.training.quantize import quantize_model
    from racer.vision.runtime import QUANTIZED_KEY

    data = tmp_path / "data"
    make_dataset(data, 20, seed=3, block=10)
    spans = {}
    for reduce in (False, True):
        out = tmp_path / f"int8-{reduce}.onnx"
        quantize_model(DEFAULT_MODEL, data, out, 4, reduce_range=reduce)
        proto = onnx.load(str(out))
        weights = [numpy_helper.to_array(t) for t in proto.graph.initializer if t.data_type == onnx.TensorProto.INT8]
        assert len(weights) > 20  # every convolution's
        spans[reduce] = (min(int(w.min()) for w in weights), max(int(w.max()) for w in weights))
        meta = json.loads({p.key: p.value for p in proto.metadata_props}[QUANTIZED_KEY])
        assert ("reduce_range" in meta["weights"]) == reduce
    assert spans[False][0] <= -100 or spans[False][1] >= 100  # the full int8 range is used
    assert -64 <= spans[True][0] and spans[True][1] <= 64


def test_a_gpu_gets_the_float_file_and_an_int8_file_is_kept_off_it(monkeypatch):
    import racer.vision.runtime as rt_mod
    from racer.vision.runtime import DEFAULT_CPU_MODEL

    class FakeEngine:  # stands in for TensorRT: records what it was given
        def __init__(self, data, path, cache_dir, size):
            self.path, self.size = path, size

        def run(self, x):
            return np.zeros((1, 1, self.size, self.size), np.float32)

    monkeypatch.setattr(rt_mod, "_TensorRTBackend", FakeEngine)
    gpu = GateNetRuntime()
    assert gpu.backend == "tensorrt" and gpu.path == DEFAULT_MODEL and not gpu.quantized and gpu.threads is None
    int8 = GateNetRuntime(DEFAULT_CPU_MODEL)
    assert int8.backend == "onnxruntime-cpu" and int8.threads == 1
    assert any(f.startswith("tensorrt skipped") for f in int8.fallbacks)
    with pytest.raises(ModelError, match="int8 model for the CPU"):
        GateNetRuntime(DEFAULT_CPU_MODEL, backend="tensorrt")
