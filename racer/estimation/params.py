"""Estimator parameters: every one with its paper default, unit and range in one place
(`racer/data/estimators/racer_ai.yaml` holds the fitted drag of the Racer AI; `racer fit-drag`
writes such files).

Where the paper gives no number, the default is ours and its description says so.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from racer.config import SafeName, StrictModel, bounded as _p, load_model, resolve
from racer.estimation.odometry import OdometryModel


class Attitude(StrictModel):
    # A racing quad's accelerometer sees thrust and drag, not gravity: in steady flight at a
    # tilt of 10 deg it reads 1.015 g along the body axis and a gravity-seeking filter pulls the
    # estimate level. Measured on austin (seed 1, no vision): gain 0.5/s gave 5-10 deg pitch
    # error, 0.05/s the 1-4 deg of the gyroscope's residual bias alone. Hence a weak pull, a
    # tight gate and no bias integration in flight.
    accel_gain_per_s: float = _p(0.05, 0.0, 50.0, "ours: complementary filter's pull of roll/pitch towards the accelerometer's gravity direction")
    bias_gain_per_s2: float = _p(0.0, 0.0, 10.0, "ours: integral gain of the gyroscope bias estimate (off: flight accelerations would bias it)")
    accel_gate_g: float = _p(0.05, 0.0, 2.0, "ours: the accelerometer corrects only while | |a| - g | is below this (in g)")


class Odometry(StrictModel):
    # The paper's alpha model flies by default. Ours, rotor_plane (racer/estimation/odometry.py),
    # predicts 1.8 s better (racer odometry on 16 austin vision logs: 0.31 m against 0.49 m) but
    # drifts further from the podium to a gate (2.14 m against 2.02 m, the odometry campaign),
    # and on maps 5 m off, where the estimator leans on the odometry, it finished 50 of 64
    # austin flights against 61 (seeds 0-63); racer_ai_rotor_plane.yaml flies it
    model: OdometryModel = Field(OdometryModel.ALPHA, description="the odometry the estimator flies on: the paper's alpha (or flat_body, inertial), or ours, rotor_plane")
    drag_x_per_s: float = _p(0.45, 0.0, 10.0, "paper: d_x of a_fb = -diag(d_x, d_y) R(psi) v, fitted from flight logs (racer fit-drag --model alpha); the paper's three models")
    drag_y_per_s: float = _p(0.45, 0.0, 10.0, "paper: d_y, fitted from flight logs (racer fit-drag --model alpha)")
    rotor_drag_x_per_s: float = _p(0.5, 0.0, 10.0, "ours: d_x of the rotor-plane model, a_B = -diag(d_x, d_y) v_B, fitted from flight logs (racer fit-drag --model rotor_plane)")
    rotor_drag_y_per_s: float = _p(0.5, 0.0, 10.0, "ours: d_y of the rotor-plane model (racer fit-drag --model rotor_plane)")
    alpha: float = _p(0.85, 0.0, 1.0, "paper: alpha = 85 %, weight of the drag model against the accelerometer (both alpha models)")

    def drag_of(self, model: OdometryModel) -> tuple[float, float]:
        """(d_x, d_y) a model integrates with: the rotor plane's, or the paper's flat-body drag."""
        if model is OdometryModel.ROTOR_PLANE:
            return self.rotor_drag_x_per_s, self.rotor_drag_y_per_s
        return self.drag_x_per_s, self.drag_y_per_s


class Altitude(StrictModel):
    accel_cutoff_hz: float = _p(6.0, 0.1, 200.0, "paper: vertical acceleration low-passed at 6 Hz")
    range_cutoff_hz: float = _p(50.0, 0.1, 500.0, "paper: range finder low-passed at 50 Hz")
    accel_noise_mps2: float = _p(1.0, 1e-4, 100.0, "ours: process noise of the vertical acceleration (std)")
    range_noise_m: float = _p(0.05, 1e-4, 10.0, "ours: measurement noise of the corrected range (std)")
    min_down_component: float = _p(0.5, 0.0, 1.0, "ours: ranges taken at more than acos(this) of tilt are ignored")
    max_innovation_m: float = _p(1.0, 0.01, 100.0, "ours: a range this far from the prediction is rejected (gates, people under the drone)")


class Mhe(StrictModel):
    buffer_samples: int = Field(180, ge=2, le=10000, description="paper: at most 180 samples per buffer")
    buffer_s: float = _p(2.0, 0.05, 60.0, "paper: samples older than 2 s are removed")
    delay_samples: int = Field(20, ge=0, le=10000, description="paper: vision delay 20 prediction samples (0.04 s) on the drone, 110 in HiL; used when a fix has no frame time")
    prediction_rate_hz: float = _p(500.0, 1.0, 10000.0, "paper: the rate the 20-sample delay counts in (0.04 s at 500 Hz)")
    use_frame_time: bool = Field(True, description="ours: pair a fix with the prediction at its frame's exposure time when the camera stamps it")
    iterations: int = Field(200, ge=1, le=100000, description="paper: 200 RANSAC iterations")
    hypothesis_samples: int = Field(2, ge=0, le=1000, description="ours: samples per RANSAC hypothesis (0: the paper's subset_fraction); see rust/mhe for why")
    subset_fraction: float = _p(0.8, 0.01, 1.0, "paper: 80 % of the samples per hypothesis (used when hypothesis_samples is 0)")
    ridge_offset: float = _p(0.1, 0.0, 1e6, "ours: ridge weight on the offset correction (samples)")
    ridge_velocity: float = _p(10.0, 0.0, 1e6, "paper: delta, the prior favouring small velocity corrections (samples x s^2; value ours)")
    inlier_position_m: float = _p(0.5, 0.01, 100.0, "ours: RANSAC inlier bound for px, py")
    inlier_yaw_rad: float = _p(0.1, 0.001, 3.2, "ours: RANSAC inlier bound for yaw")
    yaw_gain_per_s: float = _p(5.0, 0.0, 1000.0, "ours: between passages the heading turns towards the MHE's yaw fit, the remaining correction times this per second; 0: only at a passage, as the paper. Measured on austin on vision, seeds 0-15, with min_fixes_to_jump 18: gate yaw errors of 20 deg finish 8 of 16 against 0, gates 1 m off 14 against 12, the exact map 16 of 16 both")
    yaw_rate_max_dps: float = _p(120.0, 0.0, 3600.0, "ours: the fastest that turn goes (deg/s); 30 was too slow for the 20-30 deg between one believed gate's frame and the next")
    min_fixes_to_jump: int = Field(8, ge=1, le=10000, description="ours: PnP estimates before the solution may jump (paper: 27 on the drone, 18 in its simulation). A believed gate 1-3 m off is seen right from 9 m, but the fixes worsen as the drone, pointing at the wrong place, sees the gate cut by the image's edge; 18 fixes waited for those. Measured on austin on vision, seeds 0-15, with the heading's turn: 8 finishes gate yaw errors of 20 deg 11 of 16 against 8, 40 deg 2 against 0, gates 1 m off 15 against 14; the exact map 32 of 32 (seeds 0-31)")
    min_fixes_after_passage: int = Field(4, ge=1, le=10000, description="ours: the same after a gate passage. From the podium the estimate is good to the podium's placement and the first fixes are far, so waiting costs little; after a passage it carries the map's error of the gate just passed, and every fix waited for is flown towards the wrong place (austin and baltimore, gates 3-5 m or 40 deg off, 32 seeds a setting: 90 of 160 finish against 76 at 8)")
    min_fixes_after_passage_uncertain_map: int = Field(1, ge=1, le=10000, description="ours: the same on a map declared metres off or turned (Track.gate_position_error_m, gate_yaw_error_deg). The next gate, up to that far from where the map has it, is seen for a few frames before the drone, pointing at the believed place, loses it past the image's edge (austin, gates 5 m off: 1-5 fixes of the next gate after a passage, then none); the first fix already moves the estimate towards it, and the fits on every fix after it outvote a bad one. Measured on austin on vision, seeds 0-31, against 4: gates 5 m off 32 of 32 against 25 (2: 28, 3: 27), gate yaw errors of 20 deg 30 against 28, 40 deg 31 against 31, gates 1 m off 31 against 30, 3 m off 32")
    odometry_drift_m2_per_s: float = _p(0.1, 1e-6, 100.0, "ours: how fast the variance of the odometry's horizontal position error grows between passages (m^2/s, per axis), weighed against a map's declared gate errors at each passage. On austin's exact map the estimate is 0.1-0.4 m from the truth at a passage, after a 1.2-1.6 s segment")
    podium_placement_m: float = _p(0.3, 0.0, 10.0, "ours: the podium's placement error (std, per axis), the first passage's prior")
    max_fix_distance_m: float = _p(30.0, 0.5, 1000.0, "ours: fixes of gates farther than this are not buffered. A 10 m bound (PnP errors grow with distance, paper Fig. 3D) was measured worse on austin (5-7 of 16 seeds finish against 7-10 without): early far fixes still help the first approach")
    max_residual_px: float = _p(20.0, 0.1, 1000.0, "ours: fixes with a larger PnP reprojection residual (with every corner in) are not buffered")
    podium_heading_max_deg: float = _p(10.0, 0.0, 90.0, "ours: the heading the fixes seen from the podium give replaces the map's podium yaw when within this of it (the podiums were placed to 5 deg); 0 keeps the map's")
    weight_distance_m: float = _p(5.0, 0.0, 1000.0, "ours: weigh each fix by 1 / (1 + (d / this)^2)^2 for a gate d m away (PnP's position error grows about as d^2: 0.01 m at 2 m, 0.14 m at 10 m), so that the last metres of an approach count most; 0: all fixes alike, as the paper. Measured on austin on vision, seeds 0-31: 0 finishes 30 of 32, 3, 5 and 8 finish 16 of 16 on seeds 0-15; 5 finishes 32 of 32, gate error median 0.21-0.23 m against 0.24-0.26")


class EstimatorParams(StrictModel):
    name: SafeName = "racer_ai"
    attitude: Attitude = Attitude()
    odometry: Odometry = Odometry()
    altitude: Altitude = Altitude()
    mhe: Mhe = Mhe()

    @classmethod
    def load(cls, name_or_path: str | Path = "racer_ai") -> EstimatorParams:
        return load_model(resolve(str(name_or_path), "estimators"), cls)
