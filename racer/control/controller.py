"""The race controller: planner, heading, risk-aware speed and the cascaded loops, stepped at
the control rate on a state (true or estimated) and producing a RateCommand.

Pure: no clock, no threads, no I/O. `step` is called once per control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


from racer.atmosphere import SEA_LEVEL_DENSITY_KGPM3, isa_air_density_kgpm3
from racer.control.loops import (
    PitchForAltitudeLoop,
    ThrustLoop,
    TiltCommand,
    attitude_to_rates,
    body_attitude,
    limit_tilt,
    rate_limit,
    velocity_to_tilt,
)
from racer.control.follow import PathFollower, controller_point_mass, track_reference
from racer.control.planner import GateSequence, choose_camera_sign, plan
from racer.control.speed import SpeedDecision, SpeedPolicy, predicted_pass_offset_m
from racer.control.tuning import Speed, Tuning
from racer.messages import RateCommand, StateSample
from racer.geometry import clamp, wrap_angle
from racer.track import Track


@dataclass(frozen=True)
class ControlInternals:
    """What the controller decided, for the log."""

    t_s: float
    phase: str  # boost | takeoff | race | dive | done
    gate_index: int
    target_ned_m: list[float]
    speed_mode: str
    speed_cmd_mps: float
    lateral_cmd_mps: float
    predicted_offset_m: float
    tilt_cmd_rad: list[float]  # flight frame pitch, roll
    attitude_cmd_rad: list[float]  # body roll, pitch, yaw
    bank_reduction_rad: float
    throttle_saturated: bool

    def to_record(self) -> dict:
        return dict(self.__dict__)


def sideways_speed_mps(ahead_m: float, aside_m: float, lateral_accel_mps2: float) -> float:
    """The speed at which `aside_m` sideways fits into `ahead_m` of flight, accelerating then
    braking at the lateral limit: aside = a T^2 / 4 with T = ahead / v. inf for no offset."""
    if abs(aside_m) <= 1e-3:
        return math.inf
    return ahead_m * math.sqrt(lateral_accel_mps2 / (4.0 * abs(aside_m)))


def uncertain_map_speed_mps(p: Speed, gate_position_error_m: float, gate_yaw_error_deg: float = 0.0) -> float:
    """The fastest a drone may fly towards gates that may be this far off (ours; inf for an
    exact map): from where its fixes move the estimate onto the real gate (`map_seen_m`
    before it), it must still go that far sideways, or as far as a gate turned by its yaw
    error moves its approach line there. Never below the alignment speed."""
    aside_m = max(gate_position_error_m, p.map_seen_m * math.sin(math.radians(min(gate_yaw_error_deg, 90.0))))
    if aside_m <= 0:
        return math.inf
    return max(p.align_mps, sideways_speed_mps(p.map_seen_m, aside_m, p.map_lateral_accel_mps2))


class RaceController:
    def __init__(self, track: Track, tuning: Tuning) -> None:
        self.track = track
        self._map_cap_mps = uncertain_map_speed_mps(tuning.speed, track.gate_position_error_m, track.gate_yaw_error_deg)
        self.tuning = tuning
        self.dt_s = 1.0 / tuning.control_rate_hz
        self.camera_sign = choose_camera_sign(track, tuning.heading.camera)
        self.camera_yaw_rad = self.camera_sign * math.radians(tuning.heading.camera_yaw_deg)
        self.gates = GateSequence(track, tuning.planner.passage_window_m)
        self.speed_policy = SpeedPolicy(tuning.speed)
        density = isa_air_density_kgpm3(track.density_altitude_m)
        hover = tuning.thrust.hover_throttle_frac * SEA_LEVEL_DENSITY_KGPM3 / density
        self.thrust = ThrustLoop(tuning.thrust, hover_throttle_frac=hover)
        self.follower: PathFollower | None = None
        if tuning.additions.path_following:
            pm = controller_point_mass(tuning, hover, max_speed_mps=self._map_cap_mps)  # a declared map error caps the plan as the gate-by-gate speed
            self.follower = PathFollower(track_reference(track, pm, tuning.path.tangent_scale), tuning)
        self.p4a = PitchForAltitudeLoop(tuning.pitch_for_altitude, tuning.additions.pitch_for_altitude)
        self.altitude_m = track.altitude_m if tuning.planner.altitude_source == "track" else tuning.planner.fixed_altitude_m
        self._gate_altitude = tuning.planner.altitude_source == "gate"
        self._flight_yaw_cmd: float | None = None
        self._yaw_rate_cmd = 0.0
        self._tilt_prev: TiltCommand | None = None
        self._euler_cmd_prev: tuple[float, float, float] | None = None
        self._boosting = tuning.additions.boost
        self._taking_off = not tuning.additions.boost
        self.internals: ControlInternals | None = None
        self._throttle_prev = 0.0  # the last step's throttle command
        self._t_first_s: float | None = None  # the boost is timed from the first step (take-off)

    @property
    def active_camera(self) -> str:
        return "right" if self.camera_sign > 0 else "left"

    def _heading(self, state: StateSample, distance_m: float) -> float:
        """Flight (camera) yaw command: towards the gate, rate limited, frozen when close (or,
        with next_gate_when_close, towards the gate after it)."""
        t = self.tuning.heading
        gate = self.gates.gate
        if self._flight_yaw_cmd is None:
            self._flight_yaw_cmd = state.euler_rad[2] + self.camera_yaw_rad
        close = distance_m < t.no_realign_distance_m
        if close and t.next_gate_when_close and self.gates.index + 1 < len(self.track.gates) and not (self._boosting or self._taking_off):
            # Ours: the gate is too close to be measured, so the camera turns now to the gate
            # after it, which a sharp turn would otherwise keep out of the crop for a second.
            gate = self.track.gates[self.gates.index + 1]
        elif close or self._boosting or self._taking_off:
            # Close to the gate, and during the open-loop boost, the heading is held.
            self._yaw_rate_cmd = 0.0
            return self._flight_yaw_cmd
        bearing = math.atan2(float(gate.center_ned_m[1] - state.position_ned_m[1]), float(gate.center_ned_m[0] - state.position_ned_m[0]))
        # Rate- and acceleration-limited pursuit of the bearing: the rate that would stop on
        # the bearing at the acceleration limit, bounded by both limits.
        max_rate = math.radians(t.max_yaw_rate_degps)
        max_accel = math.radians(t.max_yaw_accel_degps2)
        error = wrap_angle(bearing - self._flight_yaw_cmd)
        stopping_rate = math.copysign(math.sqrt(2.0 * max_accel * abs(error)), error)
        wanted = clamp(stopping_rate, -max_rate, max_rate)
        dv = max_accel * self.dt_s
        self._yaw_rate_cmd = clamp(wanted, self._yaw_rate_cmd - dv, self._yaw_rate_cmd + dv)
        if abs(error) < abs(self._yaw_rate_cmd) * self.dt_s:
            self._yaw_rate_cmd = error / self.dt_s
        self._flight_yaw_cmd = wrap_angle(self._flight_yaw_cmd + self._yaw_rate_cmd * self.dt_s)
        return self._flight_yaw_cmd

    def _lookahead_cap_mps(self, position_ned_m: np.ndarray) -> float:
        """The speed that leaves the S-turn from a gate into the next within the lateral
        acceleration allowed: over a leg of x metres ahead and y aside, y <= a T^2 / 4 with
        T = x / v; and the turn between their directions, v^2 <= a x / angle. It holds from
        window_m before a gate to window_m after it (the leg from it, then the one into it)."""
        la = self.tuning.lookahead
        gates, k = self.track.gates, self.gates.index
        cap = math.inf
        for a_i in (k - 1, k):  # the leg from the gate just passed, and from the current one
            if not 0 <= a_i < len(gates) - 1:
                continue
            a, b = gates[a_i], gates[a_i + 1]
            near = abs(a.point_to_gate(position_ned_m)[0])
            if near > la.window_m:
                continue
            x, y, _ = a.point_to_gate(b.center_ned_m)
            if x <= 0.5:
                continue
            cap = min(cap, sideways_speed_mps(x, y, la.lateral_accel_mps2))
            turn = abs(wrap_angle(b.yaw_rad - a.yaw_rad))
            if turn > 1e-3:
                cap = min(cap, math.sqrt(la.lateral_accel_mps2 * x / turn))
        return max(cap, la.min_speed_mps)

    def _gate_by_gate(self, state: StateSample, gate, distance_m: float, flight_yaw: float, flight_yaw_cmd: float,  # noqa: ANN001 - a Gate
                      offset: float) -> tuple[float, list[float], float, SpeedDecision, TiltCommand]:
        """The paper's planner and speed (S.1-S.5): a target on the next gate's centre-line, a
        lateral velocity towards it, the risk-aware forward speed; their tilt."""
        tu, add = self.tuning, self.tuning.additions
        px, py, _pz = state.position_ned_m.tolist()
        vx, vy, _vz = state.velocity_ned_mps.tolist()
        gx, gy = float(gate.center_ned_m[0]) - px, float(gate.center_ned_m[1]) - py
        altitude_m = -float(gate.center_ned_m[2]) if self._gate_altitude else self.altitude_m
        target = plan(gate, state.position_ned_m, altitude_m, tu.planner, add.gate_centerline)

        # Velocities and tilts live in the commanded flight frame, so that a heading still
        # being reached does not turn forward speed into a lateral error.
        c, s = math.cos(flight_yaw_cmd), math.sin(flight_yaw_cmd)
        v_fx, v_fy = c * vx + s * vy, -s * vx + c * vy

        # Lateral velocity: towards the target, mixed with the centre-line (paper eq.).
        tgt = target.target_ned_m
        dp_fy = -s * (float(tgt[0]) - px) + c * (float(tgt[1]) - py)
        cl = target.centerline_offset_ned_m
        dc_fy = -s * float(cl[0]) + c * float(cl[1])
        alpha = tu.lateral.alpha_center if add.gate_centerline else 0.0
        v_lat = (1 - alpha) * tu.lateral.kp1_per_s * dp_fy + alpha * tu.lateral.kp2_per_s * dc_fy
        v_lat = clamp(v_lat, -tu.lateral.max_lateral_speed_mps, tu.lateral.max_lateral_speed_mps)

        bearing_off = abs(wrap_angle(math.atan2(gy, gx) - flight_yaw))
        in_sight = distance_m >= tu.heading.no_realign_distance_m and bearing_off < math.radians(tu.heading.camera_half_fov_deg)
        speed = self.speed_policy.step(add.risk_aware_speed, distance_m, offset, in_sight, v_fx)
        if self._map_cap_mps < speed.speed_mps:
            speed = SpeedDecision(self._map_cap_mps, "map", speed.predicted_offset_m)
        if add.lookahead_speed:
            cap = self._lookahead_cap_mps(state.position_ned_m)
            if cap < speed.speed_mps:
                speed = SpeedDecision(cap, "lookahead", speed.predicted_offset_m)
        tilt = velocity_to_tilt((speed.speed_mps, v_lat), (v_fx, v_fy), tu.velocity)
        return altitude_m, target.target_ned_m.tolist(), v_lat, speed, tilt

    def step(self, state: StateSample) -> RateCommand:
        tu, add = self.tuning, self.tuning.additions
        self.gates.update(state.position_ned_m)
        gate = self.gates.gate
        roll, pitch, yaw = state.euler_rad
        flight_yaw = yaw + self.camera_yaw_rad
        # plain floats below: numpy on 3-vectors costs ten times more at the control rate
        px, py, pz = state.position_ned_m.tolist()
        vz = float(state.velocity_ned_mps[2])
        gx, gy = float(gate.center_ned_m[0]) - px, float(gate.center_ned_m[1]) - py
        distance_m = math.sqrt(gx * gx + gy * gy)

        if self._t_first_s is None:
            self._t_first_s = state.t_s
        if self._boosting and (state.t_s - self._t_first_s >= tu.boost.max_duration_s or state.height_m >= tu.boost.end_height_m):
            self._boosting = False
        flight_yaw_cmd = self._heading(state, distance_m)
        offset = predicted_pass_offset_m(gate, state.position_ned_m, state.velocity_ned_mps)
        climb_cmd = accel_up = 0.0
        if self.follower is not None:
            follow = self.follower.step(state.position_ned_m, state.velocity_ned_mps, flight_yaw_cmd)
            climb_cmd, accel_up = follow.climb_mps, follow.accel_up_mps2
            altitude_m = follow.altitude_m
            target_ned_m = list(follow.target_ned_m)
            v_lat = follow.lateral_mps
            speed = SpeedDecision(follow.speed_mps, follow.mode, offset)
            raw_tilt = follow.tilt
        else:
            altitude_m, target_ned_m, v_lat, speed, raw_tilt = self._gate_by_gate(state, gate, distance_m, flight_yaw, flight_yaw_cmd, offset)

        altitude_err = altitude_m + pz
        climb = -vz
        reduction = self.p4a.reduction_rad(self.thrust.saturated_high, altitude_err, climb, self.dt_s)
        tilt = limit_tilt(raw_tilt, tu.velocity, add.coupled_saturation, reduction)

        phase = "race"
        if self.gates.done:
            phase = "done"
        if self._boosting:
            phase = "boost"
            tilt = TiltCommand(-math.radians(tu.boost.pitch_down_deg), 0.0)
        elif self._taking_off:
            if state.height_m >= tu.takeoff.level_until_height_m:
                self._taking_off = False
            else:
                phase = "takeoff"
                tilt = TiltCommand(0.0, 0.0)
        elif add.final_dive and self.gates.is_last and distance_m < tu.final_dive.distance_m and offset < tu.speed.aligned_within_m:
            phase = "dive"
            tilt = TiltCommand(-math.radians(tu.velocity.max_bank_deg), 0.0)
        tilt = rate_limit(self._tilt_prev, tilt, math.radians(tu.velocity.attitude_rate_limit_degps), self.dt_s)
        self._tilt_prev = tilt

        euler_cmd = body_attitude(tilt, flight_yaw_cmd, self.camera_yaw_rad)
        rates = attitude_to_rates(euler_cmd, self._euler_cmd_prev, (roll, pitch, yaw), tu.attitude, math.radians(tu.heading.max_yaw_rate_degps), self.dt_s)
        self._euler_cmd_prev = euler_cmd
        near_full = tu.heading.yaw_yields_above_throttle_frac < 1.0 and self._throttle_prev >= tu.heading.yaw_yields_above_throttle_frac
        if add.yaw_yields_to_thrust and (self.thrust.saturated_high or near_full):
            # The rate controller's airmode keeps every torque by lowering the collective: a
            # yaw demand at full throttle costs the thrust the altitude needs (the S-turns of
            # austin sank the drone 0.5 m). While the thrust loop saturates (or the throttle is
            # near full, yaw_yields_above_throttle_frac), yaw waits.
            rates = (rates[0], rates[1], rates[2] * tu.heading.yaw_rate_when_saturated_frac)

        _w, qx, qy, _z = state.attitude_world_from_body.tolist()
        cos_bank = 1 - 2 * (qx * qx + qy * qy)  # world_from_body[2, 2]
        throttle = self.thrust.step(altitude_m, -pz, climb, cos_bank, self.dt_s, climb_cmd, accel_up)
        if phase == "boost":
            throttle = tu.boost.throttle_frac
        self._throttle_prev = throttle

        self.internals = ControlInternals(
            t_s=state.t_s,
            phase=phase,
            gate_index=self.gates.index,
            target_ned_m=target_ned_m,
            speed_mode=speed.mode,
            speed_cmd_mps=speed.speed_mps,
            lateral_cmd_mps=v_lat,
            predicted_offset_m=offset if math.isfinite(offset) else -1.0,
            tilt_cmd_rad=[tilt.pitch_rad, tilt.roll_rad],
            attitude_cmd_rad=list(euler_cmd),
            bank_reduction_rad=reduction,
            throttle_saturated=self.thrust.saturated,
        )
        return RateCommand(state.t_s, rates[0], rates[1], rates[2], throttle)
