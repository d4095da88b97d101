//! Rigid-body dynamics of a plus-frame quad in NED / FRD: motor lag and saturation, thrust
//! scaled by air density, rotor drag proportional to thrust, quadratic body drag on the
//! air-relative velocity, reaction yaw torque, gyroscopic coupling and rate damping.
//! Semi-implicit Euler with exact attitude integration for the step's body rate.

use crate::math::*;
use crate::params::{AirframeParams, EnvironmentParams};

#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyState {
    pub position_ned_m: Vec3,
    pub velocity_ned_mps: Vec3,
    /// Hamilton quaternion (w, x, y, z) of `world_from_body`.
    pub attitude_world_from_body: Quat,
    pub rate_body_radps: Vec3,
    /// Current thrust of each motor (front, right, back, left).
    pub motor_thrust_n: [f64; 4],
    /// Resting on the podium: held by its contact force until thrust lifts it.
    pub on_ground: bool,
}

impl RigidBodyState {
    pub fn at_rest(position_ned_m: Vec3, yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        RigidBodyState {
            position_ned_m,
            velocity_ned_mps: [0.0; 3],
            attitude_world_from_body: [h.cos(), 0.0, 0.0, h.sin()],
            rate_body_radps: [0.0; 3],
            motor_thrust_n: [0.0; 4],
            on_ground: true,
        }
    }
}

/// Forces of one evaluation, kept for the accelerometer.
#[derive(Clone, Copy, Debug, Default)]
pub struct Forces {
    /// Non-gravitational force divided by mass, body frame: what an accelerometer reads.
    pub specific_force_body_mps2: Vec3,
}

/// The swappable physics contract: advance the state by `dt_s` under motor throttles.
pub trait VehicleDynamics {
    fn step(
        &self,
        state: &mut RigidBodyState,
        motor_throttle_frac: &[f64; 4],
        wind_ned_mps: Vec3,
        dt_s: f64,
    ) -> Forces;
}

pub struct QuadDynamics {
    pub airframe: AirframeParams,
    pub environment: EnvironmentParams,
}

impl QuadDynamics {
    fn thrust_scale(&self) -> f64 {
        self.environment.air_density_kgpm3 / self.airframe.reference_air_density_kgpm3
    }

    pub fn hover_thrust_n(&self) -> f64 {
        self.airframe.mass_kg * self.environment.gravity_mps2
    }
}

impl VehicleDynamics for QuadDynamics {
    fn step(
        &self,
        s: &mut RigidBodyState,
        throttle: &[f64; 4],
        wind_ned_mps: Vec3,
        dt_s: f64,
    ) -> Forces {
        let a = &self.airframe;
        let g = self.environment.gravity_mps2;
        let rho = self.environment.air_density_kgpm3;
        // Motors: first-order lag towards the throttle's thrust (exact discretisation).
        let max_thrust = a.max_thrust_per_motor_n * self.thrust_scale();
        let k = 1.0 - (-dt_s / a.motor_time_constant_s).exp();
        for i in 0..4 {
            let u = a.motor_idle_frac + (1.0 - a.motor_idle_frac) * clampf(throttle[i], 0.0, 1.0);
            let target = u * max_thrust;
            s.motor_thrust_n[i] += k * (target - s.motor_thrust_n[i]);
        }
        let [t_front, t_right, t_back, t_left] = s.motor_thrust_n;
        let thrust_total = t_front + t_right + t_back + t_left;

        let r = quat_to_matrix(s.attitude_world_from_body);
        let v_air_body = mat_t_vec(&r, sub(s.velocity_ned_mps, wind_ned_mps));
        let thrust_ratio = thrust_total / self.hover_thrust_n();
        let rotor_drag = [
            -a.rotor_drag_kgps * thrust_ratio * v_air_body[0],
            -a.rotor_drag_kgps * thrust_ratio * v_air_body[1],
            0.0,
        ];
        let speed = norm(v_air_body);
        let body_drag = [
            -0.5 * rho * a.body_drag_area_m2[0] * speed * v_air_body[0],
            -0.5 * rho * a.body_drag_area_m2[1] * speed * v_air_body[1],
            -0.5 * rho * a.body_drag_area_m2[2] * speed * v_air_body[2],
        ];
        let force_body = add(add([0.0, 0.0, -thrust_total], rotor_drag), body_drag);
        let specific_force_body = scale(force_body, 1.0 / a.mass_kg);

        // Resting on the podium: translation held by the contact force until the net force
        // points up (NED: negative z); rotation integrates freely (a pivot), so that the rate
        // loop is not wound up against a locked airframe while the motors spin up.
        let mut hold_translation = false;
        if s.on_ground {
            let accel_world = add(mat_vec(&r, specific_force_body), [0.0, 0.0, g]);
            if accel_world[2] >= 0.0 {
                hold_translation = true;
            } else {
                s.on_ground = false;
            }
        }

        // Torques (FRD): right motor up rolls left, front motor up pitches up; front and back
        // spin clockwise seen from above, so their drag torque yaws the body left.
        let l = a.arm_length_m;
        let torque = [
            l * (t_left - t_right),
            l * (t_front - t_back),
            a.yaw_torque_per_thrust_m * (t_right + t_left - t_front - t_back),
        ];
        let w = s.rate_body_radps;
        let i = a.inertia_kgm2;
        let iw = [i[0] * w[0], i[1] * w[1], i[2] * w[2]];
        let gyro = cross(w, iw);
        let damping = scale(w, -a.rotational_damping_nmsprad);
        let net = add(sub(torque, gyro), damping);
        let w_dot = [net[0] / i[0], net[1] / i[1], net[2] / i[2]];
        s.rate_body_radps = add(w, scale(w_dot, dt_s));

        s.attitude_world_from_body =
            quat_integrate(s.attitude_world_from_body, s.rate_body_radps, dt_s);
        if hold_translation {
            s.velocity_ned_mps = [0.0; 3];
            return Forces { specific_force_body_mps2: mat_t_vec(&r, [0.0, 0.0, -g]) };
        }
        let accel_world = add(mat_vec(&r, specific_force_body), [0.0, 0.0, g]);
        s.velocity_ned_mps = add(s.velocity_ned_mps, scale(accel_world, dt_s));
        s.position_ned_m = add(s.position_ned_m, scale(s.velocity_ned_mps, dt_s));
        Forces { specific_force_body_mps2: specific_force_body }
    }
}
