//! Parameters of the simulated vehicle, its rate controller, sensors and air.
//! Every value is SI; the Python loader (racer/sim/vehicle.py) fills these from the vehicle
//! YAML where each number carries its unit and source.

#[derive(Clone, Debug)]
pub struct AirframeParams {
    pub mass_kg: f64,
    pub inertia_kgm2: [f64; 3],
    /// Distance from the centre to each motor of the plus frame.
    pub arm_length_m: f64,
    /// Thrust of one motor at full throttle at `reference_air_density_kgpm3`.
    pub max_thrust_per_motor_n: f64,
    pub reference_air_density_kgpm3: f64,
    /// First-order lag from throttle to thrust.
    pub motor_time_constant_s: f64,
    /// Lowest throttle an armed motor runs at (Betaflight motor idle).
    pub motor_idle_frac: f64,
    /// Reaction torque about body z per newton of thrust.
    pub yaw_torque_per_thrust_m: f64,
    /// Rotor (blade-flapping) drag: force = -coef * (T / T_hover) * v_air in the rotor plane.
    pub rotor_drag_kgps: f64,
    /// Quadratic body drag: force_i = -0.5 * rho * cda_i * |v_air| * v_air_i, body axes.
    pub body_drag_area_m2: [f64; 3],
    /// Aerodynamic damping of body rates, torque = -coef * omega.
    pub rotational_damping_nmsprad: f64,
}

#[derive(Clone, Debug)]
pub struct RateControllerParams {
    pub loop_rate_hz: f64,
    /// Betaflight PID gains (dimensionless "Betaflight units") for roll, pitch, yaw.
    pub p_gain: [f64; 3],
    pub i_gain: [f64; 3],
    pub d_gain: [f64; 3],
    /// Full-stick body rate per axis (Betaflight rc_rate 2.02, no super rate: 404 deg/s).
    pub max_rate_radps: [f64; 3],
    pub gyro_lowpass_hz: f64,
    pub dterm_lowpass_hz: f64,
    /// Limit of the I term, as a fraction of full motor range.
    pub iterm_limit_frac: f64,
    /// Limit of the summed PID output per axis, as a fraction of full motor range.
    pub pidsum_limit_frac: [f64; 3],
}

#[derive(Clone, Debug)]
pub struct ImuParams {
    pub rate_hz: f64,
    pub accel_range_mps2: f64,
    pub gyro_range_radps: f64,
    pub accel_resolution_mps2: f64,
    pub gyro_resolution_radps: f64,
    pub accel_noise_std_mps2: f64,
    pub gyro_noise_std_radps: f64,
    /// Standard deviation of the constant turn-on bias drawn per flight.
    pub accel_bias_std_mps2: f64,
    pub gyro_bias_std_radps: f64,
    /// Vibration amplitude at full thrust; scales with the mean motor thrust.
    pub vibration_accel_mps2: f64,
    pub vibration_gyro_radps: f64,
    /// Vibration frequency at full thrust; scales with the square root of thrust.
    pub vibration_freq_hz: f64,
}

#[derive(Clone, Debug)]
pub struct RangeFinderParams {
    pub rate_hz: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub resolution_m: f64,
    pub noise_std_m: f64,
    /// No valid reading before this time after start.
    pub boot_delay_s: f64,
}

#[derive(Clone, Debug)]
pub struct EnvironmentParams {
    pub air_density_kgpm3: f64,
    pub gravity_mps2: f64,
    pub wind_ned_mps: [f64; 3],
    /// Gusts: Ornstein–Uhlenbeck process around the mean wind.
    pub gust_std_mps: f64,
    pub gust_time_constant_s: f64,
}

#[derive(Clone, Debug)]
pub struct SimParams {
    pub airframe: AirframeParams,
    pub rate_controller: RateControllerParams,
    pub imu: ImuParams,
    pub range_finder: RangeFinderParams,
    pub environment: EnvironmentParams,
    /// Longest physics step; the integrator also stops at every sensor and rate-loop instant.
    pub max_physics_step_s: f64,
    /// Rate of the ground-truth samples kept for the caller (referee, log).
    pub truth_rate_hz: f64,
}

/// A parameter out of its allowed range.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    pub field: &'static str,
    pub expected: &'static str,
    pub value: f64,
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: expected {}, got {}", self.field, self.expected, self.value)
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError { field, expected: "a finite number > 0", value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError { field, expected: "a finite number >= 0", value })
    }
}

impl SimParams {
    /// Checks what the integrator relies on; the YAML loader checks the rest with messages
    /// that name the file.
    pub fn validate(&self) -> Result<(), ParamError> {
        let a = &self.airframe;
        positive("airframe.mass_kg", a.mass_kg)?;
        for i in a.inertia_kgm2 {
            positive("airframe.inertia_kgm2", i)?;
        }
        positive("airframe.arm_length_m", a.arm_length_m)?;
        positive("airframe.max_thrust_per_motor_n", a.max_thrust_per_motor_n)?;
        positive("airframe.reference_air_density_kgpm3", a.reference_air_density_kgpm3)?;
        positive("airframe.motor_time_constant_s", a.motor_time_constant_s)?;
        non_negative("airframe.motor_idle_frac", a.motor_idle_frac)?;
        non_negative("airframe.rotor_drag_kgps", a.rotor_drag_kgps)?;
        for c in a.body_drag_area_m2 {
            non_negative("airframe.body_drag_area_m2", c)?;
        }
        let r = &self.rate_controller;
        positive("rate_controller.loop_rate_hz", r.loop_rate_hz)?;
        for m in r.max_rate_radps {
            positive("rate_controller.max_rate_radps", m)?;
        }
        positive("rate_controller.gyro_lowpass_hz", r.gyro_lowpass_hz)?;
        positive("rate_controller.dterm_lowpass_hz", r.dterm_lowpass_hz)?;
        positive("imu.rate_hz", self.imu.rate_hz)?;
        positive("imu.accel_resolution_mps2", self.imu.accel_resolution_mps2)?;
        positive("imu.gyro_resolution_radps", self.imu.gyro_resolution_radps)?;
        positive("range_finder.rate_hz", self.range_finder.rate_hz)?;
        positive("range_finder.resolution_m", self.range_finder.resolution_m)?;
        positive("environment.air_density_kgpm3", self.environment.air_density_kgpm3)?;
        positive("environment.gravity_mps2", self.environment.gravity_mps2)?;
        positive("environment.gust_time_constant_s", self.environment.gust_time_constant_s)?;
        positive("max_physics_step_s", self.max_physics_step_s)?;
        positive("truth_rate_hz", self.truth_rate_hz)?;
        Ok(())
    }
}
