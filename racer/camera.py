"""The Racer AI's cameras: calibration files, the fisheye projection and frame timing.

A calibration file (see calib/racer_ai.yaml) holds the intrinsics in ROS CameraInfo style, the
`equidistant` (Kannala-Brandt) distortion model that OpenCV's cv2.fisheye uses, and for each of
the four cameras its `body_from_camera` mounting. The camera frame is OpenCV's: x right, y down,
z forward (the optical axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from racer.config import SafeName, StrictModel, is_path, load_model
from racer.errors import ConfigError
from racer.geometry import rot_y, rot_z

CALIB_DIR = Path(__file__).resolve().parent.parent / "calib"
DEFAULT_CALIBRATION = "racer_ai"

# Rays further than this from the optical axis are never imaged (the lens sees about 65 deg
# into the corners; the margin keeps the projection monotonic for clipping).
MAX_OFF_AXIS_RAD = math.radians(100.0)


MIN_FOCAL_PX = 10.0  # ours: below, a pixel spans over 5 degrees: no camera a drone races with
MAX_IMAGE_PX = 4096  # ours: a side; the renderer and GateNet hold a few full frames (16384^2 ran out of memory)


class CalibrationSpec(StrictModel):
    image_width: Annotated[int, Field(ge=16, le=MAX_IMAGE_PX)]
    image_height: Annotated[int, Field(ge=16, le=MAX_IMAGE_PX)]
    distortion_model: Literal["equidistant"]
    distortion_coefficients: Annotated[list[Annotated[float, Field(ge=-10, le=10)]], Field(min_length=4, max_length=4)]
    camera_matrix: Annotated[list[Annotated[float, Field(ge=-1e5, le=1e5)]], Field(min_length=9, max_length=9)]

    @field_validator("camera_matrix")
    @classmethod
    def _pinhole_matrix(cls, k: list[float]) -> list[float]:
        if k[0] < MIN_FOCAL_PX or k[4] < MIN_FOCAL_PX:
            raise ValueError(f"fx (element 0) and fy (element 4) must be at least {MIN_FOCAL_PX} px, got {k[0]} and {k[4]}")
        if k[1] != 0 or k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
            raise ValueError("expected [fx, 0, cx, 0, fy, cy, 0, 0, 1]")
        return k

    @model_validator(mode="after")
    def _lens_images_the_frame(self) -> CalibrationSpec:
        """The principal point on the image, and a lens that never folds over: the distorted
        angle grows with the true one up to MAX_OFF_AXIS_RAD and reaches the image's corners."""
        fx, cx, fy, cy = self.camera_matrix[0], self.camera_matrix[2], self.camera_matrix[4], self.camera_matrix[5]
        if not (0 <= cx <= self.image_width and 0 <= cy <= self.image_height):
            raise ValueError(f"principal point ({cx}, {cy}) px is off the {self.image_width}x{self.image_height} image")
        k1, k2, k3, k4 = self.distortion_coefficients
        th = np.linspace(0.0, MAX_OFF_AXIS_RAD, 721)
        t2 = th * th
        theta_d = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        slope = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        # the angles the image needs: up to where the distorted angle reaches its farthest
        # corner (all of MAX_OFF_AXIS_RAD for a circular fisheye, whose corners are dark)
        corner = math.hypot(max(cx, self.image_width - cx) / fx, max(cy, self.image_height - cy) / fy)
        reached = np.flatnonzero(theta_d >= corner)
        needed = th <= (th[reached[0]] if len(reached) else MAX_OFF_AXIS_RAD)
        if slope[needed].min() <= 0:
            bad = math.degrees(th[int(np.argmax((slope <= 0) & needed))])
            raise ValueError(f"distortion_coefficients: the lens folds over {bad:.0f} deg off the axis, inside the image (the distorted angle must grow with the angle)")
        return self


class MountSpec(StrictModel):
    translation_m: tuple[Annotated[float, Field(ge=-2, le=2)], Annotated[float, Field(ge=-2, le=2)], Annotated[float, Field(ge=-2, le=2)]]
    yaw_deg: Annotated[float, Field(ge=-180, le=180)]
    tilt_up_deg: Annotated[float, Field(ge=-90, le=90)]


class CameraSpec(StrictModel):
    name: SafeName
    calibration: CalibrationSpec
    body_from_camera: MountSpec


class TimingSpec(StrictModel):
    fixed_delay_s: Annotated[float, Field(ge=0, le=2.0)]
    variable_delay_s: Annotated[float, Field(ge=0, le=2.0)]
    drop_probability: Annotated[float, Field(ge=0, lt=1.0)]


class CameraSetSpec(StrictModel):
    average_calibration: CalibrationSpec | None = None
    rate_hz: Annotated[float, Field(gt=0, le=1000)]
    shutter: Literal["global"]
    exposure_s: Annotated[float, Field(ge=0, le=0.05)]
    timing: TimingSpec
    cameras: Annotated[list[CameraSpec], Field(min_length=1)]

    @model_validator(mode="after")
    def _unique_names(self) -> CameraSetSpec:
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError("cameras: two cameras share a name")
        return self


@dataclass(frozen=True)
class FisheyeCamera:
    """One calibrated camera: projection, unprojection and its mounting on the body."""

    name: str
    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    k: tuple[float, float, float, float]
    body_from_camera: np.ndarray  # 3x3 rotation, camera (OpenCV) axes to body FRD axes
    camera_in_body_m: np.ndarray

    @cached_property
    def lens(self) -> tuple[float, float, float, float, tuple[float, float, float, float]]:
        """(fx, fy, cx, cy, k): the lens as racer._native's fisheye functions take it."""
        return (self.fx_px, self.fy_px, self.cx_px, self.cy_px, self.k)

    def distort_theta(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        k1, k2, k3, k4 = self.k
        return theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def undistort_theta(self, theta_d: np.ndarray) -> np.ndarray:
        """Inverse of distort_theta by Newton's method (monotonic over the lens's range)."""
        theta = np.array(theta_d, dtype=float, copy=True)
        k1, k2, k3, k4 = self.k
        for _ in range(8):
            t2 = theta * theta
            f = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - theta_d
            df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
            theta = theta - f / df
        return theta

    def project(self, points_cam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (N, 3) in the camera frame to pixels (N, 2) and a flag for points the lens
        images at all (less than MAX_OFF_AXIS_RAD off the axis)."""
        p = np.asarray(points_cam_m, dtype=float).reshape(-1, 3)
        r = np.hypot(p[:, 0], p[:, 1])
        theta = np.arctan2(r, p[:, 2])
        theta_d = self.distort_theta(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-12), 1.0 / np.maximum(p[:, 2], 1e-12))
        uv = np.empty((p.shape[0], 2))
        uv[:, 0] = self.fx_px * p[:, 0] * scale + self.cx_px
        uv[:, 1] = self.fy_px * p[:, 1] * scale + self.cy_px
        return uv, theta < MAX_OFF_AXIS_RAD

    def unproject(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) to unit rays (N, 3) in the camera frame."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        mx = (uv[:, 0] - self.cx_px) / self.fx_px
        my = (uv[:, 1] - self.cy_px) / self.fy_px
        theta_d = np.hypot(mx, my)
        theta = self.undistort_theta(theta_d)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(theta_d > 1e-12, np.sin(theta) / np.maximum(theta_d, 1e-12), 1.0)
        return np.stack([mx * s, my * s, np.cos(theta)], axis=1)

    @cached_property
    def pixel_rays(self) -> np.ndarray:
        """Unit ray of every pixel centre, (H, W, 3) float32, computed once."""
        u, v = np.meshgrid(np.arange(self.width_px) + 0.0, np.arange(self.height_px) + 0.0)
        rays = self.unproject(np.stack([u.ravel(), v.ravel()], axis=1))
        return rays.reshape(self.height_px, self.width_px, 3).astype(np.float32)

    def world_from_camera(self, world_from_body: np.ndarray, body_in_world_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and position of the camera in the world for a body pose."""
        rot = world_from_body @ self.body_from_camera
        pos = np.asarray(body_in_world_m, dtype=float) + world_from_body @ self.camera_in_body_m
        return rot, pos


@dataclass(frozen=True)
class FrameTiming:
    rate_hz: float
    exposure_s: float
    fixed_delay_s: float
    variable_delay_s: float
    drop_probability: float


@dataclass(frozen=True)
class CameraSet:
    cameras: tuple[FisheyeCamera, ...]
    timing: FrameTiming
    source: str

    def camera(self, name: str) -> FisheyeCamera:
        for c in self.cameras:
            if c.name == name:
                return c
        names = ", ".join(c.name for c in self.cameras)
        raise ConfigError(self.source, "cameras", f"no camera named {name!r} (have: {names})")

    def active(self, side: str) -> FisheyeCamera:
        """The centre camera of the left or right pair, the one the controller aligns."""
        return self.camera(f"{side}_centre")


def body_from_camera_rotation(yaw_rad: float, tilt_up_rad: float) -> np.ndarray:
    """Camera (x right, y down, z forward) to body FRD for a camera looking along body x,
    turned by `yaw_rad` (positive right) and tilted up by `tilt_up_rad`."""
    # Camera axes expressed in a body-aligned "look" frame: z_cam = forward, x_cam = right,
    # y_cam = down.
    look_from_camera = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return rot_z(yaw_rad) @ rot_y(tilt_up_rad) @ look_from_camera


def build_camera(spec: CameraSpec) -> FisheyeCamera:
    c = spec.calibration
    k = c.camera_matrix
    m = spec.body_from_camera
    return FisheyeCamera(
        name=spec.name,
        width_px=c.image_width,
        height_px=c.image_height,
        fx_px=k[0],
        fy_px=k[4],
        cx_px=k[2],
        cy_px=k[5],
        k=tuple(c.distortion_coefficients),  # type: ignore[arg-type]
        body_from_camera=body_from_camera_rotation(math.radians(m.yaw_deg), math.radians(m.tilt_up_deg)),
        camera_in_body_m=np.array(m.translation_m, dtype=float),
    )


def load_camera_set(name_or_path: str | Path = DEFAULT_CALIBRATION) -> CameraSet:
    """A calibration in calib/ by name ('racer_ai') or a path; raises ConfigError."""
    if is_path(str(name_or_path)):
        path = Path(name_or_path)
    else:
        shipped = sorted(p.stem for p in CALIB_DIR.glob("*.yaml"))
        if str(name_or_path) not in shipped:
            raise ConfigError(str(name_or_path)[:80], "", f"not a shipped calibration (shipped: {', '.join(shipped)}); a file path ends in .yaml or holds a /")
        path = CALIB_DIR / f"{name_or_path}.yaml"
    spec = load_model(path, CameraSetSpec)
    t = spec.timing
    return CameraSet(
        cameras=tuple(build_camera(c) for c in spec.cameras),
        timing=FrameTiming(spec.rate_hz, spec.exposure_s, t.fixed_delay_s, t.variable_delay_s, t.drop_probability),
        source=str(path),
    )


class FrameClock:
    """When frames are exposed and when each reaches the vision thread.

    Frames are exposed at `rate_hz` on the simulated clock; each arrives after the fixed delay
    plus a uniform variable delay, or is dropped with `drop_probability`. Seeded, so a flight
    replays exactly.
    """

    def __init__(self, timing: FrameTiming, seed: int) -> None:
        self.timing = timing
        self._rng = np.random.default_rng(seed)
        self._next_index = 0

    def next_frame(self) -> tuple[int, float, float | None]:
        """(frame index, exposure mid time s, arrival time s or None when dropped)."""
        i = self._next_index
        self._next_index += 1
        t_exposure = i / self.timing.rate_hz
        if self._rng.random() < self.timing.drop_probability:
            return i, t_exposure, None
        delay = self.timing.fixed_delay_s + self.timing.variable_delay_s * self._rng.random()
        return i, t_exposure, t_exposure + delay
