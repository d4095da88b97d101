"""Serving GateNet: the fastest backend present, chosen once and logged.

Order of preference:
1. TensorRT: an engine built from the ONNX file and cached next to it (`<cache>/<sha>-trt<v>.engine`),
   when the `tensorrt` package, cuda-python (the device buffers and stream; no torch) and a GPU
   are present;
2. onnxruntime with the CUDA execution provider;
3. onnxruntime on the CPU (`threads` intra-op threads).
A backend that cannot start says why; the reasons are kept in `fallbacks` and logged with the
choice. A missing, corrupt or mismatched model file is a ModelError naming the file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import queue
import threading
from pathlib import Path

import numpy as np

from racer.errors import RacerError
from racer.priority import lower_thread_priority
from racer.vision.config import GateNetConfig
from racer.vision.preprocess import to_network

log = logging.getLogger("racer.vision")

MODELS_DIR = Path(__file__).resolve().parent.parent.parent / "models"
# The pretrained-encoder network flies by default (models/README.md; version 4 stays beside
# it): on a GPU the float file, on the CPU its int8 quantisation (racer quantize), which loses
# 0.001 of validation IoU and takes half the float model's time on one core.
DEFAULT_MODEL = MODELS_DIR / "gatenet-lite-effnet.onnx"
DEFAULT_CPU_MODEL = MODELS_DIR / "gatenet-lite-effnet-int8.onnx"
QUANTIZED_KEY = "racer.gatenet.quantized"
LITE_MODEL = MODELS_DIR / "gatenet-lite.onnx"
BACKENDS = ("auto", "tensorrt", "onnxruntime-cuda", "onnxruntime-cpu")


class ModelError(RacerError):
    """A GateNet model file is missing, unreadable or does not match what racer feeds it."""


class BackendUnavailable(Exception):
    """This backend cannot run here; the message says why (kept in the fallback log)."""


WEIGHTS_DIGEST_KEY = "racer.onnx_weights_sha256"


def weights_digest(proto) -> str:  # noqa: ANN001 - an onnx.ModelProto
    """sha256 of every weight the graph holds (initializers and Constant nodes, by name), as
    export writes it into the metadata and every load checks it."""
    from onnx import numpy_helper

    tensors = [(t.name, t) for t in proto.graph.initializer]
    tensors += [(f"{node.name}/{a.name}", a.t) for node in proto.graph.node if node.op_type == "Constant" for a in node.attribute if a.HasField("t")]
    h = hashlib.sha256()
    for name, t in sorted(tensors, key=lambda nt: nt[0]):
        a = numpy_helper.to_array(t)
        h.update(name.encode() + b"\0" + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def _read_model(path: Path) -> tuple[bytes, GateNetConfig | None, int, bool]:
    """The ONNX bytes, the config from its metadata (if any), the input size and whether it
    is a quantised model; every problem becomes a ModelError naming the file."""
    import onnx

    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    data = path.read_bytes()
    try:
        proto = onnx.load_from_string(data)
        onnx.checker.check_model(proto)
    except Exception as exc:  # noqa: BLE001 - a corrupt file can fail in many ways
        raise ModelError(f"{path}: not a valid ONNX model ({exc.__class__.__name__}: {str(exc).splitlines()[0][:120] if str(exc) else ''})") from None
    inputs = [i for i in proto.graph.input if i.name not in {t.name for t in proto.graph.initializer}]
    if len(inputs) != 1 or len(proto.graph.output) != 1:
        raise ModelError(f"{path}: expected one input and one output, found {len(inputs)} and {len(proto.graph.output)}")
    dims = [d.dim_value if d.HasField("dim_value") else None for d in inputs[0].type.tensor_type.shape.dim]
    if len(dims) != 4 or dims[0] != 1 or dims[1] != 3 or dims[2] is None or dims[2] != dims[3]:
        raise ModelError(f"{path}: input shape {dims}, expected a static [1, 3, S, S]")
    out_dims = [d.dim_value if d.HasField("dim_value") else None for d in proto.graph.output[0].type.tensor_type.shape.dim]
    if out_dims != [1, 1, dims[2], dims[3]]:
        raise ModelError(f"{path}: output shape {out_dims}, expected [1, 1, {dims[2]}, {dims[3]}]")
    meta = {p.key: p.value for p in proto.metadata_props}
    want = meta.get(WEIGHTS_DIGEST_KEY)
    if want is not None and weights_digest(proto) != want:
        raise ModelError(f"{path}: its weights do not match the checksum in its metadata (the file is corrupt or was edited)")
    config = None
    if "racer.gatenet.config" in meta:
        try:
            config = GateNetConfig.from_dict(json.loads(meta["racer.gatenet.config"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise ModelError(f"{path}: metadata racer.gatenet.config is unreadable ({exc})") from None
        if config.input_size_px != dims[2]:
            raise ModelError(f"{path}: metadata says input {config.input_size_px} px, the graph takes {dims[2]} px")
    return data, config, int(dims[2]), QUANTIZED_KEY in meta


class _OrtBackend:
    def __init__(self, data: bytes, providers: list[str], threads: int) -> None:
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3
        # Denormal activations make a CPU many times slower and change nothing a mask needs.
        so.add_session_config_entry("session.set_denormal_as_zero", "1")
        # Idle intra-op threads sleep instead of spinning: the core is then free for the
        # simulator's render worker and the other flight threads.
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.session = ort.InferenceSession(data, so, providers=providers)
        if self.session.get_providers()[0] != providers[0]:
            raise BackendUnavailable(f"onnxruntime did not start {providers[0]}")
        self.input_name = self.session.get_inputs()[0].name

    def run(self, x: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: x})[0]


class _IdleOrtBackend:
    """onnxruntime on the CPU in a thread of its own at the OS's idle priority (Linux
    SCHED_IDLE; any user may lower a thread to it), its intra-op threads too (they inherit it):
    a flight thread that wakes takes a core from GateNet at once instead of after a time slice,
    which is what held the real-time control thread's jitter near 4 ms on 2 cores. The
    caller waits, the GIL released, for each run (racer/priority.py says why and what else
    runs so)."""

    def __init__(self, data: bytes, threads: int) -> None:
        self._requests: queue.Queue = queue.Queue(maxsize=1)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.priority = "unknown"
        self._thread = threading.Thread(target=self._serve, args=(data, threads), name="gatenet", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def _serve(self, data: bytes, threads: int) -> None:
        self.priority = lower_thread_priority()
        try:
            backend = _OrtBackend(data, ["CPUExecutionProvider"], threads)  # its pool threads inherit the priority
        except BaseException as exc:  # noqa: BLE001 - handed to the constructor, which raises it
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        while True:
            x, box, done = self._requests.get()
            try:
                box.append(backend.run(x))
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                box.append(exc)
            done.set()

    def run(self, x: np.ndarray) -> np.ndarray:
        box: list = []
        done = threading.Event()
        self._requests.put((x, box, done))
        done.wait()
        if isinstance(box[0], BaseException):
            raise box[0]
        return box[0]


def _cudart():  # noqa: ANN202
    """CUDA's runtime API from cuda-python (`cuda.bindings.runtime`, or `cuda.cudart` before
    cuda-python 12.6); None when it is not installed. No torch: flying never imports it."""
    try:
        from cuda.bindings import runtime as cudart
    except ImportError:
        try:
            from cuda import cudart  # type: ignore[no-redef]
        except ImportError:
            return None
    return cudart


def _check(result, what: str):  # noqa: ANN001, ANN202
    """cuda-python calls return (error, values...); raise BackendUnavailable on an error."""
    err, *values = result if isinstance(result, tuple) else (result,)
    if int(err) != 0:
        raise BackendUnavailable(f"CUDA {what} failed ({err})")
    return values[0] if len(values) == 1 else values


def _cuda_device_count() -> int:
    cudart = _cudart()
    if cudart is None:
        return 0
    try:
        return int(_check(cudart.cudaGetDeviceCount(), "cudaGetDeviceCount"))
    except Exception:  # noqa: BLE001 - a broken CUDA install is "no GPU" here
        return 0


def engine_cache_path(cache_dir: Path, onnx_bytes: bytes, trt_version: str) -> Path:
    return cache_dir / f"{hashlib.sha256(onnx_bytes).hexdigest()[:16]}-trt{trt_version}.engine"


def build_engine(trt, onnx_bytes: bytes, source: Path) -> bytes:  # noqa: ANN001 - the tensorrt module
    """Serialised FP32 engine from ONNX bytes with the TensorRT builder API (TensorRT 8.6+)."""
    logger = trt.Logger(trt.Logger.WARNING)
    builder = trt.Builder(logger)
    network = builder.create_network(0)
    parser = trt.OnnxParser(network, logger)
    if not parser.parse(onnx_bytes):
        errors = "; ".join(str(parser.get_error(k)) for k in range(parser.num_errors))
        raise BackendUnavailable(f"TensorRT could not parse {source}: {errors}")
    config = builder.create_builder_config()
    config.set_memory_pool_limit(trt.MemoryPoolType.WORKSPACE, 1 << 30)
    serialized = builder.build_serialized_network(network, config)
    if serialized is None:
        raise BackendUnavailable(f"TensorRT could not build an engine from {source}")
    return bytes(serialized)


class _TensorRTBackend:
    """TensorRT's own Python API, device buffers and the stream from cuda-python."""

    def __init__(self, onnx_bytes: bytes, source: Path, cache_dir: Path, size: int) -> None:
        try:
            import tensorrt as trt
        except ImportError:
            raise BackendUnavailable("the tensorrt package is not installed") from None
        cudart = _cudart()
        if cudart is None:
            raise BackendUnavailable("cuda-python is not installed (pip install cuda-python)")
        if _cuda_device_count() == 0:
            raise BackendUnavailable("no CUDA GPU visible")
        cache = engine_cache_path(cache_dir, onnx_bytes, trt.__version__)
        if cache.exists():
            engine_bytes = cache.read_bytes()
            log.info("TensorRT engine from cache %s", cache)
        else:
            engine_bytes = build_engine(trt, onnx_bytes, source)
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_suffix(".part")
            tmp.write_bytes(engine_bytes)
            tmp.replace(cache)
            log.info("TensorRT engine built and cached at %s", cache)
        runtime = trt.Runtime(trt.Logger(trt.Logger.WARNING))
        self.engine = runtime.deserialize_cuda_engine(engine_bytes)
        if self.engine is None:
            cache.unlink(missing_ok=True)
            raise BackendUnavailable(f"TensorRT could not load the engine {cache} (removed; it is rebuilt next time)")
        self.context = self.engine.create_execution_context()
        names = [self.engine.get_tensor_name(k) for k in range(self.engine.num_io_tensors)]
        self.input_name = next(n for n in names if self.engine.get_tensor_mode(n) == trt.TensorIOMode.INPUT)
        self.output_name = next(n for n in names if self.engine.get_tensor_mode(n) == trt.TensorIOMode.OUTPUT)
        self._cudart = cudart
        self.y = np.empty((1, 1, size, size), dtype=np.float32)
        nbytes = 3 * size * size * 4
        self.d_x = _check(cudart.cudaMalloc(nbytes), "cudaMalloc")
        self.d_y = _check(cudart.cudaMalloc(self.y.nbytes), "cudaMalloc")
        self.stream = _check(cudart.cudaStreamCreate(), "cudaStreamCreate")
        self.context.set_tensor_address(self.input_name, int(self.d_x))
        self.context.set_tensor_address(self.output_name, int(self.d_y))

    def run(self, x: np.ndarray) -> np.ndarray:
        c = self._cudart
        kind = c.cudaMemcpyKind
        _check(c.cudaMemcpyAsync(self.d_x, x.ctypes.data, x.nbytes, kind.cudaMemcpyHostToDevice, self.stream), "copy in")
        if not self.context.execute_async_v3(int(self.stream)):
            raise ModelError("TensorRT could not run the engine")
        _check(c.cudaMemcpyAsync(self.y.ctypes.data, self.d_y, self.y.nbytes, kind.cudaMemcpyDeviceToHost, self.stream), "copy out")
        _check(c.cudaStreamSynchronize(self.stream), "cudaStreamSynchronize")
        return self.y.copy()

    def __del__(self) -> None:
        c = getattr(self, "_cudart", None)
        if c is not None:
            for ptr in (getattr(self, "d_x", None), getattr(self, "d_y", None)):
                if ptr is not None:
                    c.cudaFree(ptr)


class GateNetRuntime:
    """GateNet from an ONNX file on the best backend present; `backend` names it, `fallbacks`
    says why faster ones were not used."""

    def __init__(self, model_path: str | Path | None = None, backend: str = "auto", threads: int | None = None, cache_dir: Path | None = None,
                 yield_cpu: bool = False) -> None:
        """`model_path` None: racer's default, the float model on a GPU backend and its int8
        file on the CPU (DEFAULT_CPU_MODEL, where it is shipped). `threads` None: onnxruntime's
        intra-op threads on the CPU, 2 for a float model, 1 for an int8 one (its kernels gain
        nothing from a second core here: 2.9 ms on one, 3.6 ms on two). `yield_cpu`: the CPU
        backend computes at the OS's idle priority (real-time flight: every flight thread
        preempts it at once)."""
        if backend not in BACKENDS:
            raise ModelError(f"unknown backend {backend!r} (have: {', '.join(BACKENDS)})")
        self.frame_time_s = 0.0  # exposure time of the frame being inferred (set by the caller; for logs and fault injection)
        read: dict[Path, tuple] = {}

        def model_for(name: str) -> Path:
            if model_path is not None:
                return Path(model_path)
            return DEFAULT_CPU_MODEL if name == "onnxruntime-cpu" and DEFAULT_CPU_MODEL.is_file() else DEFAULT_MODEL

        def load(path: Path) -> tuple:
            if path not in read:
                read[path] = _read_model(path)
            return read[path]

        self.fallbacks: list[str] = []
        wanted = ["tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"] if backend == "auto" else [backend]
        if model_path is not None:
            load(Path(model_path))  # a bad file is a ModelError before any backend is tried
        self._impl = None
        for name in wanted:
            self.path = model_for(name)
            data, self.config, self.input_size_px, self.quantized = load(self.path)
            cpu_threads = threads if threads is not None else (1 if self.quantized else 2)
            cache_dir_used = Path(cache_dir) if cache_dir is not None else self.path.parent / ".engine-cache"
            if self.quantized and name != "onnxruntime-cpu":  # QOperator int8: TensorRT cannot parse it, CUDA would run it node by node on the CPU
                self.fallbacks.append(f"{name} skipped: {self.path.name} is an int8 model for the CPU")
                continue
            try:
                if name == "tensorrt":
                    self._impl = _TensorRTBackend(data, self.path, cache_dir_used, self.input_size_px)
                elif name == "onnxruntime-cuda":
                    import onnxruntime as ort

                    if "CUDAExecutionProvider" not in ort.get_available_providers():
                        raise BackendUnavailable("this onnxruntime has no CUDAExecutionProvider")
                    self._impl = _OrtBackend(data, ["CUDAExecutionProvider", "CPUExecutionProvider"], cpu_threads)
                elif yield_cpu:
                    self._impl = _IdleOrtBackend(data, cpu_threads)
                else:
                    self._impl = _OrtBackend(data, ["CPUExecutionProvider"], cpu_threads)
                self.threads: int | None = None if name == "tensorrt" else cpu_threads  # onnxruntime's intra-op threads
                self.backend = name
                break
            except BackendUnavailable as exc:
                self.fallbacks.append(f"{name} unavailable: {exc}")
            except Exception as exc:  # noqa: BLE001 - a backend that fails to start is skipped, with why
                self.fallbacks.append(f"{name} failed: {exc.__class__.__name__}: {exc}")
        if self._impl is None:
            raise ModelError(f"{self.path}: no backend could run it ({'; '.join(self.fallbacks)})")
        self._trial()
        log.info("GateNet %s on %s%s", self.path.name, self.backend, f" ({'; '.join(self.fallbacks)})" if self.fallbacks else "")

    def _trial(self) -> None:
        """One inference on a grey frame before anything flies: the output must be what the
        graph declares and finite (a graph can declare one shape and compute another)."""
        size = self.input_size_px
        try:
            out = self._impl.run(np.full((1, 3, size, size), 0.5, dtype=np.float32))
        except Exception as exc:  # noqa: BLE001 - a graph that cannot run is a bad model file
            raise ModelError(f"{self.path}: the trial inference failed ({exc.__class__.__name__}: {str(exc)[:120]})") from None
        if getattr(out, "dtype", None) != np.float32:
            raise ModelError(f"{self.path}: the trial inference gave {getattr(out, 'dtype', type(out).__name__)} probabilities, expected float32")
        if tuple(np.shape(out)) != (1, 1, size, size):
            raise ModelError(f"{self.path}: the trial inference gave shape {tuple(np.shape(out))}, expected (1, 1, {size}, {size})")
        if not np.isfinite(out).all():
            raise ModelError(f"{self.path}: the trial inference gave non-finite probabilities")

    def infer(self, x: np.ndarray) -> np.ndarray:
        """(1, 3, S, S) float32 in [0, 1] to the (S, S) gate probability."""
        if x.shape != (1, 3, self.input_size_px, self.input_size_px):
            raise ModelError(f"{self.path}: fed {x.shape}, the model takes (1, 3, {self.input_size_px}, {self.input_size_px})")
        return self._impl.run(np.ascontiguousarray(x, dtype=np.float32))[0, 0]

    def probabilities(self, frame_rgb: np.ndarray) -> np.ndarray:
        """A camera frame (any size; centre-cropped to a square, resized) to (S, S) probabilities."""
        return self.infer(to_network(frame_rgb, self.input_size_px))
