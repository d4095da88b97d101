//! quadsim: the simulated Racer AI (paper: "Drone specifications"), pure Rust.
//!
//! `Simulator` runs rigid-body physics, a Betaflight-style rate loop and the BMI088 and
//! LIDAR-Lite sensor models on one lockstep clock. Dynamics sit behind `VehicleDynamics`.

pub mod dynamics;
pub mod math;
pub mod params;
pub mod rate_controller;
pub mod rng;
pub mod sensors;
pub mod sim;

pub use dynamics::{QuadDynamics, RigidBodyState, VehicleDynamics};
pub use params::*;
pub use rate_controller::{RateCommand, RateController};
pub use sensors::{ImuSample, RangeSample};
pub use sim::{Simulator, TruthSample};
