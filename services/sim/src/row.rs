//! What a run records tick by tick: the [`SimRow`], and the true offset from the path that
//! a row carries on estimated state.

use ddev_allocator::AllocationStatus;
use ddev_ampc::AmpcOutput;
use ddev_dyc::DycOutput;
use ddev_estimator::friction::FrictionEstimate;
use ddev_plant::PlantOutputs;
use ddev_vehicle::{Path, State};

/// One row of the time series, at tick k.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimRow {
    pub tick: u64,
    pub plant: PlantOutputs,
    pub ampc: AmpcOutput,
    pub dyc: DycOutput,
    pub torque_nm: [f64; 4],
    pub allocation: AllocationStatus,
    pub target_speed_mps: f64,
    /// Wheels the allocator could use (bit i = wheel i, FL, FR, RL, RR).
    pub available_mask: u8,
    /// The CAN bridge held the safe state (zero torque, steering held) this tick.
    pub bridge_safe_state: bool,
    /// The vehicle's nearest path point (the reference position).
    pub x_ref_m: f64,
    pub y_ref_m: f64,
    /// The true lateral offset from the path (the AMPC's own is on its input state).
    pub lateral_error_m: f64,
    /// What the estimator made of the sensors (state source `estimator`).
    pub estimate: Option<State>,
    /// The road μ the controllers used (told, or the friction filter's).
    pub mu_used: f64,
    /// What the friction filter made of the road (mismatch `estimate_mu`).
    pub friction: Option<FrictionEstimate>,
}

impl SimRow {
    /// φ̇ − φ̇_ref (eq. 24 reference).
    pub fn yaw_rate_error_radps(&self) -> f64 {
        self.plant.state.yaw_rate_radps - self.dyc.yaw_rate_ref_radps
    }
}

/// The vehicle's true lateral offset from the path, tick by tick (on estimated state the
/// AMPC's own offset is the estimate's).
#[derive(Debug, Clone)]
pub struct TruePathError {
    path: Path,
    s_hint: Option<f64>,
}

impl TruePathError {
    pub fn new(path: Path) -> Self {
        Self { path, s_hint: None }
    }

    /// The offset of the true position (x, y), m (positive: left of the path).
    pub fn lateral_error_m(&mut self, x_m: f64, y_m: f64) -> f64 {
        let proj = self.path.project(x_m, y_m, self.s_hint);
        self.s_hint = Some(proj.point.s);
        proj.lateral_error_m
    }
}
