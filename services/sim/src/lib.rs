//! The closed loop in one process (`ddev sim`, `ddev compare`, `ddev explain`): the plant and
//! the AMPC, DYC and allocator cores composed directly, in lockstep at the configured rates.
//!
//! One control tick k (every `control_period_s`): read the plant's state; AMPC → δ_f;
//! DYC → [F_x, M_z]; allocator → four torques; the CAN bridge's safety rules and DBC
//! encoding (alive counter, CRC); the emulated inverters and steering ECU decode the frames;
//! hold what they decoded over the plant's RK4 steps to tick k + 1 (zero-order hold, as the
//! multi-process lockstep run does), so both see the bus's quantisation.
//!
//! The ECUs' feedback frames of tick k (actual torque, wheel speed, fault) go to the bridge's
//! [`FeedbackMonitor`] at tick k; the wheels it finds available are the allocator's at tick
//! k + 1 (in the multi-process run the bridge publishes them after the allocator's tick k),
//! and the bridge itself zeroes an unavailable wheel at once.
//!
//! The controllers read a [`State`]: the plant's ground truth, or (state source `estimator`)
//! what the estimator makes of the simulated sensors ([`SensorModel`]) and the inverters'
//! torque feedback of tick k − 1. Every metric is taken on the ground truth.

pub mod metrics;
mod row;
mod setup;
mod simulation;
pub mod stack;

pub use ddev_plant::ExternalPlant;
pub use metrics::{EstimationErrors, FrictionErrors, Summary, SummaryBuilder, cone_score};
pub use row::{SimRow, TruePathError};
pub use setup::{Mismatch, SimSetup};
pub use simulation::Simulation;
pub use stack::{ActuatorView, ControlStack, StackConfig, StackOutput};

/// Why a simulation could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("AMPC: {0}")]
    Ampc(#[from] ddev_ampc::BuildError),
    #[error("DYC: {0}")]
    Dyc(#[from] ddev_dyc::BuildError),
    #[error("control period {0} s: allowed (0.001, 0.1] and a multiple of the plant step")]
    Period(f64),
    #[error("CAN layout: {0}")]
    Can(#[from] ddev_can::DbcLoadError),
    #[error("{0}")]
    ExternalPlant(&'static str),
}
