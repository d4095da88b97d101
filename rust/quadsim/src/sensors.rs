//! Sensor models: Bosch BMI088 IMU and Garmin LIDAR-Lite v3 range finder.
//! Both read the true state, so both are attitude-aware: the accelerometer sees specific
//! force in the body frame, the range finder measures along the body z axis to the floor.

use crate::math::*;
use crate::params::{ImuParams, RangeFinderParams};
use crate::rng::Rng;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    pub t_s: f64,
    pub accel_body_mps2: Vec3,
    pub gyro_body_radps: Vec3,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeSample {
    pub t_s: f64,
    pub range_m: f64,
    pub valid: bool,
}

fn quantise(x: f64, lsb: f64, limit: f64) -> f64 {
    (clampf(x, -limit, limit) / lsb).round() * lsb
}

pub struct Imu {
    params: ImuParams,
    accel_bias: Vec3,
    gyro_bias: Vec3,
    vibration_phase: f64,
}

impl Imu {
    pub fn new(params: ImuParams, rng: &mut Rng) -> Self {
        let accel_bias = [0; 3].map(|_| params.accel_bias_std_mps2 * rng.normal());
        let gyro_bias = [0; 3].map(|_| params.gyro_bias_std_radps * rng.normal());
        Imu { params, accel_bias, gyro_bias, vibration_phase: 0.0 }
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.params.rate_hz
    }

    pub fn biases(&self) -> (Vec3, Vec3) {
        (self.accel_bias, self.gyro_bias)
    }

    /// Advances the vibration oscillator (motor speed varies, so phase is integrated).
    pub fn advance_vibration(&mut self, thrust_frac: f64, dt_s: f64) {
        let f = self.params.vibration_freq_hz * thrust_frac.max(0.0).sqrt();
        self.vibration_phase =
            (self.vibration_phase + 2.0 * std::f64::consts::PI * f * dt_s) % (2.0 * std::f64::consts::PI);
    }

    pub fn sample(
        &self,
        t_s: f64,
        specific_force_body_mps2: Vec3,
        rate_body_radps: Vec3,
        thrust_frac: f64,
        rng: &mut Rng,
    ) -> ImuSample {
        let p = &self.params;
        let amp = clampf(thrust_frac, 0.0, 1.0);
        let ph = self.vibration_phase;
        let vib = [ph.sin(), (ph + 2.1).sin(), (2.0 * ph + 0.7).sin()];
        let mut accel = [0.0; 3];
        let mut gyro = [0.0; 3];
        for i in 0..3 {
            let a = specific_force_body_mps2[i]
                + self.accel_bias[i]
                + p.accel_noise_std_mps2 * rng.normal()
                + p.vibration_accel_mps2 * amp * vib[i];
            let g = rate_body_radps[i]
                + self.gyro_bias[i]
                + p.gyro_noise_std_radps * rng.normal()
                + p.vibration_gyro_radps * amp * vib[(i + 1) % 3];
            accel[i] = quantise(a, p.accel_resolution_mps2, p.accel_range_mps2);
            gyro[i] = quantise(g, p.gyro_resolution_radps, p.gyro_range_radps);
        }
        ImuSample { t_s, accel_body_mps2: accel, gyro_body_radps: gyro }
    }
}

pub struct RangeFinder {
    params: RangeFinderParams,
}

impl RangeFinder {
    pub fn new(params: RangeFinderParams) -> Self {
        RangeFinder { params }
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.params.rate_hz
    }

    /// Range along body +z (down) to the floor plane z = 0 of the NED world.
    pub fn sample(
        &self,
        t_s: f64,
        position_ned_m: Vec3,
        attitude_world_from_body: Quat,
        rng: &mut Rng,
    ) -> RangeSample {
        let p = &self.params;
        let r = quat_to_matrix(attitude_world_from_body);
        let down_component = r[2][2]; // world z of the body z axis
        let height_m = -position_ned_m[2];
        let invalid = RangeSample { t_s, range_m: f64::NAN, valid: false };
        if t_s < p.boot_delay_s || down_component < 0.05 || height_m <= 0.0 {
            return invalid;
        }
        let range = height_m / down_component + p.noise_std_m * rng.normal();
        let range = (range / p.resolution_m).round() * p.resolution_m;
        if range < p.min_range_m || range > p.max_range_m {
            return RangeSample { t_s, range_m: range, valid: false };
        }
        RangeSample { t_s, range_m: range, valid: true }
    }
}
