"""Typed messages between the parts of racer, at the bottom of the house: the world (simulated
or real) and the onboard program talk only in these.

Each message carries the time its data was sampled (`t_s`, seconds on the flight clock, t = 0
at the start of the flight); frames and units are in the field names. Sensor messages are
batches of rows (numpy, one row a sample, the sample time in column 0): the IMU gives 430
samples a second and a Python object per sample would cost more than the estimator's update.
Nothing here imports the rest of racer beyond the geometry helpers.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from racer.geometry import euler_from_quat, matrix_from_quat

# Columns of an IMU row and a range row.
IMU_COLUMNS = ("t_s", "accel_x_mps2", "accel_y_mps2", "accel_z_mps2", "gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
RANGE_COLUMNS = ("t_s", "range_m", "valid")
# Columns of a ground-truth row (the simulator's; rust/quadsim via src/sim.rs TRUTH_COLUMNS).
T, POS, VEL, QUAT, RATE, MOTORS, SPECIFIC_FORCE, ON_GROUND = 0, slice(1, 4), slice(4, 7), slice(7, 11), slice(11, 14), slice(14, 18), slice(18, 21), 21
TRUTH_WIDTH = 22


def _rows(a: np.ndarray, width: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{what}: expected rows of {width} columns, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class _Rows:
    """Samples in time order, one row each, the sample time (s, flight clock) in column 0.
    Non-finite values are passed on as read: judging them is the failsafe's job."""

    rows: np.ndarray
    WIDTH = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", _rows(self.rows, self.WIDTH, type(self).__name__))

    @property
    def t_s(self) -> float:
        return float(self.rows[-1, 0]) if len(self.rows) else math.nan

    def __len__(self) -> int:
        return len(self.rows)


class ImuSamples(_Rows):
    """IMU samples, (N, 7): t_s, specific force body FRD (m/s^2), rate body FRD (rad/s)."""

    WIDTH = 7


class RangeSamples(_Rows):
    """Downward range-finder samples, (N, 3): t_s, range along the body z axis (m, NaN when
    none), valid 0/1."""

    WIDTH = 3


@dataclass(frozen=True)
class SensorPacket:
    """What a sensor source gives in one read: IMU and range samples since the last read."""

    imu: ImuSamples
    range: RangeSamples


EMPTY_IMU = ImuSamples(np.zeros((0, 7)))
EMPTY_RANGE = RangeSamples(np.zeros((0, 3)))


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One camera image. `image` is RGB uint8 (H, W, 3). A simulated camera may hand the image
    over as a function that renders it on first read, so that a frame a busy vision thread
    skips costs nothing."""

    index: int
    camera: str
    t_exposure_s: float  # middle of the exposure, flight clock
    t_arrival_s: float  # when the onboard program got it, flight clock
    exposure_duration_s: float
    _image: np.ndarray | None = field(default=None, repr=False)
    _render: Callable[[], np.ndarray] | None = field(default=None, repr=False)

    @property
    def t_s(self) -> float:
        return self.t_exposure_s

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            if self._render is None:
                raise ValueError(f"camera frame {self.index} has no image")
            object.__setattr__(self, "_image", self._render())
            object.__setattr__(self, "_render", None)
        return self._image  # type: ignore[return-value]


@dataclass(frozen=True)
class StateSample:
    """Vehicle state, true or estimated: NED world, FRD body."""

    t_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    attitude_world_from_body: np.ndarray  # quaternion w, x, y, z
    rate_body_radps: np.ndarray

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw)."""
        return euler_from_quat(self.attitude_world_from_body)

    @property
    def world_from_body(self) -> np.ndarray:
        return matrix_from_quat(self.attitude_world_from_body)

    @property
    def height_m(self) -> float:
        return -float(self.position_ned_m[2])

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.position_ned_m).all() and np.isfinite(self.velocity_ned_mps).all() and np.isfinite(self.attitude_world_from_body).all())

    def to_record(self) -> dict:
        return {
            "t_s": self.t_s,
            "position_ned_m": self.position_ned_m.tolist(),
            "velocity_ned_mps": self.velocity_ned_mps.tolist(),
            "attitude_world_from_body": self.attitude_world_from_body.tolist(),
            "rate_body_radps": self.rate_body_radps.tolist(),
        }


def state_from_truth_row(row: np.ndarray) -> StateSample:
    return StateSample(float(row[T]), row[POS].copy(), row[VEL].copy(), row[QUAT].copy(), row[RATE].copy())


@dataclass(frozen=True)
class TruthSamples:
    """Ground truth of a simulated flight, (N, TRUTH_WIDTH) rows (columns above): for the
    referee and the log only; the onboard program never sees it."""

    rows: np.ndarray

    @property
    def t_s(self) -> float:
        return float(self.rows[-1, T]) if len(self.rows) else math.nan


@dataclass(frozen=True)
class RateCommand:
    """What the flight program sends the rate controller at 50 Hz: body rates (FRD) and
    collective throttle."""

    t_s: float
    roll_rate_radps: float
    pitch_rate_radps: float
    yaw_rate_radps: float
    throttle_frac: float
    armed: bool = True

    def to_record(self) -> dict:
        return {
            "t_s": self.t_s,
            "roll_rate_radps": self.roll_rate_radps,
            "pitch_rate_radps": self.pitch_rate_radps,
            "yaw_rate_radps": self.yaw_rate_radps,
            "throttle_frac": self.throttle_frac,
            "armed": self.armed,
        }


def disarmed(t_s: float) -> RateCommand:
    """The safe command: motors stopped."""
    return RateCommand(t_s, 0.0, 0.0, 0.0, 0.0, armed=False)


@dataclass(frozen=True)
class LinkStatus:
    """What an autopilot link knows of the autopilot."""

    t_s: float  # when this status was read, flight clock
    connected: bool
    t_last_ack_s: float  # flight-clock time of the autopilot's last sign of life (NaN: never)
    commands_sent: int
    commands_lost: int  # sent but known not to have arrived (0 where the link cannot tell)
    autopilot_failsafe: bool  # the autopilot itself is in its own failsafe (no commands for a while)


@dataclass(frozen=True)
class GateMeasurement:
    """A position fix from one gate in one frame (paper: "Localization via perspective-n-point")."""

    t_frame_s: float  # exposure time of the frame
    gate_index: int
    position_ned_m: np.ndarray  # drone (body origin) in the world, through the gate's map pose
    yaw_rad: float  # body yaw from the attitude-aided solution
    relative_yaw_rad: float  # body yaw less the gate's yaw
    corners_used: int
    residual_px: float  # RMS reprojection error of the attitude-aided solution
    plain_position_ned_m: np.ndarray | None  # OpenCV's six-DoF solution, for comparison
    distance_m: float = math.nan  # from the drone to the gate's centre, by this solution
    mount_yaw_rad: float = math.nan  # the believed camera mount's yaw error plain PnP's view of the vertical shows (racer.vision.mount); NaN: not seen
    dropped_corner: int | None = None  # the corner (0-7, outer then inner) the PnP left out as an outlier, if any
    residual_all_px: float | None = None  # where one was left out, the residual with every corner in (what the estimator judges the fix by)

    @property
    def judged_residual_px(self) -> float:
        """The residual the estimator takes or refuses the fix by: every corner's."""
        return self.residual_px if self.residual_all_px is None else self.residual_all_px

    @property
    def t_s(self) -> float:
        return self.t_frame_s

    def to_record(self) -> dict:
        return {
            "t_frame_s": self.t_frame_s,
            "gate_index": self.gate_index,
            "position_ned_m": self.position_ned_m.tolist(),
            "yaw_rad": self.yaw_rad,
            "relative_yaw_rad": self.relative_yaw_rad,
            "corners_used": self.corners_used,
            "residual_px": self.residual_px,
            "plain_position_ned_m": None if self.plain_position_ned_m is None else self.plain_position_ned_m.tolist(),
            "distance_m": self.distance_m,
            "mount_yaw_rad": self.mount_yaw_rad,
            "dropped_corner": self.dropped_corner,
            "residual_all_px": self.residual_all_px,
        }


class FailsafeKind(str, enum.Enum):
    IMU_SILENT = "imu-silent"
    IMU_STUCK = "imu-stuck"
    IMU_NONFINITE = "imu-nonfinite"
    CAMERA_LOST = "camera-lost"
    CAMERA_FROZEN = "camera-frozen"
    GATENET_NONFINITE = "gatenet-nonfinite"
    THREAD_STALLED = "thread-stalled"
    LINK_LOST = "link-lost"
    ESTIMATE_DIVERGED = "estimate-diverged"
    OUT_OF_BOUNDS = "out-of-bounds"


class FailsafeAction(str, enum.Enum):
    """What the flight program does about a fault, mildest first; the strongest active one
    wins."""

    CONTINUE = "continue"  # fly on, on odometry (short vision outages, as the paper does)
    LEVEL_AND_SLOW = "level-and-slow"  # level, brake to a hover, hold the height
    DESCEND = "descend"  # level, brake, sink slowly to the floor and disarm there
    DISARM = "disarm"  # motors off now

    @property
    def severity(self) -> int:
        return _SEVERITY[self]


_SEVERITY = {FailsafeAction.CONTINUE: 0, FailsafeAction.LEVEL_AND_SLOW: 1, FailsafeAction.DESCEND: 2, FailsafeAction.DISARM: 3}


@dataclass(frozen=True)
class FailsafeEvent:
    """A fault seen (`cleared` False) or gone (`cleared` True), with what was done about it."""

    t_s: float  # when it was detected (or cleared), flight clock
    kind: FailsafeKind
    action: FailsafeAction
    reason: str
    t_fault_s: float  # the earliest time the evidence points at (the last good sample, say)
    cleared: bool = False

    def to_record(self) -> dict:
        return {"t_s": self.t_s, "kind": self.kind.value, "action": self.action.value, "reason": self.reason,
                "t_fault_s": self.t_fault_s, "cleared": self.cleared}
