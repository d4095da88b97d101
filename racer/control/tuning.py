"""Controller tuning: every gain with its paper default, unit and range in one place, and the
paper's additions S.2–S.5 as switches (`racer/data/tuning/s1.yaml` … `s5.yaml`).

Where the paper gives no number, the default is ours and says so in its description.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from racer.config import SafeName, StrictModel, bounded as _p, load_model, resolve, shipped_names




class Additions(StrictModel):
    """The paper's controller additions (Fig. 4). All off is S.1, the classical scheme."""

    coupled_saturation: bool = Field(True, description="S.2: one bank limit keeping the pitch/roll ratio (else separate limits)")
    pitch_for_altitude: bool = Field(True, description="S.2: bank reduction when thrust saturates")
    boost: bool = Field(True, description="S.3: open-loop full-throttle nose-down take-off")
    final_dive: bool = Field(True, description="S.3: saturating pitch down before the last gate when aligned")
    gate_centerline: bool = Field(True, description="S.4: target on the gate centre-line and alpha_center mixing")
    risk_aware_speed: bool = Field(True, description="S.5: speed from distance, alignment and visibility")
    lookahead_speed: bool = Field(False, description="ours: the speed capped so that the S-turn from each gate into the next stays within lookahead.lateral_accel_mps2")
    path_following: bool = Field(False, description="ours: fly a reference path through every gate at a speed planned for the whole track (racer/control/follow.py) instead of the paper's gate-by-gate planner and speed")
    yaw_yields_to_thrust: bool = Field(True, description="ours: while the thrust loop saturates high the yaw-rate command is scaled by heading.yaw_rate_when_saturated_frac (airmode otherwise pays for yaw torque with collective thrust)")


class Planner(StrictModel):
    # "track": the track's one altitude_m (the paper: AIRR gates all stood at one height);
    # "fixed": fixed_altitude_m; "gate" (ours): the height of the gate being flown to
    altitude_source: Annotated[str, Field(pattern="^(track|fixed|gate)$")] = "track"
    fixed_altitude_m: float = _p(1.75, 0.3, 12.0, "paper: constant 1.75 m (used when altitude_source is fixed); at most 12 m, where the failsafe lands the drone")
    centerline_offset_m: float = _p(6.0, 0.0, 30.0, "paper: first target 6 m before the gate on its centre-line")
    carrot_distance_m: float = _p(7.0, 0.5, 30.0, "paper: the target then stays 7 m ahead, sliding to the gate centre")
    passage_window_m: float = _p(3.0, 0.5, 20.0, "ours: a plane crossing within this lateral distance counts as passing the gate")


class Heading(StrictModel):
    camera_yaw_deg: float = _p(30.0, 0.0, 90.0, "paper: forward stereo pairs at +-30 deg yaw; the active one's yaw")
    camera: Annotated[str, Field(pattern="^(auto|left|right)$")] = "auto"
    max_yaw_rate_degps: float = _p(180.0, 1.0, 1000.0, "paper: yaw rate limited to 180 deg/s")
    max_yaw_accel_degps2: float = _p(360.0, 1.0, 100000.0, "ours: heading command's yaw acceleration bound; yaw torque is the weakest axis and saturating it costs thrust")
    yaw_rate_when_saturated_frac: float = _p(0.2, 0.0, 1.0, "ours: yaw-rate command scale while thrust saturates high; measured on austin S.5 (10 seeds): 1.0 -> 6.87 m/s, 0.5 -> 7.04, 0.2 -> 7.07, 0.1 -> 7.09, 0 -> 7.04")
    yaw_yields_above_throttle_frac: float = _p(1.0, 0.1, 1.0, "ours: below 1, yaw also yields (additions.yaw_yields_to_thrust) while the last throttle command was at least this: at 90 % throttle a 3 rad/s yaw command already costs airmode half the collective")
    no_realign_distance_m: float = _p(2.2, 0.0, 20.0, "paper: stop aligning the camera closer than 2.2 m")
    next_gate_when_close: bool = False  # ours: closer than no_realign_distance_m the camera turns to the gate after this one instead of holding (paper: holds)
    camera_half_fov_deg: float = _p(45.0, 5.0, 90.0, "ours: half field of view of the 720x720 crop, for 'out of sight'")


class Lateral(StrictModel):
    kp1_per_s: float = _p(0.45, 0.0, 10.0, "paper: k_p1, lateral position error to velocity")
    kp2_per_s: float = _p(0.45, 0.0, 10.0, "paper: k_p2, centre-line distance to velocity")
    alpha_center: float = _p(0.6, 0.0, 1.0, "paper: alpha_center = 60 %")
    max_lateral_speed_mps: float = _p(5.0, 0.0, 30.0, "ours: bound on the lateral velocity command")


class Speed(StrictModel):
    cruise_mps: float = _p(7.5, 0.0, 30.0, "speed without risk-aware control (S.1-S.4); paper: 7.5 m/s far from the gate")
    far_mps: float = _p(7.5, 0.0, 30.0, "paper: 7.5 m/s beyond far_distance_m")
    far_distance_m: float = _p(10.0, 0.0, 50.0, "paper: > 10 m is far")
    align_mps: float = _p(5.5, 0.0, 30.0, "paper: alignment speed 5.5 m/s")
    full_mps: float = _p(14.0, 0.0, 40.0, "paper: 'as much as possible' once aligned; ours: 14 m/s, about top speed")
    aligned_within_m: float = _p(0.8, 0.0, 5.0, "paper: predicted to pass within 0.8 m of the centre")
    aligned_release_factor: float = _p(1.5, 1.0, 5.0, "ours: hysteresis, aligned until the predicted miss exceeds this times aligned_within_m")
    gate_crossing_mps: float = _p(7.5, 0.0, 30.0, "paper: at least 7.5 m/s when the gate is out of sight")
    map_seen_m: float = _p(8.0, 0.5, 50.0, "ours: with a map declared metres off or turned (Track.gate_position_error_m, gate_yaw_error_deg), how far before a gate its fixes have moved the estimate onto it (austin, gates 3-5 m off: the MHE's jump 7-9 m before the gate). The cap holds the gate-by-gate planner's speed (S.1-S.5) and path_following's plan alike")
    map_lateral_accel_mps2: float = _p(8.0, 0.5, 50.0, "ours: the sideways acceleration the speed cap for such a map counts on (the Racer AI's thrust-to-weight 1.4 gives at most 9.6 m/s^2 level)")


class Velocity(StrictModel):
    feedforward_rad_per_mps: float = _p(0.009, 0.0, 1.0, "paper: 0.009 rad per m/s")
    feedback_rad_per_mps: float = _p(0.4, 0.0, 5.0, "paper: 0.4 rad per m/s")
    min_pitch_down_deg: float = _p(14.0, -45.0, 89.0, "paper: pitch limited to -45..-14 deg")
    max_pitch_down_deg: float = _p(45.0, 0.0, 89.0, "paper: pitch limited to -45..-14 deg")
    max_bank_deg: float = _p(45.0, 0.0, 89.0, "paper: coupled bank saturation at 45 deg")
    max_roll_deg: float = _p(45.0, 0.0, 89.0, "separate roll limit when coupled saturation is off (S.1)")
    attitude_rate_limit_degps: float = _p(160.0, 1.0, 5000.0, "paper: 320 deg/s; ours 160: on this airframe faster tilt changes take the motor range airmode needs for thrust (sweep in the issue note)")

    @model_validator(mode="after")
    def _pitch_range(self) -> Velocity:
        if self.min_pitch_down_deg > self.max_pitch_down_deg:
            raise ValueError(f"min_pitch_down_deg {self.min_pitch_down_deg} is above max_pitch_down_deg {self.max_pitch_down_deg}")
        return self


class Thrust(StrictModel):
    hover_throttle_frac: float = _p(0.67, 0.05, 0.95, "paper: hover feed-forward 67 % at sea level (scaled by air density)")
    kp_per_m: float = _p(0.25, 0.0, 5.0, "ours: throttle per metre of altitude error")
    ki_per_ms: float = _p(0.1, 0.0, 5.0, "ours: throttle per metre-second")
    kd_per_mps: float = _p(0.2, 0.0, 5.0, "ours: throttle per m/s of climb-rate error")
    max_altitude_error_m: float = _p(2.0, 0.0, 20.0, "paper: altitude error saturated at +-2 m")
    min_throttle_frac: float = _p(0.15, 0.0, 1.0, "paper: thrust 15-100 %")
    max_throttle_frac: float = _p(1.0, 0.0, 1.0, "paper: thrust 15-100 %")

    @model_validator(mode="after")
    def _throttle_range(self) -> Thrust:
        if not self.min_throttle_frac < self.hover_throttle_frac < self.max_throttle_frac:
            raise ValueError(f"expected min_throttle_frac < hover_throttle_frac < max_throttle_frac, got {self.min_throttle_frac}, {self.hover_throttle_frac}, {self.max_throttle_frac}")
        return self


class PitchForAltitude(StrictModel):
    gain_deg_per_m: float = _p(30.0, 0.0, 90.0, "ours: bank reduction per metre below the altitude target")
    max_reduction_deg: float = _p(30.0, 0.0, 90.0, "ours: largest bank reduction")
    time_constant_s: float = _p(0.2, 0.0, 5.0, "ours: low-pass on the reduction, so that it does not chatter with the saturation")
    lookahead_s: float = _p(1.0, 0.0, 5.0, "ours: the error used is the one predicted this far ahead from the climb rate")


class Attitude(StrictModel):
    kp: float = _p(0.12, 0.0, 1.0, "paper: k_p = 0.12, read as the fraction of the error corrected per 20 ms step")
    max_feedback_radps: float = _p(4.0, 0.0, 35.0, "ours: bound on the feedback part")
    yaw_feedforward: bool = Field(True, description="ours: feed-forward of the rate-limited yaw command as well (the paper's equation has none)")


class Boost(StrictModel):
    pitch_down_deg: float = _p(30.0, 0.0, 60.0, "ours: the nose-down attitude of the open-loop take-off (30 deg: austin S.5 mean speed 6.87 m/s against 6.70 at 15 deg, 10/10 finishes either way)")
    throttle_frac: float = _p(1.0, 0.0, 1.0, "paper: 100 % thrust")
    end_height_m: float = _p(1.0, 0.1, 10.0, "ours: hand over to closed loop above this height")
    max_duration_s: float = _p(0.6, 0.0, 5.0, "ours: or after this long")


class TakeOff(StrictModel):
    """Classical closed-loop take-off, used when boost is off: level until this height."""

    level_until_height_m: float = _p(0.8, 0.0, 10.0, "ours: climb level before tilting forward")


class FinalDive(StrictModel):
    distance_m: float = _p(4.0, 0.0, 30.0, "ours: dive when the last gate is this close and aligned")


class LookAhead(StrictModel):
    lateral_accel_mps2: float = _p(6.0, 1.0, 20.0, "ours: the sideways acceleration the cap leaves for the S-turn between two gates (45 deg of bank gives 9.8)")
    window_m: float = _p(8.0, 0.0, 30.0, "ours: the cap holds from this far before a gate to this far past it")
    min_speed_mps: float = _p(3.0, 0.5, 10.0, "ours: the cap never asks for less")


class PathFollowing(StrictModel):
    """The path follower of additions.path_following (ours, racer/control/follow.py)."""

    accel_frac: float = _p(0.454, 0.05, 1.0, "ours: the reference asks for this fraction of the horizontal acceleration the thrust has in level flight (75 % of the thrust), the rest is left to feedback and the drag it does not model (0.5 lost slaloms on vision, 0.54 hairpins on truth)")
    reference_bank_deg: float = _p(40.0, 5.0, 60.0, "ours: and no more than level flight at this bank needs (g / cos); on the Racer AI the thrust binds first")
    tangent_scale: float = _p(1.0, 0.2, 2.0, "ours: each Hermite tangent this many times its segment's chord")
    drag_linear_per_s: float = _p(0.3, 0.0, 5.0, "ours: believed rotor drag per unit mass (the Racer AI: 0.9 kg/s over 3 kg)")
    drag_quadratic_per_m: float = _p(0.02, 0.0, 1.0, "ours: believed body drag 0.5 rho CdA / m (0.10 m^2 frontal, 3 kg)")
    speed_frac: float = _p(1.0, 0.1, 1.5, "ours: the reference speed is flown at this fraction")
    lookahead_s: float = _p(0.3, 0.0, 2.0, "ours: speed, turn and height are taken this far ahead along the path")
    position_gain_per_s: float = _p(3.0, 0.0, 10.0, "ours: pull onto the path per metre off it (1.0 finished 17 of 40 generated tracks, 2.0 32, 3.0 37, 4.0 36, at 85 % of the thrust)")
    max_pull_mps: float = _p(3.0, 0.0, 10.0, "ours: bound on the pull")
    velocity_gain_per_s: float = _p(2.5, 0.0, 20.0, "ours: acceleration per m/s of velocity error")
    risk_free_m: float = _p(0.5, 0.0, 10.0, "ours: off the path by up to this, the reference speed is flown")
    risk_full_m: float = _p(1.5, 0.0, 20.0, "ours: off by this or more, the speed falls to speed.align_mps")
    vertical_feedforward: bool = Field(False, description="ours: the thrust loop is given the path's climb rate and upward acceleration ahead (else it holds each height as a constant altitude and damps every climb)")

    @model_validator(mode="after")
    def _risk_range(self) -> PathFollowing:
        if self.risk_full_m <= self.risk_free_m:
            raise ValueError(f"risk_full_m {self.risk_full_m} must be above risk_free_m {self.risk_free_m}")
        return self


class Tuning(StrictModel):
    name: SafeName = "custom"
    control_rate_hz: float = _p(50.0, 10.0, 500.0, "paper: commands to Betaflight at 50 Hz")
    additions: Additions = Additions()
    planner: Planner = Planner()
    heading: Heading = Heading()
    lateral: Lateral = Lateral()
    speed: Speed = Speed()
    velocity: Velocity = Velocity()
    thrust: Thrust = Thrust()
    pitch_for_altitude: PitchForAltitude = PitchForAltitude()
    attitude: Attitude = Attitude()
    boost: Boost = Boost()
    takeoff: TakeOff = TakeOff()
    final_dive: FinalDive = FinalDive()
    lookahead: LookAhead = LookAhead()
    path: PathFollowing = PathFollowing()


def load_tuning(name_or_path: str | Path = "s5") -> Tuning:
    return load_model(resolve(str(name_or_path), "tuning"), Tuning)


def shipped_tunings() -> list[str]:
    return shipped_names("tuning")
