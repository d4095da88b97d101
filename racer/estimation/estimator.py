"""The state estimator: complementary attitude, drag-and-accelerometer ("alpha") odometry,
altitude Kalman filter and the MHE-RANSAC corrections from vision, combined into the state the
controller flies on (paper: "State estimation").

Pure: it is fed samples and events and answers `state()`; the flight loop or the estimator
thread decides when. Starts from the track's podium pose (the map's, not the drone's true one:
the real podiums were placed by hand, and vision has to correct the difference).
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from racer.estimation.altitude import AltitudeFilter
from racer.estimation.attitude import ComplementaryFilter, quat_from_accel
from racer.estimation.mhe import MovingHorizon
from racer.estimation.odometry import Odometry
from racer.estimation.params import EstimatorParams
from racer.geometry import GRAVITY_MPS2, clamp
from racer.messages import StateSample
from racer.track import map_declared_off
from racer.vision.pnp import GateMeasurement

HISTORY_MARGIN_S = 0.5
COAST_CLIMB_DECAY_S = 0.5  # ours: time constant of the vertical speed while coasting without an IMU
MAX_IMU_GAP_S = 0.1  # ours: a longer gap between IMU samples is not integrated over (the failsafe, silent after 0.08 s, coasts it)


PodiumFix = tuple[float, np.ndarray, float, np.ndarray, float]  # t paired at, fix position, fix yaw, gate centre, distance (map, NED)


def _turn_to_podium(podium_xy: np.ndarray, position_ned_m: np.ndarray, centre_ned_m: np.ndarray) -> float:
    """The turn about the gate's centre that brings a fix onto the podium's bearing from it."""
    cx, cy = float(centre_ned_m[0]), float(centre_ned_m[1])
    return math.atan2(float(podium_xy[1]) - cy, float(podium_xy[0]) - cx) - math.atan2(float(position_ned_m[1]) - cy, float(position_ned_m[0]) - cx)


def podium_heading(podium_xy: np.ndarray, podium_yaw_rad: float, fixes: list[PodiumFix], max_deg: float, min_fixes: int = 3) -> float | None:
    """The drone's heading on its podium from fixes seen there (ours). A distant gate pins its
    bearing in the image well but its own foreshortening badly, so PnP trades yaw against a
    turn of the drone about the gate (the generated tracks' first gates, 8-11 m ahead: fixes
    1.5-2 m aside with their yaw 10 deg off). The podium's position, known to its placement,
    takes that turn out: each fix turned about its gate onto the podium's bearing gives a
    heading. None with fewer than `min_fixes`, or when their median is more than `max_deg`
    from the podium's yaw (the placement's uncertainty): then the map's yaw stands."""
    if len(fixes) < min_fixes or max_deg <= 0:
        return None
    offsets = [math.remainder(yaw + _turn_to_podium(podium_xy, pos, centre) - podium_yaw_rad, 2 * math.pi) for _t, pos, yaw, centre, _d in fixes]
    d = float(np.median(offsets))
    if not math.isfinite(d) or abs(d) > math.radians(max_deg):
        return None
    return podium_yaw_rad + d


def passage_gain(drift_var_m2: float, map_error_m: float) -> float:
    """How much of a gate's position correction a passage keeps (ours, a scalar Kalman gain;
    the paper keeps all of it). The correction holds the odometry's drift and the believed
    gate's error; carried on, that error shifts every later gate by it (the next one is then
    believed off by the difference of two gates' errors, twice a single one). A map declared
    exact (error 0) keeps all of it. `map_error_m`: the declared bound of a uniform error."""
    map_var = map_error_m * map_error_m / 3.0
    return 1.0 if map_var <= 0 else drift_var_m2 / (drift_var_m2 + map_var)


class StateEstimator:
    def __init__(self, params: EstimatorParams, start_ned_m: np.ndarray, start_yaw_rad: float, seed: int = 0,
                 gate_position_error_m: float = 0.0, gate_yaw_error_deg: float = 0.0) -> None:
        """`gate_position_error_m`: how far the map's gates may be from the real ones in x and
        in y (Track.gate_position_error_m); `gate_yaw_error_deg`: how far they may be turned
        (Track.gate_yaw_error_deg). Both bound where a fix may put the drone."""
        self.params = params
        self.gate_position_error_m = float(gate_position_error_m)
        self.gate_yaw_error_deg = float(gate_yaw_error_deg)
        self.map_declared_off = map_declared_off(self.gate_position_error_m, self.gate_yaw_error_deg)
        self.start_ned_m = np.asarray(start_ned_m, dtype=float)
        self.start_yaw_rad = float(start_yaw_rad)
        o = params.odometry
        self.odometry = Odometry(o.model, *o.drag_of(o.model), o.alpha, float(self.start_ned_m[0]), float(self.start_ned_m[1]))
        self.altitude = AltitudeFilter(params.altitude, -float(self.start_ned_m[2]))
        self.mhe = MovingHorizon(params.mhe, seed, uncertain_map=self.map_declared_off)
        self.attitude: ComplementaryFilter | None = None
        self.t_s: float | None = None
        self._r = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
        # prediction history for pairing fixes with the odometry: times, and (px, py, yaw, roll, pitch, z, yaw applied)
        self._hist_t: list[float] = []
        self._hist: list[tuple[float, float, float, float, float, float, float]] = []  # px, py, yaw, roll, pitch, z, yaw applied
        self._reset_t_s = -math.inf
        self.counts = {"imu": 0, "range": 0, "fixes_in": 0, "fixes_stale": 0, "fixes_poor": 0, "fixes_far": 0, "fixes_implausible": 0, "passages": 0}
        self.last_yaw_correction_rad = 0.0
        self._yaw_applied_rad = 0.0  # of the MHE's yaw correction, turned in since the last passage (`_turn_towards_fit`)
        self._podium_fixes: list[PodiumFix] | None = None  # buffered on the podium (watch_podium)
        self._drift_var_m2 = params.mhe.podium_placement_m ** 2  # of the odometry's position at the last passage
        self._drift_t_s: float | None = None  # since when the odometry drifts: the last passage, or the first IMU sample or the podium's calibration

    # ---- inputs -------------------------------------------------------------------------
    def watch_podium(self) -> None:
        """Keep the fixes buffered from now until `calibrate_at_rest` (the drone on its podium)."""
        self._podium_fixes = []

    def calibrate_at_rest(self, imu: np.ndarray) -> dict:
        """Before take-off, with the drone still on its podium (as Betaflight calibrates its
        gyroscope at arming): the mean gyroscope reading becomes the bias, the mean specific
        force the roll and pitch; the yaw is the map's podium's, or the one the fixes seen
        from the podium give (`podium_heading`, with `watch_podium` called before); odometry
        and altitude restart from the podium at rest, and the MHE from those fixes, paired
        with the podium and that heading. Returns what was calibrated, for the log."""
        fixes, self._podium_fixes = self._podium_fixes or [], None
        if len(imu) < 10 or not np.isfinite(imu).all():
            return {"samples": int(len(imu)), "calibrated": False}
        accel = imu[:, 1:4].mean(axis=0)
        bias = imu[:, 4:7].mean(axis=0)
        yaw = podium_heading(self.start_ned_m[:2], self.start_yaw_rad, fixes, self.params.mhe.podium_heading_max_deg)
        aligned = yaw is not None
        yaw = self.start_yaw_rad if yaw is None else yaw
        self.attitude = ComplementaryFilter(self.params.attitude, quat_from_accel(accel, yaw))
        self.attitude.gyro_bias_radps = [float(b) for b in bias]
        self.t_s = float(imu[-1, 0])
        self._drift_t_s = self.t_s
        self._r = self.attitude.matrix()
        self.odometry.reset(float(self.start_ned_m[0]), float(self.start_ned_m[1]), 0.0, 0.0)
        self.altitude = AltitudeFilter(self.params.altitude, -float(self.start_ned_m[2]))
        self._hist_t.clear()
        self._hist.clear()
        self._yaw_applied_rad = 0.0
        self._remember(self.t_s)
        if fixes:
            # the podium's fixes, paired again with the podium and this heading; turned about
            # their gates first when they gave the heading (they then agree with the podium)
            sx, sy = float(self.start_ned_m[0]), float(self.start_ned_m[1])
            rows = []
            for t, pos, fix_yaw, centre, dist in fixes:
                turn = _turn_to_podium(self.start_ned_m[:2], pos, centre) if aligned else 0.0
                c, s_ = math.cos(turn), math.sin(turn)
                rx, ry = float(pos[0] - centre[0]), float(pos[1] - centre[1])
                x, y = float(centre[0]) + c * rx - s_ * ry, float(centre[1]) + s_ * rx + c * ry
                rows.append((t, x - sx, y - sy, fix_yaw + turn - yaw, dist))
            self.mhe.refill(rows)
        return {"samples": int(len(imu)), "calibrated": True, "gyro_bias_radps": [float(b) for b in bias],
                "yaw_rad": yaw, "yaw_from_fixes": aligned, "podium_fixes": len(fixes)}

    def on_sensors(self, imu: np.ndarray, rng: np.ndarray) -> None:
        """IMU rows (t, accel xyz, gyro xyz) and range rows (t, range, valid), in time order."""
        imu_l = imu.tolist()
        rng_l = rng.tolist()
        i = j = 0
        while i < len(imu_l) or j < len(rng_l):
            if j >= len(rng_l) or (i < len(imu_l) and imu_l[i][0] <= rng_l[j][0]):
                self._imu(imu_l[i])
                i += 1
            else:
                self._range(rng_l[j])
                j += 1

    def _imu(self, row: list[float]) -> None:
        t, accel, gyro = row[0], row[1:4], row[4:7]
        self.counts["imu"] += 1
        if self.attitude is None:
            self.attitude = ComplementaryFilter(self.params.attitude, quat_from_accel(np.array(accel), self.start_yaw_rad))
            self.t_s = self._drift_t_s = t
            self._r = self.attitude.matrix()
            self._remember(t)
            return
        dt = t - self.t_s
        if not (dt > 0) or not all(math.isfinite(v) for v in row):
            return
        self.t_s = t
        if dt > MAX_IMU_GAP_S:
            self._remember(t)
            return
        self.attitude.step(dt, accel, gyro)
        self._turn_towards_fit(dt)
        self._r = self.attitude.matrix()
        self.odometry.step(dt, self._r, accel, -self.altitude.v)
        # vertical: the whole measured specific force turned into the world (the drag model
        # is horizontal only, so the alpha mix would drop 85 % of the drag's vertical part)
        r = self._r
        az = r[2][0] * accel[0] + r[2][1] * accel[1] + r[2][2] * accel[2] + GRAVITY_MPS2
        self.altitude.predict(dt, -az)
        self._remember(t)

    def coast(self, t_s: float, rates_body_radps: tuple[float, float, float]) -> None:
        """Through an IMU outage, up to t_s: the attitude turns at the commanded body rates
        (the rate controller tracks them closely) and the horizontal velocity follows the
        drag model alone (the flat-body model: the accelerometer predicted from it); the
        height keeps its range-finder updates. Ours: the paper has no IMU failsafe."""
        if self.attitude is None or self.t_s is None or not t_s > self.t_s:
            return
        dt = t_s - self.t_s
        r = self._r
        o = self.odometry
        vbx = r[0][0] * o.vx + r[1][0] * o.vy
        vby = r[0][1] * o.vx + r[1][1] * o.vy
        accel = (-o.drag_x_per_s * vbx, -o.drag_y_per_s * vby, -GRAVITY_MPS2 / max(r[2][2], 0.5))
        b = self.attitude.gyro_bias_radps
        self.attitude.step(dt, (0.0, 0.0, 0.0), [rates_body_radps[k] + b[k] for k in range(3)])  # a zero accelerometer skips the tilt correction
        self._r = self.attitude.matrix()
        o.step(dt, self._r, accel, -self.altitude.v)
        self.altitude.predict(dt, -self.altitude.v / COAST_CLIMB_DECAY_S)  # the failsafe holds the weight: climb or sink dies out
        self.t_s = t_s
        self._remember(t_s)

    def _turn_towards_fit(self, dt_s: float) -> None:
        """Between passages, turn the heading a step towards the MHE's yaw fit (ours: the paper
        applies it only at a passage). A believed gate turned against the true one turns every
        fix of it; the position fixes follow it at once, and a heading that does not makes the
        odometry run askew of them by the turn (a 12 deg turn: 1.5 m/s at 7 m/s, into the gate's
        post). The velocity turns with the heading; the step is at most `yaw_rate_max_dps`."""
        p = self.params.mhe
        if p.yaw_gain_per_s <= 0 or not self.mhe.active or self.t_s is None:
            return
        remaining = self.mhe.correction["yaw"].at(self.t_s) - self._yaw_applied_rad
        limit = math.radians(p.yaw_rate_max_dps) * dt_s
        d = clamp(remaining * min(1.0, p.yaw_gain_per_s * dt_s), -limit, limit)
        if not abs(d) >= 1e-7:  # nothing to turn (or a fit that is not a number)
            return
        self.attitude.rotate_yaw(d)
        self.odometry.turn_velocity(d)
        self._yaw_applied_rad += d

    def _range(self, row: list[float]) -> None:
        self.counts["range"] += 1
        self.altitude.update_range(row[0], row[1], bool(row[2]), self._r[2][2])

    def _remember(self, t: float) -> None:
        self._hist_t.append(t)
        r = self._r
        roll = math.atan2(r[2][1], r[2][2])
        pitch = -math.asin(max(-1.0, min(1.0, r[2][0])))
        self._hist.append((self.odometry.px, self.odometry.py, self.attitude.yaw_rad, roll, pitch, -self.altitude.h, self._yaw_applied_rad))
        keep_from = t - self.params.mhe.buffer_s - HISTORY_MARGIN_S
        if self._hist_t[0] < keep_from - 1.0:  # trim in chunks
            k = bisect.bisect_left(self._hist_t, keep_from)
            del self._hist_t[:k], self._hist[:k]

    def prediction_at(self, t_s: float) -> tuple[float, float, float, float, float, float, float] | None:
        """(px, py, yaw, roll, pitch, pz, yaw applied) the odometry predicted at t_s (nearest
        sample), or None outside the history; the yaw includes what was applied of the MHE's
        correction by then."""
        if not self._hist_t or t_s < self._hist_t[0] - 0.01 or t_s > self._hist_t[-1] + 0.01:
            return None
        k = bisect.bisect_left(self._hist_t, t_s)
        if k >= len(self._hist_t) or (k > 0 and t_s - self._hist_t[k - 1] < self._hist_t[k] - t_s):
            k -= 1
        return self._hist[k]

    def tilt_rate_at(self, t_s: float, half_span_s: float = 0.02) -> float:
        """How fast roll and pitch changed around t_s (rad/s, the larger of the two); inf
        outside the history."""
        a, b = self.prediction_at(t_s - half_span_s), self.prediction_at(t_s + half_span_s)
        if a is None or b is None:
            return math.inf
        return max(abs(b[3] - a[3]), abs(b[4] - a[4])) / (2 * half_span_s)

    def on_gate_measurement(self, m: GateMeasurement, t_arrival_s: float, gate_centre_ned_m: np.ndarray | None = None) -> bool:
        """A PnP fix of the gate centred at `gate_centre_ned_m` (the map's); True when it
        entered the MHE buffers."""
        p = self.params.mhe
        self.counts["fixes_in"] += 1
        if not (m.judged_residual_px <= p.max_residual_px):
            self.counts["fixes_poor"] += 1
            return False
        if m.distance_m > p.max_fix_distance_m:
            self.counts["fixes_far"] += 1
            return False
        t_pair = m.t_frame_s if p.use_frame_time else t_arrival_s - p.delay_samples / p.prediction_rate_hz
        pred = self.prediction_at(t_pair) if t_pair >= self._reset_t_s else None
        if pred is None:
            self.counts["fixes_stale"] += 1
            return False
        px, py, yaw, applied = pred[0], pred[1], pred[2], pred[6]
        if self.map_declared_off or self.counts["passages"] == 0:
            # a gate the declared map error and the drift cannot put there: another gate, seen
            # where this one was expected (baltimore's g2 through g1's place, 3 m off). A gate
            # turned by Y turns its fixes about it: 2 d sin(Y / 2) from a drone d m away. Before
            # the first passage every map is bounded, the odometry being the podium's placement
            # and its drift (baltimore from its podium: 4 corners of g1 and the gate seen
            # through it, a fix 9 m off); after it an exact map's corrections are the drift's,
            # and the MHE's RANSAC judges
            reach = self.gate_position_error_m + 3.0 * math.sqrt(self._drift_var_at(t_pair)) + p.inlier_position_m
            if self.gate_yaw_error_deg > 0:
                d = math.inf if gate_centre_ned_m is None else math.hypot(px - float(gate_centre_ned_m[0]), py - float(gate_centre_ned_m[1]))
                reach += 2.0 * d * math.sin(math.radians(min(self.gate_yaw_error_deg, 90.0)) / 2.0)
            if max(abs(float(m.position_ned_m[0]) - px), abs(float(m.position_ned_m[1]) - py)) > reach:
                self.counts["fixes_implausible"] += 1
                return False
        # the yaw fit is against the heading before any of it was applied, so the yaw is not
        # counted twice (the position fit's velocity term still holds the askew odometry's
        # drift for up to a buffer after a turn: it falls out as the buffer refills)
        self.mhe.add(t_pair, float(m.position_ned_m[0]) - px, float(m.position_ned_m[1]) - py, math.remainder(m.yaw_rad - (yaw - applied), 2 * math.pi),
                     m.distance_m)
        if self._podium_fixes is not None and gate_centre_ned_m is not None:
            self._podium_fixes.append((t_pair, np.asarray(m.position_ned_m, dtype=float), float(m.yaw_rad), np.asarray(gate_centre_ned_m, dtype=float), m.distance_m))
        return True

    def _drift_var_at(self, t_s: float) -> float:
        """Variance (m^2, per axis) of the odometry's position error at t_s: the last
        passage's, grown by the drift since then."""
        since_s = t_s - self._drift_t_s if self._drift_t_s is not None else 0.0
        return self._drift_var_m2 + self.params.mhe.odometry_drift_m2_per_s * max(0.0, since_s)

    def on_gate_passed(self, t_s: float) -> None:
        """The controller counted a passage: what `_turn_towards_fit` has not yet turned of the
        yaw correction is applied at once, the prediction takes the corrected state and the
        buffers start again."""
        self.counts["passages"] += 1
        if self.attitude is None:
            return
        s = self.state()
        dyaw = self.mhe.take_yaw(t_s) - self._yaw_applied_rad
        self.last_yaw_correction_rad = dyaw
        self._yaw_applied_rad = 0.0
        if dyaw:
            self.attitude.rotate_yaw(dyaw)
            self._r = self.attitude.matrix()
        px, py = float(s.position_ned_m[0]), float(s.position_ned_m[1])
        if self.gate_position_error_m > 0:
            var = self._drift_var_at(t_s)
            k = passage_gain(var, self.gate_position_error_m)
            ox, oy = self.odometry.px, self.odometry.py
            px, py = ox + k * (px - ox), oy + k * (py - oy)
            self._drift_var_m2 = (1.0 - k) * var
        self._drift_t_s = t_s
        self.odometry.reset(px, py, float(s.velocity_ned_mps[0]), float(s.velocity_ned_mps[1]))
        self.mhe.reset(passage=True)
        self._hist_t.clear()
        self._hist.clear()
        self._reset_t_s = t_s
        self._remember(self.t_s)

    # ---- output -------------------------------------------------------------------------
    def state(self) -> StateSample:
        t = self.t_s if self.t_s is not None else 0.0
        c = self.mhe.correction
        o = self.odometry
        if self.attitude is None:
            q = np.array([math.cos(self.start_yaw_rad / 2), 0.0, 0.0, math.sin(self.start_yaw_rad / 2)])
            rate = np.zeros(3)
        else:
            q = self.attitude.quat
            rate = np.array(self.attitude.rate_body_radps)
        pos = np.array([o.px + c["px"].at(t), o.py + c["py"].at(t), -self.altitude.h])
        vel = np.array([o.vx + c["px"].velocity, o.vy + c["py"].velocity, -self.altitude.v])
        return StateSample(t, pos, vel, q, rate)

    def estimate_at(self, t_s: float) -> tuple[np.ndarray, tuple[float, float, float]] | None:
        """Corrected position (NED) and attitude (roll, pitch, yaw) at a recent time t_s: what
        the vision pipeline uses for a frame exposed then."""
        pred = self.prediction_at(t_s)
        if pred is None:
            return None
        c = self.mhe.correction
        px, py, yaw, roll, pitch, pz, _applied = pred
        return np.array([px + c["px"].at(t_s), py + c["py"].at(t_s), pz]), (roll, pitch, yaw)

    def internals(self) -> dict:
        c = self.mhe.correction
        return {
            "t_s": self.t_s,
            "mhe_active": self.mhe.active,
            "mhe_buffer": len(self.mhe.buffer),
            "correction": {a: {"offset": c[a].offset, "velocity": c[a].velocity, "inliers": c[a].inliers, "used": c[a].used} for a in c},
            "gyro_bias_radps": list(self.attitude.gyro_bias_radps) if self.attitude else [0.0, 0.0, 0.0],
            "altitude": {"updates": self.altitude.updates, "invalid": self.altitude.invalid, "rejected": self.altitude.rejected},
            "counts": dict(self.counts, **{f"mhe_{k}": v for k, v in self.mhe.counts.items()}),
            "last_yaw_correction_rad": self.last_yaw_correction_rad,
            "yaw_applied_rad": self._yaw_applied_rad,
        }
