"""Sources that implement the ports (racer/ports.py) outside the simulator:

- `OpenCVCamera`: a real camera through OpenCV: a V4L2 device (index or /dev/videoN), a
  GStreamer pipeline string (one with '!'), or a video file; a reader thread keeps the newest
  frame, stamped with its arrival on the flight clock.
- `StreamSource`: sensor samples and camera frames given in advance (a script, a folder of
  images, a flight log), served by time: in lockstep by `advance_to(t)` like the simulated
  world, in real time paced by the wall clock after `start(t0)`. `LogReplay` fills one from a
  racer flight log (IMU, range finder, the JPEG frames), so a recorded flight can be flown
  through the onboard program again.
"""

from __future__ import annotations

import bisect
from collections import deque
import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from racer.errors import LogError, RacerError
from racer.inputs import imread
from racer.messages import EMPTY_IMU, EMPTY_RANGE, CameraFrame, ImuSamples, LinkStatus, RangeSamples, RateCommand, SensorPacket


class CameraError(RacerError):
    """A camera cannot be opened or stopped delivering."""


class OpenCVCamera:
    """A CameraSource on cv2.VideoCapture. `delay_s`: exposure to arrival, subtracted from the
    arrival stamp (V4L2 through OpenCV gives no exposure time); `clock()`: the flight clock."""

    def __init__(self, device: int | str, name: str = "camera", clock: Callable[[], float] | None = None, delay_s: float = 0.03,
                 exposure_s: float = 0.004, open_timeout_s: float = 5.0) -> None:
        self.name = name
        self.skipped = 0
        self.delay_s = delay_s
        self.exposure_s = exposure_s
        t0 = time.monotonic()
        self._clock = clock or (lambda: time.monotonic() - t0)
        if isinstance(device, str) and "!" in device:
            cap = cv2.VideoCapture(device, cv2.CAP_GSTREAMER)
        elif isinstance(device, str) and device.isdigit():
            cap = cv2.VideoCapture(int(device), cv2.CAP_V4L2)
        else:
            cap = cv2.VideoCapture(device)
        if not cap.isOpened():
            raise CameraError(f"camera {device!r}: cannot open it (no such device, file or pipeline, or no backend for it)")
        self._cap = cap
        self._cond = threading.Condition()
        self._latest: CameraFrame | None = None
        self._index = 0
        self._last_read = -1
        self._stopped = False
        self.ended = False
        self._thread = threading.Thread(target=self._grab, name=f"camera-{name}", daemon=True)
        self._thread.start()

    def _grab(self) -> None:
        try:
            self._grab_frames()
        finally:
            self._cap.release()  # here, in the thread that reads it: never under a read in progress

    def _grab_frames(self) -> None:
        while not self._stopped:
            ok, bgr = self._cap.read()  # blocks for the next frame; releases the GIL
            if not ok:
                with self._cond:
                    self.ended = True
                    self._cond.notify_all()
                return
            t = self._clock()
            frame = CameraFrame(self._index, self.name, t - self.delay_s, t, self.exposure_s, _image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            with self._cond:
                if self._latest is not None and self._latest.index > self._last_read:
                    self.skipped += 1
                self._latest = frame
                self._index += 1
                self._cond.notify_all()

    def read(self, timeout_s: float) -> CameraFrame | None:
        with self._cond:
            fresh = lambda: self._latest is not None and self._latest.index > self._last_read  # noqa: E731
            if not fresh() and timeout_s > 0:
                self._cond.wait_for(lambda: fresh() or self.ended, timeout_s)
            if not fresh():
                return None
            self._last_read = self._latest.index
            return self._latest

    def close(self) -> None:
        self._stopped = True
        self._thread.join(timeout=2.0)


class StreamSource:
    """Samples and frames known in advance, served by time. `imu` (N, 7) and `range_rows`
    (M, 3) rows; `frames`: (t_exposure_s, t_arrival_s, image or a function giving it)."""

    def __init__(self, imu: np.ndarray, range_rows: np.ndarray | None = None,
                 frames: Sequence[tuple[float, float, np.ndarray | Callable[[], np.ndarray]]] = (), camera: str = "camera",
                 exposure_s: float = 0.004) -> None:
        self.imu_rows = np.asarray(imu, dtype=float).reshape(-1, 7)
        self.range_rows = np.zeros((0, 3)) if range_rows is None else np.asarray(range_rows, dtype=float).reshape(-1, 3)
        self.frames = sorted(frames, key=lambda f: f[1])
        self._arrivals = [f[1] for f in self.frames]
        self.camera_name = camera
        self.exposure_s = exposure_s
        self.t_end_s = max([*self.imu_rows[-1:, 0], *self.range_rows[-1:, 0], *self._arrivals, 0.0])
        self.cond = threading.Condition()
        self.t_s = -math.inf
        self._t0: float | None = None
        self._imu_next = 0
        self._range_next = 0
        self.commands: deque[RateCommand] = deque(maxlen=100_000)  # the last ~30 min at 50 Hz
        self.sensors = _StreamSensors(self)
        self.camera = _StreamCamera(self)
        self.autopilot = _RecordingLink(self)

    # lockstep: the scheduler drives the clock
    def advance_to(self, t_s: float) -> None:
        with self.cond:
            self.t_s = max(self.t_s, t_s)
            self.cond.notify_all()

    @property
    def ended(self) -> bool:
        return self.now() > self.t_end_s

    # real time: the wall clock drives it
    def start(self, t0: float) -> None:
        self._t0 = t0
        threading.Thread(target=self._tick, name="stream-clock", daemon=True).start()

    def _tick(self) -> None:
        while not self.ended:
            with self.cond:
                self.cond.notify_all()
            time.sleep(0.002)

    def now(self) -> float:
        return time.monotonic() - self._t0 if self._t0 is not None else self.t_s

    def truth(self):  # noqa: ANN201 - no truth here
        return None


class _StreamSensors:
    def __init__(self, src: StreamSource) -> None:
        self.src = src

    def read(self, timeout_s: float) -> SensorPacket:
        s = self.src
        with s.cond:
            t = s.now()
            i1 = bisect.bisect_right(s.imu_rows[:, 0], t, lo=s._imu_next)
            j1 = bisect.bisect_right(s.range_rows[:, 0], t, lo=s._range_next)
            if i1 == s._imu_next and j1 == s._range_next and timeout_s > 0 and s._t0 is not None:
                s.cond.wait(timeout_s)
                t = s.now()
                i1 = bisect.bisect_right(s.imu_rows[:, 0], t, lo=s._imu_next)
                j1 = bisect.bisect_right(s.range_rows[:, 0], t, lo=s._range_next)
            imu = ImuSamples(s.imu_rows[s._imu_next:i1]) if i1 > s._imu_next else EMPTY_IMU
            rng = RangeSamples(s.range_rows[s._range_next:j1]) if j1 > s._range_next else EMPTY_RANGE
            s._imu_next, s._range_next = i1, j1
        return SensorPacket(imu, rng)

    def close(self) -> None:
        pass


class _StreamCamera:
    def __init__(self, src: StreamSource) -> None:
        self.src = src
        self.name = src.camera_name
        self.skipped = 0
        self._next = 0

    def read(self, timeout_s: float) -> CameraFrame | None:
        s = self.src
        with s.cond:
            k = bisect.bisect_right(s._arrivals, s.now())
            if k <= self._next and timeout_s > 0 and s._t0 is not None:
                s.cond.wait_for(lambda: bisect.bisect_right(s._arrivals, s.now()) > self._next or s.ended, timeout_s)
                k = bisect.bisect_right(s._arrivals, s.now())
            if k <= self._next:
                return None
            self.skipped += k - 1 - self._next
            self._next = k
        t_exp, t_arr, image = s.frames[k - 1]
        if callable(image):
            return CameraFrame(k - 1, self.name, t_exp, t_arr, s.exposure_s, _render=image)
        return CameraFrame(k - 1, self.name, t_exp, t_arr, s.exposure_s, _image=image)

    def close(self) -> None:
        pass


class _RecordingLink:
    """An autopilot link that keeps the commands and acknowledges each at once."""

    def __init__(self, src: StreamSource) -> None:
        self.src = src
        self._t_ack = math.nan

    def send(self, command: RateCommand) -> None:
        self.src.commands.append(command)
        self._t_ack = command.t_s

    def status(self, t_s: float) -> LinkStatus:
        return LinkStatus(t_s, True, self._t_ack, len(self.src.commands), 0, False)

    def close(self) -> None:
        pass


def frames_from_folder(folder: Path, rate_hz: float, delay_s: float, t0_s: float = 0.0) -> list[tuple[float, float, Callable[[], np.ndarray]]]:
    """Every PNG/JPEG of a folder, in name order, as frames at `rate_hz` arriving `delay_s`
    after exposure (read when first used)."""
    paths = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not paths:
        raise RacerError(f"{folder}: no PNG or JPEG images")

    def reader(p: Path) -> Callable[[], np.ndarray]:
        def read() -> np.ndarray:
            bgr = imread(p, cv2.IMREAD_COLOR)
            if bgr is None:
                raise RacerError(f"{p}: not a readable image")
            return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return read

    return [(t0_s + k / rate_hz, t0_s + k / rate_hz + delay_s, reader(p)) for k, p in enumerate(paths)]


def LogReplay(path: Path, camera: str | None = None, delay_s: float = 0.03) -> StreamSource:  # noqa: N802 - a constructor in all but name
    """The IMU, range finder and camera frames of a racer flight log as a StreamSource (a
    frame arrives `delay_s` after its exposure; a log holds the exposure time only). A log
    cut short by a crash replays as far as it reads."""
    from racer.flight.logread import read_topics

    topics = read_topics(Path(path), ["/sensors/imu", "/sensors/range", "/camera/image"])
    imu = np.array([[m["t_s"], *m["accel_body_mps2"], *m["gyro_body_radps"]] for m in topics["/sensors/imu"]], dtype=float).reshape(-1, 7)
    rng = np.array([[m["t_s"], np.nan if m["range_m"] is None else m["range_m"], float(m["valid"])] for m in topics["/sensors/range"]], dtype=float).reshape(-1, 3)
    if not len(imu):
        raise LogError(f"{path}: no /sensors/imu samples to replay")
    frames = []
    names = set()
    for m in topics["/camera/image"]:
        names.add(m["frame_id"])
        if camera is not None and m["frame_id"] != camera:
            continue
        t = m["timestamp"]["sec"] + m["timestamp"]["nsec"] * 1e-9
        frames.append((t, t + delay_s, _jpeg(m["data"])))
    return StreamSource(imu, rng, frames, camera=camera or (sorted(names)[0] if names else "camera"))


def _jpeg(b64: str) -> Callable[[], np.ndarray]:
    def decode() -> np.ndarray:
        import base64

        bgr = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise LogError("a logged camera frame is not a readable JPEG")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return decode
