"""The perception pipeline: frame -> crop/resize -> GateNet -> snake-gate -> gate-prior -> PnP
-> GateMeasurement (or the reason there is none), with the time of every stage.

A plain class: no threads, no clocks beyond timing its own stages. The caller gives the
attitude and the predicted pose at the frame's exposure time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from racer._native import snake_gate
from racer.camera import FisheyeCamera
from racer.errors import GeometryError
from racer.geometry import matrix_from_euler
from racer.track import Gate, Track
from racer.vision.gate_prior import GatePrior, PriorResult, flag_bits, flags_from_bits, prior_for_map
from racer.vision.pnp import ALL_CORNERS, INNER_CORNERS, NO_CORNERS, GateMeasurement, solve
from racer.vision.preprocess import to_network
from racer.vision.runtime import GateNetRuntime

MASK_PX = 360  # snake-gate works on the mask at the paper's 360x360
STAGES = ("preprocess", "gatenet", "snake_gate", "gate_prior", "pnp", "total")


def camera_roll_in_image(world_from_camera: np.ndarray) -> float:
    """Angle (rad, clockwise in the image) of the world's down direction seen by the camera:
    what snake-gate's sampler turns by so that the gate's sides are upright for it."""
    g = world_from_camera.T @ np.array([0.0, 0.0, 1.0])
    return math.atan2(-g[0], g[1])


@dataclass(frozen=True)
class CropMap:
    """Between full-frame pixels and the MASK_PX square of the centre crop."""

    x0: float
    y0: float
    scale: float  # full pixels per mask pixel

    @classmethod
    def for_camera(cls, camera: FisheyeCamera) -> CropMap:
        s = min(camera.width_px, camera.height_px)
        return cls((camera.width_px - s) / 2, (camera.height_px - s) / 2, s / MASK_PX)

    @property
    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x0, self.y0, self.scale)

    def to_full(self, uv_mask: np.ndarray) -> np.ndarray:
        # pixel centres: mask pixel i covers full pixels [i*s, (i+1)*s), centre (i + 0.5) s - 0.5
        return (np.asarray(uv_mask) + 0.5) * self.scale - 0.5 + np.array([self.x0, self.y0])

    def to_mask(self, uv_full: np.ndarray) -> np.ndarray:
        return (np.asarray(uv_full) - np.array([self.x0, self.y0]) + 0.5) / self.scale - 0.5


@dataclass(frozen=True)
class PerceptionResult:
    t_frame_s: float
    measurement: GateMeasurement | None
    reason: str  # "ok" or why there is no measurement
    timings_ms: dict[str, float]
    corners_px: np.ndarray  # (8, 2) after the prior, full-frame pixels
    usable: np.ndarray  # (8,)
    pixels_read: int
    mask_pixels: int
    mask: np.ndarray | None = None  # GateNet's MASK_PX x MASK_PX uint8 mask, for the log
    gatenet_finite: bool = True  # False: the network's output had NaN or inf, and nothing after it ran
    detected_bits: int = 0  # bit i: snake-gate found corner i (order as corners_px)
    accepted_bits: int = 0  # bit i: the gate-prior accepted corner i (without the prior: every detected one)
    corrected_bits: int = 0  # bit i: the gate-prior replaced corner i from its shape


def gate_mask(runtime: GateNetRuntime, frame_rgb: np.ndarray) -> tuple[np.ndarray, float, float]:
    """GateNet's mask of a frame's centre crop at MASK_PX, uint8 (the probability times 255),
    and the pre-processing and network times (ms).

    uint8 rather than float32: the probability is only ever compared with a threshold, and
    a quarter of the bytes keeps the whole mask in the cache for the corner finder, which
    reads it scattered (snake-gate after GateNet: 0.024 -> 0.019 ms). The 160 px output is
    quantised before it is resized, so the resize works on bytes too. A non-finite output
    gives an empty mask: the frame must not be used."""
    t0 = time.perf_counter()
    x = to_network(frame_rgb, runtime.input_size_px)
    t1 = time.perf_counter()
    prob = runtime.infer(x)
    if not np.isfinite(prob).all():
        return np.zeros((0, 0), np.uint8), (t1 - t0) * 1e3, (time.perf_counter() - t1) * 1e3
    mask = cv2.resize(cv2.convertScaleAbs(prob, alpha=255.0), (MASK_PX, MASK_PX), interpolation=cv2.INTER_LINEAR)
    t2 = time.perf_counter()
    return mask, (t1 - t0) * 1e3, (t2 - t1) * 1e3


@dataclass
class PerceptionPipeline:
    runtime: GateNetRuntime
    camera: FisheyeCamera
    prior: GatePrior = field(default_factory=GatePrior)
    use_prior: bool = True
    mask_px: int = 0  # experiments only (paper Fig. S2): GateNet's mask eroded (< 0) or dilated by this many pixels of the 360 px mask
    # ours: a network trained on masks of the face's band still marks the frame's inner sides
    # seen through the opening, so its inner corners are the silhouette's and the PnP moves
    # them to the near face (see `silhouette_corners`); False takes them as the near face's
    face_opening_is_silhouette: bool = True
    # ours: where the gate-prior replaced corners and 3 or more accepted ones remain, the PnP
    # takes those alone. The replacements are drawn in the perspective of the estimate; with a
    # believed gate metres off they confirm its error (austin, gates 5 m off, g2: fixes 17-25
    # deg off in yaw and 2.6 m aside from 2 seen corners and 2 drawn ones). False: the
    # paper's, all of them
    solve_without_corrected: bool = True
    # ours: and there with the yaw held at the estimate's (solve's hold_yaw). Not for a map whose
    # gates may be turned (Track.gate_yaw_error_deg): the estimate's yaw against the gate is
    # then off by the gate's turn; held, the fix keeps it while fixes from all 8 corners turn
    # with the gate, and the two disagree by metres (3 m at 8 m from a gate turned 20 deg)
    hold_yaw_without_corrected: bool = True
    drop_outlier: bool = True  # ours: the PnP leaves out one wrong corner (racer.vision.pnp OUTLIER_ABOVE_PX); False: the paper's, every corner

    @classmethod
    def for_map(cls, runtime: GateNetRuntime, camera: FisheyeCamera, track: Track, **kwargs) -> PerceptionPipeline:  # noqa: ANN003 - the other fields
        """The pipeline for the believed `track`, as far off as it declares its gates may be
        (Track.gate_position_error_m, gate_yaw_error_deg)."""
        return cls(runtime, camera, prior=prior_for_map(track.gate_position_error_m, track.gate_yaw_error_deg),
                   hold_yaw_without_corrected=track.gate_yaw_error_deg <= 0, **kwargs)

    def __post_init__(self) -> None:
        self.crop = CropMap.for_camera(self.camera)
        config = getattr(self.runtime, "config", None)  # a model without racer's metadata: the older convention
        self.mask_shows = config.mask_shows if config is not None else "silhouette"

    @property
    def silhouette_corners(self) -> np.ndarray:
        """Which corners the PnP takes as the silhouette's (8 bools): all of a silhouette mask's;
        of a face mask's the inner four. Measured on 16 flights' frames (austin, generated climb
        and random tracks) through the shipped lite GateNet: its inner corners lie 3.7-5.3 px
        (median, full frame) from the silhouette's against 6.4-7.1 px from the near face's, its
        outer ones 3.9-5.5 px from either; re-solved so, fixes within 4 m of the gate err 0.13 m
        (median) against 0.20 m, and no worse further out."""
        if self.mask_shows == "silhouette":
            return ALL_CORNERS
        return INNER_CORNERS if self.face_opening_is_silhouette else NO_CORNERS

    def pnp_corners(self, usable: np.ndarray, accepted_bits: int, corrected_bits: int) -> tuple[np.ndarray, bool]:
        """Which corners the PnP solves on (8 bools) and whether it holds the yaw: the accepted
        ones alone where the gate-prior replaced some and 3 or more accepted remain
        (solve_without_corrected), else every usable one."""
        if self.solve_without_corrected and corrected_bits and accepted_bits.bit_count() >= 3:
            return flags_from_bits(accepted_bits), self.hold_yaw_without_corrected
        return np.asarray(usable, dtype=bool), False

    def gate_mask(self, frame_rgb: np.ndarray) -> tuple[np.ndarray, float, float]:
        """GateNet's mask of a frame (see `gate_mask`)."""
        return gate_mask(self.runtime, frame_rgb)

    def process(self, frame_rgb: np.ndarray, t_frame_s: float, gate: Gate, attitude_rad: tuple[float, float, float],
                predicted_ned_m: np.ndarray) -> PerceptionResult:
        """attitude_rad: (roll, pitch, yaw) estimate of the body at the exposure; the yaw and
        predicted_ned_m place the prior."""
        t_start = time.perf_counter()
        mask, t_pre, t_net = self.gate_mask(frame_rgb)
        if self.mask_px and mask.size:
            kernel = np.ones((2 * abs(self.mask_px) + 1,) * 2, np.uint8)
            mask = cv2.erode(mask, kernel) if self.mask_px < 0 else cv2.dilate(mask, kernel)
        if mask.size == 0:
            timings = {"preprocess": t_pre, "gatenet": t_net, "total": (time.perf_counter() - t_start) * 1e3}
            return PerceptionResult(t_frame_s, None, "GateNet output not finite", timings, np.full((8, 2), np.nan), np.zeros(8, bool), 0, 0, None, False)
        return self.process_mask(mask, t_frame_s, gate, attitude_rad, predicted_ned_m, {"preprocess": t_pre, "gatenet": t_net}, t_start)

    def process_mask(self, mask: np.ndarray, t_frame_s: float, gate: Gate, attitude_rad: tuple[float, float, float], predicted_ned_m: np.ndarray,
                     timings: dict[str, float] | None = None, t_start: float | None = None) -> PerceptionResult:
        """The stages after GateNet, on a MASK_PX x MASK_PX mask (uint8, gate at 128 or more, or
        float32 probabilities)."""
        t_start = time.perf_counter() if t_start is None else t_start
        timings = dict(timings or {"preprocess": 0.0, "gatenet": 0.0})
        roll, pitch, yaw = attitude_rad
        wfb = matrix_from_euler(roll, pitch, yaw)
        wfc, cam_pos = self.camera.world_from_camera(wfb, predicted_ned_m)
        roll_in_image = camera_roll_in_image(wfc)  # the attitude estimate's, as the sampler's de-rotation
        t0 = time.perf_counter()
        det = snake_gate(mask, roll_rad=roll_in_image)
        t1 = time.perf_counter()
        timings["snake_gate"] = (t1 - t0) * 1e3
        if not det.found:
            timings["total"] = (time.perf_counter() - t_start) * 1e3  # the later stages did not run
            return PerceptionResult(t_frame_s, None, "no gate in the mask", timings, np.full((8, 2), np.nan), np.zeros(8, bool), det.pixels_read, mask.size, mask)
        detected = det.valid & np.isfinite(det.corners).all(axis=1)
        if self.use_prior:
            pr: PriorResult = self.prior.step_in_image(t_frame_s, det, gate, self.camera, wfc, cam_pos, self.crop.as_tuple)
            corners, usable, accepted, corrected = pr.corners_px, pr.usable, pr.accepted_bits, pr.corrected_bits
        else:
            corners, usable = self.crop.to_full(det.corners), detected
            accepted, corrected = flag_bits(detected), 0
        t2 = time.perf_counter()
        timings["gate_prior"] = (t2 - t1) * 1e3
        measurement, reason = None, "ok"
        t3 = t2
        if usable.sum() < 3:
            reason = f"{int(usable.sum())} usable corners (3 needed)"
        else:
            use, hold_yaw = self.pnp_corners(usable, accepted, corrected)
            try:
                measurement = solve(t_frame_s, gate, self.camera, corners, use, roll, pitch, predicted_ned_m, yaw, self.mask_shows, self.silhouette_corners,
                                    hold_yaw=hold_yaw, drop_outlier=self.drop_outlier)
            except GeometryError as exc:
                reason = f"PnP: {exc}"
            t3 = time.perf_counter()
            timings["pnp"] = (t3 - t2) * 1e3
        timings["total"] = (t3 - t_start) * 1e3
        return PerceptionResult(t_frame_s, measurement, reason, timings, corners, usable, det.pixels_read, mask.size, mask,
                                detected_bits=flag_bits(detected), accepted_bits=accepted, corrected_bits=corrected)
