"""GateNet latency per configuration and backend: median and p99 milliseconds per frame.

Rows: pre-processing (centre crop and resize of a 1200x720 frame), then the network for the lite,
the lite-effnet (pretrained encoder) and the paper configuration on every backend that starts
here (racer.vision.runtime: TensorRT, onnxruntime CUDA, onnxruntime CPU with 2 threads). The
shipped models are used when present; other configurations are exported with random weights
first (latency does not depend on the weights), which needs torch. A table, not a timed test.

    .venv/bin/python benches/bench_gatenet.py [--runs N] [--threads T]
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

import numpy as np

from racer.vision.config import CONFIGS
from racer.vision.preprocess import to_network
from racer.vision.runtime import DEFAULT_MODEL, LITE_MODEL, GateNetRuntime


def timed(fn, runs: int) -> tuple[float, float]:
    for _ in range(max(3, runs // 20)):
        fn()
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(ts)), float(np.percentile(ts, 99))


SHIPPED = {"lite": LITE_MODEL, "lite-effnet": DEFAULT_MODEL}


def model_for(name: str, tmp: Path) -> Path:
    if name in SHIPPED and SHIPPED[name].exists():
        return SHIPPED[name]
    import torch

    from racer.training.export import export_model
    from racer.training.gatenet import build_gatenet

    torch.manual_seed(0)
    path = tmp / f"{name}.onnx"
    export_model(build_gatenet(CONFIGS[name]), path)
    return path


def label(name: str) -> str:
    cfg = CONFIGS[name]
    return f"{name} {cfg.input_size_px} px " + (str(cfg.channels) if cfg.encoder == "plain" else cfg.encoder)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    frame = np.random.default_rng(0).integers(0, 255, (720, 1200, 3), dtype=np.uint8)
    print(f"GateNet latency, {args.threads} CPU threads for onnxruntime (target for lite on the CPU: median 5 ms or less)")
    print(f"{'what':44s} {'backend':18s} {'median ms':>10s} {'p99 ms':>8s}")
    for name, cfg in CONFIGS.items():
        med, p99 = timed(lambda: to_network(frame, cfg.input_size_px), args.runs)
        print(f"{'pre-processing to ' + str(cfg.input_size_px) + ' px':44s} {'numpy/OpenCV':18s} {med:10.2f} {p99:8.2f}")
    with tempfile.TemporaryDirectory() as d:
        for name in ("lite", "lite-effnet", "paper"):
            cfg = CONFIGS[name]
            path = model_for(name, Path(d))
            for backend in ("tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"):
                try:
                    rt = GateNetRuntime(path, backend=backend, threads=args.threads, cache_dir=Path(d))
                except Exception as exc:  # noqa: BLE001 - a backend missing here is a row saying so
                    print(f"{label(name):44s} {backend:18s} {'-':>10s} {'-':>8s}  ({str(exc).split(': ', 1)[-1][:60]})")
                    continue
                x = to_network(frame, rt.input_size_px)
                runs = args.runs if name != "paper" or backend != "onnxruntime-cpu" else max(10, args.runs // 30)
                med, p99 = timed(lambda: rt.infer(x), runs)
                print(f"{label(name):44s} {backend:18s} {med:10.2f} {p99:8.2f}")
                del rt  # its thread pool must not compete with the next row's
                gc.collect()


if __name__ == "__main__":
    main()
