"""`racer bench latency`: the table's figures come out as one JSON object."""

import json
import subprocess
import sys


def test_bench_latency_json_has_every_stage_and_the_baseline():
    res = subprocess.run([sys.executable, "-m", "racer", "bench", "latency", "--frames", "6", "--json"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)
    for stage in ("preprocess", "gatenet", "snake_gate", "gate_prior", "pnp", "total"):
        s = r["stages"][stage]
        if stage in ("preprocess", "gatenet", "snake_gate", "total"):
            assert s["n"] == 6  # these run on every frame
        if s["n"] == 0:  # a later stage no frame reached (no gate, too few corners)
            assert s["median_ms"] is None
            continue
        assert s["median_ms"] >= 0 and s["p99_ms"] >= s["median_ms"] - 1e-9 and s["mean_ms"] >= 0
    assert r["stages"]["total"]["median_ms"] >= r["stages"]["gatenet"]["median_ms"]
    assert r["rate_hz"] > 0 and 0 < r["pixels_read_pct"] < 10
    assert r["backend"] == "onnxruntime-cpu"
    assert r["baseline"]["median_ms"] > 0 and r["baseline"]["warm_median_ms"] > 0 and "corner_error_px" in r["baseline"]
    assert r["snake_gate_ms"]["after_gatenet"]["n"] == 6 and r["snake_gate_ms"]["warm"]["median_ms"] > 0
    assert r["frames"] == 6


def test_bench_latency_bad_model_is_one_line(tmp_path):
    bad = tmp_path / "m.onnx"
    bad.write_bytes(b"not onnx")
    res = subprocess.run([sys.executable, "-m", "racer", "bench", "latency", "--model", str(bad), "--frames", "2"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and str(bad) in res.stderr and "Traceback" not in res.stderr
