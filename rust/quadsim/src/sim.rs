//! The lockstep simulator: physics, rate loop and sensors on one simulated clock.
//! `advance_to` integrates up to a time, stopping exactly at every rate-loop tick and sensor
//! sample instant, and buffers sensor and ground-truth samples for the caller to drain.

use crate::dynamics::{Forces, QuadDynamics, RigidBodyState, VehicleDynamics};
use crate::math::*;
use crate::params::{ParamError, SimParams};
use crate::rate_controller::{MotorMix, RateCommand, RateController};
use crate::rng::Rng;
use crate::sensors::{Imu, ImuSample, RangeFinder, RangeSample};

/// Ground truth at one instant, with the specific force the IMU would read before errors.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthSample {
    pub t_s: f64,
    pub state: RigidBodyState,
    pub specific_force_body_mps2: Vec3,
}

/// Sample instants are counted, not summed, so that the clock never drifts.
#[derive(Clone, Copy, Debug)]
struct Schedule {
    period_s: f64,
    next_index: u64,
}

impl Schedule {
    fn new(period_s: f64) -> Self {
        Schedule { period_s, next_index: 0 }
    }
    fn next_t(&self) -> f64 {
        self.next_index as f64 * self.period_s
    }
    fn due(&self, t_s: f64) -> bool {
        self.next_t() <= t_s + 1e-12
    }
}

pub struct Simulator {
    params: SimParams,
    dynamics: QuadDynamics,
    rate_controller: RateController,
    imu: Imu,
    range_finder: RangeFinder,
    rng: Rng,
    t_s: f64,
    state: RigidBodyState,
    command: RateCommand,
    motor_mix: MotorMix,
    wind_ned_mps: Vec3,
    last_forces: Forces,
    rate_schedule: Schedule,
    imu_schedule: Schedule,
    range_schedule: Schedule,
    truth_schedule: Schedule,
    imu_samples: Vec<ImuSample>,
    range_samples: Vec<RangeSample>,
    truth_samples: Vec<TruthSample>,
    physics_steps: u64,
}

impl Simulator {
    pub fn new(params: SimParams, initial: RigidBodyState, seed: u64) -> Result<Self, ParamError> {
        params.validate()?;
        let mut rng = Rng::new(seed);
        let imu = Imu::new(params.imu.clone(), &mut rng);
        let g = params.environment.gravity_mps2;
        let r = quat_to_matrix(initial.attitude_world_from_body);
        let forces = Forces { specific_force_body_mps2: mat_t_vec(&r, [0.0, 0.0, -g]) };
        Ok(Simulator {
            dynamics: QuadDynamics {
                airframe: params.airframe.clone(),
                environment: params.environment.clone(),
            },
            rate_controller: RateController::new(params.rate_controller.clone()),
            range_finder: RangeFinder::new(params.range_finder.clone()),
            rate_schedule: Schedule::new(1.0 / params.rate_controller.loop_rate_hz),
            imu_schedule: Schedule::new(1.0 / params.imu.rate_hz),
            range_schedule: Schedule::new(1.0 / params.range_finder.rate_hz),
            truth_schedule: Schedule::new(1.0 / params.truth_rate_hz),
            wind_ned_mps: params.environment.wind_ned_mps,
            imu,
            rng,
            t_s: 0.0,
            state: initial,
            command: RateCommand::default(),
            motor_mix: [0.0; 4],
            last_forces: forces,
            imu_samples: Vec::new(),
            range_samples: Vec::new(),
            truth_samples: Vec::new(),
            physics_steps: 0,
            params,
        })
    }

    pub fn time_s(&self) -> f64 {
        self.t_s
    }
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }
    pub fn wind_ned_mps(&self) -> Vec3 {
        self.wind_ned_mps
    }
    pub fn motor_mix(&self) -> MotorMix {
        self.motor_mix
    }
    pub fn physics_steps(&self) -> u64 {
        self.physics_steps
    }
    pub fn imu_biases(&self) -> (Vec3, Vec3) {
        self.imu.biases()
    }
    pub fn specific_force_body_mps2(&self) -> Vec3 {
        self.last_forces.specific_force_body_mps2
    }

    /// Held until the next call, like Betaflight holds the last RC frame.
    pub fn set_command(&mut self, command: RateCommand) {
        let finite = command.rates_radps.iter().all(|x| x.is_finite()) && command.throttle_frac.is_finite();
        // A non-finite command is ignored rather than fed to the physics.
        if finite {
            self.command = command;
        }
    }

    fn thrust_frac(&self) -> f64 {
        let a = &self.params.airframe;
        let total: f64 = self.state.motor_thrust_n.iter().sum();
        total / (4.0 * a.max_thrust_per_motor_n)
    }

    fn sample_due(&mut self) {
        if self.rate_schedule.due(self.t_s) {
            self.rate_schedule.next_index += 1;
            let dt = self.rate_controller.period_s();
            if self.state.on_ground && self.command.throttle_frac < 0.05 {
                self.rate_controller.reset();
            }
            self.motor_mix = self.rate_controller.step(&self.command, self.state.rate_body_radps, dt);
        }
        if self.imu_schedule.due(self.t_s) {
            self.imu_schedule.next_index += 1;
            let thrust_frac = self.thrust_frac();
            let sample = self.imu.sample(
                self.t_s,
                self.last_forces.specific_force_body_mps2,
                self.state.rate_body_radps,
                thrust_frac,
                &mut self.rng,
            );
            self.imu_samples.push(sample);
        }
        if self.range_schedule.due(self.t_s) {
            self.range_schedule.next_index += 1;
            let sample = self.range_finder.sample(
                self.t_s,
                self.state.position_ned_m,
                self.state.attitude_world_from_body,
                &mut self.rng,
            );
            self.range_samples.push(sample);
        }
        if self.truth_schedule.due(self.t_s) {
            self.truth_schedule.next_index += 1;
            self.truth_samples.push(TruthSample {
                t_s: self.t_s,
                state: self.state.clone(),
                specific_force_body_mps2: self.last_forces.specific_force_body_mps2,
            });
        }
    }

    fn update_wind(&mut self, dt_s: f64) {
        let env = &self.params.environment;
        if env.gust_std_mps <= 0.0 {
            return;
        }
        let tau = env.gust_time_constant_s;
        let a = (-dt_s / tau).exp();
        let b = env.gust_std_mps * (1.0 - a * a).sqrt();
        for i in 0..3 {
            let dev = self.wind_ned_mps[i] - env.wind_ned_mps[i];
            self.wind_ned_mps[i] = env.wind_ned_mps[i] + a * dev + b * self.rng.normal();
        }
    }

    /// Integrates to `t_end_s`; returns early (state left as it is) if the state stops
    /// being finite, which the caller sees as a non-finite position.
    pub fn advance_to(&mut self, t_end_s: f64) {
        self.sample_due();
        while self.t_s < t_end_s - 1e-12 {
            let next_event = self
                .rate_schedule
                .next_t()
                .min(self.imu_schedule.next_t())
                .min(self.range_schedule.next_t())
                .min(self.truth_schedule.next_t());
            let t_next = (self.t_s + self.params.max_physics_step_s).min(next_event).min(t_end_s);
            let dt = t_next - self.t_s;
            if dt <= 0.0 {
                self.sample_due();
                continue;
            }
            self.update_wind(dt);
            self.last_forces = self.dynamics.step(&mut self.state, &self.motor_mix, self.wind_ned_mps, dt);
            let thrust_frac = self.thrust_frac();
            self.imu.advance_vibration(thrust_frac, dt);
            self.physics_steps += 1;
            self.t_s = t_next;
            if !self.state.position_ned_m.iter().all(|x| x.is_finite()) {
                return;
            }
            self.sample_due();
        }
    }

    pub fn drain_imu(&mut self) -> Vec<ImuSample> {
        std::mem::take(&mut self.imu_samples)
    }
    pub fn drain_range(&mut self) -> Vec<RangeSample> {
        std::mem::take(&mut self.range_samples)
    }
    pub fn drain_truth(&mut self) -> Vec<TruthSample> {
        std::mem::take(&mut self.truth_samples)
    }
}
