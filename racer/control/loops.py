"""The cascaded loops of the paper's "Control" section, each a small pure step.

Frames: the flight frame is the flat frame turned to the active camera's heading (the drone
flies along the camera's optical axis); its pitch is about its y axis (negative = nose down,
accelerating forward), its roll about its x axis (positive = right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from racer.control.tuning import Attitude, PitchForAltitude, Thrust, Velocity
from racer.geometry import GRAVITY_MPS2, clamp, wrap_angle


@dataclass(frozen=True)
class TiltCommand:
    """Tilt in the flight frame, radians."""

    pitch_rad: float
    roll_rad: float


def velocity_to_tilt(v_cmd_mps: tuple[float, float], v_mps: tuple[float, float], p: Velocity) -> TiltCommand:
    """Velocity loop: feed-forward plus proportional feedback, flight-frame x forward, y right."""
    ax = p.feedforward_rad_per_mps * v_cmd_mps[0] + p.feedback_rad_per_mps * (v_cmd_mps[0] - v_mps[0])
    ay = p.feedforward_rad_per_mps * v_cmd_mps[1] + p.feedback_rad_per_mps * (v_cmd_mps[1] - v_mps[1])
    return TiltCommand(pitch_rad=-ax, roll_rad=ay)


def limit_tilt(tilt: TiltCommand, p: Velocity, coupled: bool, bank_reduction_rad: float) -> TiltCommand:
    """Pitch kept in [-max_pitch_down, -min_pitch_down]; bank limited jointly (S.2, keeping the
    pitch/roll ratio) or per axis (S.1). `bank_reduction_rad` comes from pitch-for-altitude."""
    max_down = math.radians(p.max_pitch_down_deg)
    # Pitch-for-altitude: pure pitch-up in forward flight, and the same reduction of the
    # bank limit in turns; the minimum pitch-down gives way by as much, at most to level
    # down; a negative minimum (nose-up braking, which the paper's -14 deg never allows) stays.
    min_down = math.radians(p.min_pitch_down_deg) - bank_reduction_rad
    if p.min_pitch_down_deg >= 0.0:
        min_down = max(min_down, 0.0)
    pitch = min(max(tilt.pitch_rad + bank_reduction_rad, -max_down), -min_down)
    roll = tilt.roll_rad
    if coupled:
        max_bank = max(math.radians(p.max_bank_deg) - bank_reduction_rad, 0.0)
        bank = math.hypot(pitch, roll)
        if bank > max_bank:
            k = max_bank / bank
            pitch, roll = pitch * k, roll * k
    else:
        max_roll = max(math.radians(p.max_roll_deg) - bank_reduction_rad, 0.0)
        roll = min(max(roll, -max_roll), max_roll)
    return TiltCommand(pitch, roll)


def rate_limit(previous: TiltCommand | None, tilt: TiltCommand, limit_radps: float, dt_s: float) -> TiltCommand:
    if previous is None:
        return tilt
    step = limit_radps * dt_s
    return TiltCommand(
        previous.pitch_rad + clamp(tilt.pitch_rad - previous.pitch_rad, -step, step),
        previous.roll_rad + clamp(tilt.roll_rad - previous.roll_rad, -step, step),
    )


def body_attitude(tilt: TiltCommand, flight_yaw_rad: float, camera_yaw_rad: float) -> tuple[float, float, float]:
    """Body (roll, pitch, yaw) for a flight-frame tilt: the tilt vector turned by the camera
    yaw into body axes, and the body yaw the flight yaw less the camera yaw. Keeping the yaw
    command free of tilt terms spares the weak yaw axis (and the thrust airmode would spend
    on it) from tilt changes."""
    forward, right = -tilt.pitch_rad, tilt.roll_rad
    c, s = math.cos(camera_yaw_rad), math.sin(camera_yaw_rad)
    body_forward = forward * c - right * s
    body_right = forward * s + right * c
    return body_right, -body_forward, wrap_angle(flight_yaw_rad - camera_yaw_rad)


@dataclass
class PitchForAltitudeLoop:
    """Bank reduction while the thrust is saturated at full (paper: "pitch-for-altitude")."""

    params: PitchForAltitude
    enabled: bool
    reduction: float = 0.0

    def reduction_rad(self, thrust_saturated_high: bool, altitude_error_m: float, climb_rate_mps: float, dt_s: float) -> float:
        if not self.enabled:
            return 0.0
        predicted_error_m = altitude_error_m - self.params.lookahead_s * climb_rate_mps
        target = 0.0
        if thrust_saturated_high and predicted_error_m > 0.0:
            target = math.radians(min(self.params.gain_deg_per_m * predicted_error_m, self.params.max_reduction_deg))
        k = dt_s / (self.params.time_constant_s + dt_s)
        self.reduction += k * (target - self.reduction)
        return self.reduction


@dataclass
class ThrustLoop:
    """Altitude PID with hover feed-forward over cos(bank); altitude error saturated; no
    integration while the throttle saturates."""

    params: Thrust
    hover_throttle_frac: float
    integral_ms: float = 0.0
    saturated_high: bool = False
    saturated: bool = False

    def step(self, altitude_cmd_m: float, altitude_m: float, climb_rate_mps: float, cos_bank: float, dt_s: float,
             climb_cmd_mps: float = 0.0, accel_up_mps2: float = 0.0) -> float:
        """`climb_cmd_mps` and `accel_up_mps2`: the climb rate and upward acceleration a path
        asks for (0 for a constant altitude): the D term damps the climb rate's error, and the
        hover feed-forward is scaled to the specific force that acceleration needs."""
        p = self.params
        err = clamp(altitude_cmd_m - altitude_m, -p.max_altitude_error_m, p.max_altitude_error_m)
        if not self.saturated:
            self.integral_ms += err * dt_s
        u = p.kp_per_m * err + p.ki_per_ms * self.integral_ms + p.kd_per_mps * (climb_cmd_mps - climb_rate_mps)
        hover = self.hover_throttle_frac * max(1.0 + accel_up_mps2 / GRAVITY_MPS2, 0.0)
        raw = (hover + u) / max(cos_bank, 0.3)
        throttle = clamp(raw, p.min_throttle_frac, p.max_throttle_frac)
        self.saturated_high = raw >= p.max_throttle_frac
        self.saturated = raw >= p.max_throttle_frac or raw <= p.min_throttle_frac
        return throttle


KP_STEP_S = 0.02  # paper: the step k_p is defined on (commands at 50 Hz)


def attitude_to_rates(
    euler_cmd: tuple[float, float, float],
    euler_cmd_prev: tuple[float, float, float] | None,
    euler: tuple[float, float, float],
    p: Attitude,
    max_yaw_rate_radps: float,
    dt_s: float,
) -> tuple[float, float, float]:
    """Rate commands: feed-forward of the commanded attitude change (k_ff = 1/dt) plus bounded
    feedback (k_p per step), mapped from Euler rates to body rates (standard ZYX kinematics;
    the paper's -q is its sign convention for pitch)."""
    roll, pitch, _ = euler
    err = [wrap_angle(c - m) for c, m in zip(euler_cmd, euler)]
    if euler_cmd_prev is None:
        d_cmd = [0.0, 0.0, 0.0]
    else:
        d_cmd = [wrap_angle(c - q) for c, q in zip(euler_cmd, euler_cmd_prev)]
    fb_max = p.max_feedback_radps
    # k_p is the fraction corrected per 20 ms step (the paper's rate): the same feedback rate at any
    # control rate (divided by dt, a 200 Hz loop had four times the gain and shook itself apart)
    fb = [clamp(p.kp * e / KP_STEP_S, -fb_max, fb_max) for e in err]
    phi_dot = d_cmd[0] / dt_s + fb[0]
    theta_dot = d_cmd[1] / dt_s + fb[1]
    psi_dot = (d_cmd[2] / dt_s if p.yaw_feedforward else 0.0) + fb[2]
    psi_dot = clamp(psi_dot, -max_yaw_rate_radps, max_yaw_rate_radps)
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    p_cmd = phi_dot - sp * psi_dot
    q_cmd = cr * theta_dot + sr * cp * psi_dot
    r_cmd = -sr * theta_dot + cr * cp * psi_dot
    return p_cmd, q_cmd, r_cmd
