//! Bindings of the quadsim crate: the lockstep simulator of the Racer AI.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::NativeError;
use quadsim::{
    AirframeParams, EnvironmentParams, ImuParams, RangeFinderParams, RateCommand,
    RateControllerParams, RigidBodyState, SimParams, Simulator,
};

/// Reads `section.key` from a nested dict of floats (the vehicle loader builds it).
struct Fields<'a, 'py> {
    root: &'a Bound<'py, PyDict>,
}

impl Fields<'_, '_> {
    fn section(&self, section: &str) -> Result<Bound<'_, PyDict>, NativeError> {
        let missing = || NativeError::Missing { field: section.to_string() };
        let value = self.root.get_item(section).map_err(|_| missing())?.ok_or_else(missing)?;
        value.cast_into::<PyDict>().map_err(|_| missing())
    }
    fn f64(&self, section: &str, key: &str) -> Result<f64, NativeError> {
        let missing = || NativeError::Missing { field: format!("{section}.{key}") };
        let s = self.section(section)?;
        let v = s.get_item(key).map_err(|_| missing())?.ok_or_else(missing)?;
        v.extract::<f64>().map_err(|_| missing())
    }
    fn vec3(&self, section: &str, key: &str) -> Result<[f64; 3], NativeError> {
        let missing = || NativeError::Missing { field: format!("{section}.{key}") };
        let s = self.section(section)?;
        let v = s.get_item(key).map_err(|_| missing())?.ok_or_else(missing)?;
        v.extract::<[f64; 3]>().map_err(|_| missing())
    }
}

fn sim_params(d: &Bound<'_, PyDict>) -> Result<SimParams, NativeError> {
    let f = Fields { root: d };
    Ok(SimParams {
        airframe: AirframeParams {
            mass_kg: f.f64("airframe", "mass_kg")?,
            inertia_kgm2: f.vec3("airframe", "inertia_kgm2")?,
            arm_length_m: f.f64("airframe", "arm_length_m")?,
            max_thrust_per_motor_n: f.f64("airframe", "max_thrust_per_motor_n")?,
            reference_air_density_kgpm3: f.f64("airframe", "reference_air_density_kgpm3")?,
            motor_time_constant_s: f.f64("airframe", "motor_time_constant_s")?,
            motor_idle_frac: f.f64("airframe", "motor_idle_frac")?,
            yaw_torque_per_thrust_m: f.f64("airframe", "yaw_torque_per_thrust_m")?,
            rotor_drag_kgps: f.f64("airframe", "rotor_drag_kgps")?,
            body_drag_area_m2: f.vec3("airframe", "body_drag_area_m2")?,
            rotational_damping_nmsprad: f.f64("airframe", "rotational_damping_nmsprad")?,
        },
        rate_controller: RateControllerParams {
            loop_rate_hz: f.f64("rate_controller", "loop_rate_hz")?,
            p_gain: f.vec3("rate_controller", "p_gain")?,
            i_gain: f.vec3("rate_controller", "i_gain")?,
            d_gain: f.vec3("rate_controller", "d_gain")?,
            max_rate_radps: f.vec3("rate_controller", "max_rate_radps")?,
            gyro_lowpass_hz: f.f64("rate_controller", "gyro_lowpass_hz")?,
            dterm_lowpass_hz: f.f64("rate_controller", "dterm_lowpass_hz")?,
            iterm_limit_frac: f.f64("rate_controller", "iterm_limit_frac")?,
            pidsum_limit_frac: f.vec3("rate_controller", "pidsum_limit_frac")?,
        },
        imu: ImuParams {
            rate_hz: f.f64("imu", "rate_hz")?,
            accel_range_mps2: f.f64("imu", "accel_range_mps2")?,
            gyro_range_radps: f.f64("imu", "gyro_range_radps")?,
            accel_resolution_mps2: f.f64("imu", "accel_resolution_mps2")?,
            gyro_resolution_radps: f.f64("imu", "gyro_resolution_radps")?,
            accel_noise_std_mps2: f.f64("imu", "accel_noise_std_mps2")?,
            gyro_noise_std_radps: f.f64("imu", "gyro_noise_std_radps")?,
            accel_bias_std_mps2: f.f64("imu", "accel_bias_std_mps2")?,
            gyro_bias_std_radps: f.f64("imu", "gyro_bias_std_radps")?,
            vibration_accel_mps2: f.f64("imu", "vibration_accel_mps2")?,
            vibration_gyro_radps: f.f64("imu", "vibration_gyro_radps")?,
            vibration_freq_hz: f.f64("imu", "vibration_freq_hz")?,
        },
        range_finder: RangeFinderParams {
            rate_hz: f.f64("range_finder", "rate_hz")?,
            min_range_m: f.f64("range_finder", "min_range_m")?,
            max_range_m: f.f64("range_finder", "max_range_m")?,
            resolution_m: f.f64("range_finder", "resolution_m")?,
            noise_std_m: f.f64("range_finder", "noise_std_m")?,
            boot_delay_s: f.f64("range_finder", "boot_delay_s")?,
        },
        environment: EnvironmentParams {
            air_density_kgpm3: f.f64("environment", "air_density_kgpm3")?,
            gravity_mps2: f.f64("environment", "gravity_mps2")?,
            wind_ned_mps: f.vec3("environment", "wind_ned_mps")?,
            gust_std_mps: f.f64("environment", "gust_std_mps")?,
            gust_time_constant_s: f.f64("environment", "gust_time_constant_s")?,
        },
        max_physics_step_s: f.f64("integration", "max_physics_step_s")?,
        truth_rate_hz: f.f64("integration", "truth_rate_hz")?,
    })
}

/// Columns of `drain_truth`: t, position NED (3), velocity NED (3), quaternion wxyz (4),
/// body rates (3), motor thrusts front/right/back/left (4), specific force body (3), on_ground.
pub const TRUTH_COLUMNS: usize = 22;

fn state_row(t_s: f64, s: &RigidBodyState, specific_force: [f64; 3], row: &mut Vec<f64>) {
    row.push(t_s);
    row.extend_from_slice(&s.position_ned_m);
    row.extend_from_slice(&s.velocity_ned_mps);
    row.extend_from_slice(&s.attitude_world_from_body);
    row.extend_from_slice(&s.rate_body_radps);
    row.extend_from_slice(&s.motor_thrust_n);
    row.extend_from_slice(&specific_force);
    row.push(if s.on_ground { 1.0 } else { 0.0 });
}

/// The longest one advance_to may simulate (ours: a track's time limit is an hour at most).
const MAX_ADVANCE_S: f64 = 3600.0;

fn to_array<'py>(py: Python<'py>, data: Vec<f64>, columns: usize) -> Bound<'py, PyArray2<f64>> {
    let rows = data.len() / columns;
    // The shape always matches: every row pushes exactly `columns` values.
    match Array2::from_shape_vec((rows, columns), data) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => Array2::<f64>::zeros((0, columns)).into_pyarray(py),
    }
}

/// The simulated Racer AI on a lockstep clock (rust/quadsim).
#[pyclass(name = "QuadSimulator", module = "racer._native")]
pub struct PyQuadSimulator {
    inner: Simulator,
}

#[pymethods]
impl PyQuadSimulator {
    /// `on_ground`: start resting on the podium (held until thrust lifts it) or in free air.
    #[new]
    #[pyo3(signature = (params, position_ned_m, yaw_rad, seed, on_ground = true))]
    fn new(params: &Bound<'_, PyDict>, position_ned_m: [f64; 3], yaw_rad: f64, seed: u64, on_ground: bool) -> PyResult<Self> {
        let p = sim_params(params)?;
        let mut initial = RigidBodyState::at_rest(position_ned_m, yaw_rad);
        initial.on_ground = on_ground;
        let inner = Simulator::new(p, initial, seed).map_err(NativeError::from)?;
        Ok(PyQuadSimulator { inner })
    }

    /// Body rates in rad/s (FRD) and collective throttle in [0, 1], held until the next call.
    fn set_command(&mut self, roll_rate_radps: f64, pitch_rate_radps: f64, yaw_rate_radps: f64, throttle_frac: f64) {
        self.inner.set_command(RateCommand {
            rates_radps: [roll_rate_radps, pitch_rate_radps, yaw_rate_radps],
            throttle_frac,
        });
    }

    /// Runs physics, rate loop and sensors up to `t_end_s` (GIL released): at most
    /// MAX_ADVANCE_S ahead, so that a call always ends (an hour takes a few seconds).
    fn advance_to(&mut self, py: Python<'_>, t_end_s: f64) -> Result<(), NativeError> {
        let now = self.inner.time_s();
        if !(t_end_s.is_finite() && t_end_s - now <= MAX_ADVANCE_S) {
            return Err(NativeError::Value(format!("advance_to: t_end_s must be finite and at most {MAX_ADVANCE_S} s ahead of {now} s, got {t_end_s}")));
        }
        let sim = &mut self.inner;
        py.detach(|| sim.advance_to(t_end_s));
        Ok(())
    }

    #[getter]
    fn time_s(&self) -> f64 {
        self.inner.time_s()
    }

    #[getter]
    fn physics_steps(&self) -> u64 {
        self.inner.physics_steps()
    }

    #[getter]
    fn wind_ned_mps(&self) -> [f64; 3] {
        self.inner.wind_ned_mps()
    }

    #[getter]
    fn motor_mix(&self) -> [f64; 4] {
        self.inner.motor_mix()
    }

    /// (accelerometer bias in m/s², gyroscope bias in rad/s) drawn for this flight.
    #[getter]
    fn imu_biases(&self) -> ([f64; 3], [f64; 3]) {
        self.inner.imu_biases()
    }

    /// The current state as one row with the columns of `drain_truth`.
    fn state_row<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let mut row = Vec::with_capacity(TRUTH_COLUMNS);
        state_row(self.inner.time_s(), self.inner.state(), self.inner.specific_force_body_mps2(), &mut row);
        to_array(py, row, TRUTH_COLUMNS)
    }

    /// IMU samples since the last call: (N, 7) t, accel body xyz (m/s²), gyro body xyz (rad/s).
    fn drain_imu<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let samples = self.inner.drain_imu();
        let mut data = Vec::with_capacity(samples.len() * 7);
        for s in samples {
            data.push(s.t_s);
            data.extend_from_slice(&s.accel_body_mps2);
            data.extend_from_slice(&s.gyro_body_radps);
        }
        to_array(py, data, 7)
    }

    /// Range-finder samples since the last call: (N, 3) t, range (m, NaN if none), valid (0/1).
    fn drain_range<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let samples = self.inner.drain_range();
        let mut data = Vec::with_capacity(samples.len() * 3);
        for s in samples {
            data.extend_from_slice(&[s.t_s, s.range_m, if s.valid { 1.0 } else { 0.0 }]);
        }
        to_array(py, data, 3)
    }

    /// Ground-truth samples since the last call, (N, 22), columns as `TRUTH_COLUMNS` says.
    fn drain_truth<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let samples = self.inner.drain_truth();
        let mut data = Vec::with_capacity(samples.len() * TRUTH_COLUMNS);
        for s in samples {
            state_row(s.t_s, &s.state, s.specific_force_body_mps2, &mut data);
        }
        to_array(py, data, TRUTH_COLUMNS)
    }
}
