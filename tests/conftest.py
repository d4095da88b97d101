import copy
import os

import pytest

from racer.sim.vehicle import load_vehicle, native_params
from racer.track import load_track


@pytest.fixture(scope="session", autouse=True)
def _bound_cache(tmp_path_factory):
    """The lap bounds the flights' summaries remember (racer/bound.py) go to a folder of this
    session, for the CLI's subprocesses too, never into the user's ~/.cache."""
    os.environ["RACER_CACHE_DIR"] = str(tmp_path_factory.mktemp("racer-cache"))
    yield


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="session")
def demo_track():
    return load_track("demo")


@pytest.fixture
def sim_params(vehicle):
    """Native parameters at sea level, a fresh copy per test to modify freely."""
    return copy.deepcopy(native_params(vehicle, 1.225))


# ---- fake camera and IMU: scripted streams behind the ports (racer.flight.sources) ----------
import numpy as np  # noqa: E402

from racer.flight.sources import StreamSource  # noqa: E402

IMU_HZ, RANGE_HZ, CAMERA_HZ = 430.0, 120.0, 60.0


def resting_imu(duration_s: float, seed: int = 0, height_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """IMU and range rows of a drone standing level: gravity's reaction plus BMI088-like
    noise, quantised as the sensor does (7e-4 g, 1e-3 rad/s); the range finder sees its
    height (plus the podium's 0.05 m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1 / IMU_HZ)
    accel = np.array([0.0, 0.0, -9.81]) + rng.normal(0, 0.025, (len(t), 3))
    gyro = rng.normal(0, 0.0036, (len(t), 3))
    imu = np.column_stack([t, np.round(accel / 0.00686) * 0.00686, np.round(gyro / 1e-3) * 1e-3])
    tr = np.arange(0.0, duration_s, 1 / RANGE_HZ)
    rng_rows = np.column_stack([tr, np.full(len(tr), height_m + 0.05) + rng.normal(0, 0.025, len(tr)), np.ones(len(tr))])
    return imu, rng_rows


@pytest.fixture
def fake_drone():
    """make(duration_s, frames=None, delay_s=0.03): a StreamSource with a resting IMU and range
    finder and, if given, camera frames (a list of RGB images, shown in turn at 60 Hz)."""

    def make(duration_s: float, frames: list[np.ndarray] | None = None, delay_s: float = 0.03, seed: int = 0) -> StreamSource:
        imu, rng_rows = resting_imu(duration_s, seed)
        timed = []
        if frames:
            n = int(duration_s * CAMERA_HZ)
            timed = [(k / CAMERA_HZ, k / CAMERA_HZ + delay_s, frames[k % len(frames)]) for k in range(n)]
        return StreamSource(imu, rng_rows, timed, camera="right_centre")

    return make


@pytest.fixture(scope="session")
def rendered_frames(demo_track):
    """A few rendered frames of the demo track from the podium (noise differs frame to frame)."""
    from racer.camera import load_camera_set
    from racer.messages import StateSample
    from racer.sim.camera_feed import SimulatedCamera
    from racer.sim.scenery import environment

    cam = SimulatedCamera(load_camera_set(), "right", demo_track, environment("warehouse"), seed=1)
    yaw = demo_track.podium_yaw_rad
    state = StateSample(0.0, demo_track.podium_ned_m + np.array([0.0, 0.0, -1.0]), np.zeros(3),
                        np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]), np.zeros(3))
    return [cam.render_at(state).image for _ in range(4)]


DELETE = object()  # `mutated`'s value for "remove this key"


def mutated(base: dict, path: str, value: object) -> dict:
    """A copy of a parsed file with the value at a dotted path (list items by number) replaced,
    or removed when `value` is DELETE: one broken field at a time, for the hostile-input tests."""
    d = copy.deepcopy(base)
    *head, last = path.split(".")
    node = d
    for k in head:
        node = node[int(k)] if isinstance(node, list) else node[k]
    key = int(last) if isinstance(node, list) else last
    if value is DELETE:
        del node[key]
    else:
        node[key] = value
    return d
