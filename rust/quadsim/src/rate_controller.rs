//! Betaflight-style rate controller: PID on body rates in Betaflight's units and scaling,
//! PT1 gyro and D-term filters, D on measurement, I-term frozen while the mixer saturates and
//! relaxed while the setpoint moves fast (Betaflight's iterm_relax, setpoint mode),
//! and an airmode mixer for a plus frame that keeps the attitude authority by shifting
//! throttle when a motor would leave [0, 1].

use crate::math::clampf;
use crate::params::RateControllerParams;

// Betaflight's scale factors from gains to motor-mix units (pid.h: PTERM_SCALE etc.).
const PTERM_SCALE: f64 = 0.032029;
const ITERM_SCALE: f64 = 0.244381;
const DTERM_SCALE: f64 = 0.000529;
/// Betaflight's mixer divides PID sums by 1000 to motor-range fractions.
const PID_MIXER_SCALING: f64 = 1000.0;
/// iterm_relax: setpoint high-pass cut-off and the rate of change (deg/s) that stops the I term.
const ITERM_RELAX_CUTOFF_HZ: f64 = 15.0;
const ITERM_RELAX_SETPOINT_THRESHOLD_DEGPS: f64 = 40.0;

/// Roll, pitch, yaw rate in rad/s and throttle in [0, 1], as the autopilot link sends them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RateCommand {
    pub rates_radps: [f64; 3],
    pub throttle_frac: f64,
}

#[derive(Clone, Copy, Debug)]
struct Pt1 {
    state: f64,
    initialised: bool,
}

impl Pt1 {
    fn new() -> Self {
        Pt1 { state: 0.0, initialised: false }
    }
    fn apply(&mut self, input: f64, cutoff_hz: f64, dt_s: f64) -> f64 {
        if !self.initialised {
            self.state = input;
            self.initialised = true;
            return input;
        }
        let rc = 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz);
        let k = dt_s / (rc + dt_s);
        self.state += k * (input - self.state);
        self.state
    }
}

#[derive(Clone, Debug)]
pub struct RateController {
    params: RateControllerParams,
    gyro_filter: [Pt1; 3],
    dterm_filter: [Pt1; 3],
    setpoint_filter: [Pt1; 3],
    previous_gyro_degps: Option<[f64; 3]>,
    iterm: [f64; 3],
    saturated: bool,
}

/// Motor throttles of the plus frame: front, right, back, left (FRD body axes).
pub type MotorMix = [f64; 4];

impl RateController {
    pub fn new(params: RateControllerParams) -> Self {
        RateController {
            params,
            gyro_filter: [Pt1::new(); 3],
            dterm_filter: [Pt1::new(); 3],
            setpoint_filter: [Pt1::new(); 3],
            previous_gyro_degps: None,
            iterm: [0.0; 3],
            saturated: false,
        }
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.params.loop_rate_hz
    }

    pub fn iterm(&self) -> [f64; 3] {
        self.iterm
    }

    /// Resets integrators, as Betaflight does while disarmed or at zero throttle on the ground.
    pub fn reset(&mut self) {
        self.iterm = [0.0; 3];
    }

    /// One loop iteration: gyro in rad/s (body FRD) to motor throttles.
    pub fn step(&mut self, command: &RateCommand, gyro_radps: [f64; 3], dt_s: f64) -> MotorMix {
        let p = &self.params;
        let mut pidsum = [0.0; 3];
        let mut gyro_f = [0.0; 3];
        for axis in 0..3 {
            gyro_f[axis] =
                self.gyro_filter[axis].apply(gyro_radps[axis].to_degrees(), p.gyro_lowpass_hz, dt_s);
        }
        for axis in 0..3 {
            let stick = clampf(command.rates_radps[axis] / p.max_rate_radps[axis], -1.0, 1.0);
            let setpoint_degps = stick * p.max_rate_radps[axis].to_degrees();
            let error = setpoint_degps - gyro_f[axis];
            let pterm = p.p_gain[axis] * PTERM_SCALE * error / PID_MIXER_SCALING;
            let setpoint_lp = self.setpoint_filter[axis].apply(setpoint_degps, ITERM_RELAX_CUTOFF_HZ, dt_s);
            let relax = (1.0 - (setpoint_degps - setpoint_lp).abs() / ITERM_RELAX_SETPOINT_THRESHOLD_DEGPS).max(0.0);
            if !self.saturated {
                self.iterm[axis] += relax * p.i_gain[axis] * ITERM_SCALE * error * dt_s / PID_MIXER_SCALING;
                self.iterm[axis] = clampf(self.iterm[axis], -p.iterm_limit_frac, p.iterm_limit_frac);
            }
            let dterm = match self.previous_gyro_degps {
                Some(prev) if dt_s > 0.0 => {
                    let rate_of_change = (gyro_f[axis] - prev[axis]) / dt_s;
                    let filtered =
                        self.dterm_filter[axis].apply(rate_of_change, p.dterm_lowpass_hz, dt_s);
                    -p.d_gain[axis] * DTERM_SCALE * filtered / PID_MIXER_SCALING
                }
                _ => 0.0,
            };
            let limit = p.pidsum_limit_frac[axis];
            pidsum[axis] = clampf(pterm + self.iterm[axis] + dterm, -limit, limit);
        }
        self.previous_gyro_degps = Some(gyro_f);
        let (mix, saturated) = airmode_mix(command.throttle_frac, pidsum);
        self.saturated = saturated;
        mix
    }
}

/// Plus-frame mixer with Betaflight airmode. Torque signs in FRD: right motor up rolls left,
/// front motor up pitches nose up, front and back spin clockwise seen from above.
pub fn airmode_mix(throttle_frac: f64, pidsum: [f64; 3]) -> (MotorMix, bool) {
    let [roll, pitch, yaw] = pidsum;
    let mut diff = [pitch - yaw, -roll + yaw, -pitch - yaw, roll + yaw];
    let max = diff.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = diff.iter().cloned().fold(f64::INFINITY, f64::min);
    let range = max - min;
    let mut saturated = false;
    let (mut lo, mut hi) = (min, max);
    if range > 1.0 {
        for d in diff.iter_mut() {
            *d /= range;
        }
        lo = min / range;
        hi = max / range;
        saturated = true;
    }
    let throttle = clampf(throttle_frac, 0.0, 1.0);
    // Airmode: move throttle so that every motor stays in [0, 1].
    let shifted = clampf(throttle, -lo, 1.0 - hi);
    if (shifted - throttle).abs() > 1e-9 {
        saturated = true;
    }
    let mut out = [0.0; 4];
    for i in 0..4 {
        out[i] = clampf(shifted + diff[i], 0.0, 1.0);
    }
    (out, saturated)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub fn params() -> RateControllerParams {
        RateControllerParams {
            loop_rate_hz: 1000.0,
            p_gain: [63.0, 75.0, 63.0],
            i_gain: [67.0, 81.0, 67.0],
            d_gain: [46.0, 47.0, 0.0],
            max_rate_radps: [404f64.to_radians(); 3],
            gyro_lowpass_hz: 150.0,
            dterm_lowpass_hz: 100.0,
            iterm_limit_frac: 0.4,
            pidsum_limit_frac: [0.5, 0.5, 0.4],
        }
    }

    #[test]
    fn mixer_keeps_throttle_without_torque() {
        let (mix, sat) = airmode_mix(0.6, [0.0; 3]);
        assert_eq!(mix, [0.6; 4]);
        assert!(!sat);
    }

    #[test]
    fn airmode_shifts_throttle_to_keep_differential() {
        let (mix, sat) = airmode_mix(0.95, [0.2, 0.0, 0.0]);
        assert!(sat);
        // Left motor (index 3) at 1.0, right at 0.6: the full 0.4 difference kept.
        assert!((mix[3] - 1.0).abs() < 1e-12);
        assert!((mix[1] - 0.6).abs() < 1e-12);
    }

    #[test]
    fn positive_roll_error_raises_left_motor() {
        let mut rc = RateController::new(params());
        let cmd = RateCommand { rates_radps: [1.0, 0.0, 0.0], throttle_frac: 0.5 };
        let mix = rc.step(&cmd, [0.0; 3], 0.001);
        assert!(mix[3] > mix[1]);
        assert!((mix[0] - mix[2]).abs() < 1e-12);
    }

    #[test]
    fn iterm_frozen_while_saturated() {
        let mut rc = RateController::new(params());
        let cmd = RateCommand { rates_radps: [7.0, 0.0, 0.0], throttle_frac: 1.0 };
        for _ in 0..100 {
            rc.step(&cmd, [0.0; 3], 0.001);
        }
        // The first step saturates; the integrator holds the value it had then.
        assert!(rc.iterm()[0].abs() < 0.01, "iterm {:?}", rc.iterm());
    }
}

#[cfg(test)]
mod mixer_edge_cases {
    use super::*;

    #[test]
    fn mixer_never_panics_at_full_differential() {
        // Rounding makes -lo and 1 - hi cross by one ulp here; f64::clamp would panic.
        for k in 0..2000 {
            let x = k as f64 * 1e-3;
            let (mix, _) = airmode_mix(0.5, [0.5 + x, 0.5 - x, 0.4 * x]);
            assert!(mix.iter().all(|m| (0.0..=1.0).contains(m)));
        }
        let (mix, _) = airmode_mix(f64::NAN, [f64::NAN, 0.0, 0.0]);
        assert!(mix.iter().all(|m| m.is_finite()));
    }
}
