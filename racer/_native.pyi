"""Type stub of the compiled module (src/). Kept by hand; it must match src/lib.rs."""

import numpy as np
import numpy.typing as npt

TRUTH_COLUMNS: int

# FisheyeCamera.lens: (fx, fy, cx, cy, k), the one lens argument of every binding that projects
Lens = tuple[float, float, float, float, tuple[float, float, float, float]]

class RacerError(Exception): ...
class ParameterError(RacerError): ...
class GeometryError(RacerError): ...
class EstimationError(RacerError): ...

class QuadSimulator:
    """The simulated Racer AI on a lockstep clock (rust/quadsim)."""

    def __init__(self, params: dict, position_ned_m: list[float], yaw_rad: float, seed: int, on_ground: bool = True) -> None: ...
    def set_command(self, roll_rate_radps: float, pitch_rate_radps: float, yaw_rate_radps: float, throttle_frac: float) -> None: ...
    def advance_to(self, t_end_s: float) -> None: ...
    @property
    def time_s(self) -> float: ...
    @property
    def physics_steps(self) -> int: ...
    @property
    def wind_ned_mps(self) -> list[float]: ...
    @property
    def motor_mix(self) -> list[float]: ...
    @property
    def imu_biases(self) -> tuple[list[float], list[float]]: ...
    def state_row(self) -> npt.NDArray[np.float64]: ...
    def drain_imu(self) -> npt.NDArray[np.float64]: ...
    def drain_range(self) -> npt.NDArray[np.float64]: ...
    def drain_truth(self) -> npt.NDArray[np.float64]: ...

def fill_polygons(
    image: npt.NDArray[np.uint8],
    points: npt.NDArray[np.float64],
    starts: npt.NDArray[np.int64],
    values: npt.NDArray[np.uint8],
) -> None:
    """Fills polygons into image ((H, W) or (H, W, C) uint8) in order by the pixel-centre rule
    (rust/raster); polygon k is points[starts[k]:starts[k + 1]], filled with values[k]."""

def fill_textured(
    image: npt.NDArray[np.uint8],
    points: npt.NDArray[np.float64],
    starts: npt.NDArray[np.int64],
    texture: npt.NDArray[np.int64],
    homography: npt.NDArray[np.float32],
    tint: npt.NDArray[np.float32],
    repeat: npt.NDArray[np.bool_],
    cutout: npt.NDArray[np.bool_],
    flat: npt.NDArray[np.uint8],
    textures: list[list[npt.NDArray[np.uint8]]],
    rays: npt.NDArray[np.float32],
) -> None:
    """fill_polygons for an (H, W, 3) image whose polygons may be textured: polygon k flat
    flat[k] when texture[k] is -1, else the texel of textures[texture[k]] (pyramid levels,
    finest first) where the pixel's ray (rays, camera frame) meets the quad, through
    homography[k] ((s w, t w, w) = H ray), times tint[k], repeating where repeat[k], black
    texels holes where cutout[k]; otherwise the same pixels as fill_polygons.
    Releases the GIL."""

def blur_passes(image: npt.NDArray[np.uint8], shifts: list[tuple[int, int]]) -> None:
    """In place ((H, W) or (H, W, C) uint8, C-contiguous): for each (dx, dy), every pixel
    averaged with the one (dx, dy) before it, rounded half to even; uncovered strips kept
    (rust/raster effects; at most 64 passes). Releases the GIL."""

def vignette_and_noise(image: npt.NDArray[np.uint8], gain: npt.NDArray[np.uint8], add: npt.NDArray[np.uint8], sub: npt.NDArray[np.uint8]) -> None:
    """In place: image = saturate(saturate(round(image * gain / 255) + add) - sub), all of one
    shape, uint8, C-contiguous (rust/raster effects). Releases the GIL."""

class RowLayout:
    """How sample rows of `width` numbers become JSON objects (rust/logrows): fields are
    (key, first column, kind "number" | "array" | "bool", count)."""

    def __init__(self, fields: list[tuple[str, int, str, int]], width: int) -> None: ...
    @property
    def width(self) -> int: ...

def mcap_row_records(
    layout: RowLayout, rows: npt.NDArray[np.float64], channel_id: int, first_sequence: int
) -> tuple[bytes, npt.NDArray[np.uint64]]:
    """MCAP message records of every row, one compact JSON object each (non-finite numbers as
    null), and each record's (log time ns, offset). Releases the GIL."""

class RefereeScreen:
    """A track's gates and hall as the referee screens truth samples against them
    (rust/referee): gates are (centre (3,), world_from_gate (3, 3), box centres (6, 3), box
    halves (6, 3), reach along x); limits (podium height, airborne height, floor clearance,
    ceiling, hall north-east lo (2,), hi (2,), collision radius), metres."""

    def __init__(self, gates: list[tuple], limits: tuple) -> None: ...
    def screen(
        self, positions_ned_m: npt.NDArray[np.float64], airborne: bool, last_x_m: npt.NDArray[np.float64] | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """Every sample in every gate's frame (N, G, 3), airborne by each (N,), and which may
        end the run or pass a gate (N,): the rest need no sample-by-sample rule."""

def base64(data: bytes) -> bytes:
    """Standard base64 with padding (rust/logrows), the GIL released."""

def project_quads(
    quads_camera: npt.NDArray[np.float64],
    lens: tuple[float, float, float, float, tuple[float, float, float, float]],
    near_m: float,
    max_segment_px: float,
    near_pieces: int,
    limit_px: tuple[float, float],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Pixel polygons (points (M, 2), starts (N + 1,)) of quads (N, 4, 3) in the camera frame,
    edges cut for the fisheye's curves, clipped at the near plane; empty for a quad behind, off
    the image or not finite (rust/raster). Releases the GIL."""

class SnakeGateDetection:
    """What snake_gate found; the corners stay in Rust until asked for (the gate-prior's
    binding reads them directly). SnakeGateDetection(corners, valid) wraps other corners."""

    def __init__(self, corners: npt.NDArray[np.float64], valid: npt.NDArray[np.bool_]) -> None: ...
    @property
    def corners(self) -> npt.NDArray[np.float64]:
        """(8, 2): outer TL TR BR BL, inner TL TR BR BL, mask pixels; NaN where none."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]: ...
    @property
    def refined(self) -> npt.NDArray[np.bool_]: ...
    @property
    def found(self) -> bool: ...
    @property
    def pixels_read(self) -> int: ...
    @property
    def refine_pixels_read(self) -> int: ...
    @property
    def start(self) -> tuple[float, float]: ...

def snake_gate(
    mask: npt.NDArray[np.uint8] | npt.NDArray[np.float32],
    roll_rad: float = 0.0,
    threshold: float | None = None,
    hint: tuple[float, float] | None = None,
    grid_stride: int = 12,
    step_px: int = 2,
    max_step_px: int = 8,
    gap_px: int = 1,
    refine: bool = True,
) -> SnakeGateDetection:
    """The eight corners of the nearest gate (rust/snake_gate), refined by the sides' edge
    lines unless refine=False."""

def judge_gate_corners(
    detected: npt.NDArray[np.float64],
    valid: npt.NDArray[np.bool_],
    prior: npt.NDArray[np.float64],
    prior_in_front: npt.NDArray[np.bool_],
    tolerance: float = 0.25,
    scale_tolerance: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Gate-prior judgement (rust/gate_prior): (corners, checked, accepted, corrected)."""

def gate_fix(
    corners_px: npt.NDArray[np.float64],
    usable: npt.NDArray[np.bool_],
    near_world: npt.NDArray[np.float64],
    far_world: npt.NDArray[np.float64],
    roll_rad: float,
    pitch_rad: float,
    body_from_camera: npt.NDArray[np.float64],
    camera_in_body_m: npt.ArrayLike,
    lens: Lens,
    predicted_body_world: npt.ArrayLike,
    predicted_yaw_rad: float,
    opencv: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.ArrayLike] | None = None,
    yaw_prior_weight: float = 0.0,
    silhouette_rounds: int = 1,
    silhouette_corners: npt.NDArray[np.bool_] | None = None,
    max_iter: int = 30,
    drop_outlier: tuple[float, float, int] | None = None,
) -> tuple[npt.NDArray[np.float64], float, float, int, npt.NDArray[np.float64] | None, float, int | None, float]:
    """One frame's attitude-aided gate fix (rust/pnp gate_fix): (body position (3,), yaw_rad,
    rms in normalised image units, corners used, OpenCV's body position or None, distance to
    the gate's centre, the corner left out as an outlier or None, the rms with every corner
    in); `opencv` = (rvec, tvec, world_from_gate, gate centre) starts it at solvePnP's pose;
    the silhouette rounds move the corners flagged in `silhouette_corners` (None: all);
    `drop_outlier` = (above_rms, keep_below_frac, min_corners) leaves out one wrong corner
    (rust/pnp OutlierDrop)."""

def pnp_inputs(
    corners_px: npt.NDArray[np.float64],
    usable: npt.NDArray[np.bool_],
    object_points: npt.NDArray[np.float64],
    lens: Lens,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_],
           tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None]:
    """Of the usable corners the lens can undo: object points (n, 3), normalised points
    (n, 1, 2), which (8,), and the homography's camera-from-target start (rvec, tvec) or None."""

def judge_gate_in_image(
    detection: SnakeGateDetection,
    corners_world: npt.NDArray[np.float64],
    world_from_camera: npt.NDArray[np.float64],
    camera_world: npt.ArrayLike,
    lens: Lens,
    crop: tuple[float, float, float],
    tolerance: float = 0.25,
    recovering: bool = False,
    scale_tolerance: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], int, int, int, int]:
    """One frame of the gate-prior: (corners full-frame px, usable, accepted bits, corrected
    bits, valid bits, agreed bits); bit i is corner i."""

def project_fisheye(
    points_camera: npt.NDArray[np.float64],
    lens: Lens,
    min_z: float = 0.05,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Fisheye projection of a few camera-frame points (rust/fisheye): (pixels, in_front)."""

def normalize_fisheye(
    pixels: npt.NDArray[np.float64],
    lens: Lens,
) -> npt.NDArray[np.float64]:
    """Undistorted normalised image points of a few pixels (rust/fisheye)."""

def mhe_fit(t_s: npt.NDArray[np.float64], value: npt.NDArray[np.float64], t_ref_s: float, *, iterations: int = 200,
            hypothesis_samples: int = 2, subset_fraction: float = 0.8, ridge_offset: float = 0.1, ridge_velocity: float = 10.0,
            inlier_threshold: float = 0.5, min_samples: int = 5, seed: int = 0,
            weights: npt.NDArray[np.float64] | None = None) -> dict:
    """RANSAC moving-horizon fit of one axis (rust/mhe): value ~ offset + velocity (t - t_ref);
    `weights` score the hypotheses and weight the inliers' refit."""

def frame_silhouette_px(near_px: npt.NDArray[np.float64], far_px: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The 8 corners a gate frame with depth shows, from its near and far faces' projected corners (rust/gate_prior)."""


def speed_profile(curvature: npt.NDArray[np.float64], gravity_across: npt.NDArray[np.float64], gravity_along: npt.NDArray[np.float64],
                  ds: float, force: float, drag_linear: float, drag_quadratic: float, max_speed: float, v_start: float) -> npt.NDArray[np.float64]:
    """The fastest speed (N,) of a point mass along N path samples (rust/pointmass)."""
