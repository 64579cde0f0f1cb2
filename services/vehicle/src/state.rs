//! The one vehicle state every stage shares: what the plant knows of itself, what the
//! estimator makes of the sensors, what AMPC (eq. 7's x, y, ψ, v_x, v_y, φ̇) and the DYC
//! (eq. 20's β, φ̇) read, and what a run records. The wire form, `ddev_types::VehicleState`,
//! is this state under a message header: nothing is copied field by field.
//!
//! Also the one outcome of an optimisation ([`SolverStatus`]) the AMPC, the allocator, the
//! wire and the reports share.

use crate::sensors::Validity;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The vehicle's state at one instant (SI units, body frame for velocities).
///
/// It is also the wire's payload (`ddev_types::VehicleState` = header + `State`, sent
/// zero-copy), so it stays `#[repr(C)]` plain data: `f64`s, arrays of them and `u8`s only —
/// every bit pattern a value, no pointers, enums or bools (a peer's bytes are read as is and
/// then validated).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct State {
    /// Time since the start of the run.
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub vx_mps: f64,
    pub vy_mps: f64,
    pub yaw_rate_radps: f64,
    /// Sideslip at the CG, atan(v_y / v_x), and its rate.
    pub beta_rad: f64,
    pub beta_rate_radps: f64,
    /// Body-frame accelerations at the CG (v̇_x − v_y r, v̇_y + v_x r); the estimator's are
    /// the accelerometer's less its bias.
    pub ax_mps2: f64,
    pub ay_mps2: f64,
    /// Actual road-wheel steering angle (front).
    pub delta_rad: f64,
    pub wheel_speed_radps: [f64; 4],
    pub wheel_load_n: [f64; 4],
    /// Road friction coefficient as known to the state source.
    pub mu: f64,
    /// Distance travelled (the speed profile's abscissa).
    pub distance_m: f64,
    /// Which parts may be used; the ground truth has all.
    pub validity: Validity,
    /// Sensors the estimator has lost (bit `Sensor::bit`).
    pub sensors_lost: u8,
    /// 1σ of v_x, β, yaw and each position axis (0 for the ground truth).
    pub vx_std_mps: f64,
    pub beta_std_rad: f64,
    pub yaw_std_rad: f64,
    pub position_std_m: f64,
}

impl State {
    /// A state at rest but for pose and velocities (a scenario's start, a test's point).
    pub fn at(x_m: f64, y_m: f64, yaw_rad: f64, vx_mps: f64, vy_mps: f64, r_radps: f64) -> Self {
        Self {
            x_m,
            y_m,
            yaw_rad,
            vx_mps,
            vy_mps,
            yaw_rate_radps: r_radps,
            ..Self::default()
        }
    }
}

/// Outcome of an optimisation (AMPC QP, allocation QP), or why none was attempted; its
/// `u8` is the wire code.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum SolverStatus {
    /// No solve this tick (e.g. DYC inactive).
    #[default]
    NotRun = 0,
    Solved = 1,
    AlmostSolved = 2,
    MaxIterations = 3,
    MaxTime = 4,
    PrimalInfeasible = 5,
    DualInfeasible = 6,
    NumericalError = 7,
    /// The input was rejected before solving (NaN/Inf in the state, μ ≤ 0).
    InvalidInput = 8,
    /// Below the controller's lowest speed (the model divides by v_x): no solve, δ held.
    LowSpeed = 9,
}

impl SolverStatus {
    /// Every status, in the order of its code.
    pub const ALL: [SolverStatus; 10] = [
        Self::NotRun,
        Self::Solved,
        Self::AlmostSolved,
        Self::MaxIterations,
        Self::MaxTime,
        Self::PrimalInfeasible,
        Self::DualInfeasible,
        Self::NumericalError,
        Self::InvalidInput,
        Self::LowSpeed,
    ];

    /// Decode a wire byte; `None` for an unknown code.
    pub fn from_u8(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u8 == code)
    }

    /// Whether the solution may be applied as computed (no fallback needed).
    pub fn is_usable(self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }

    /// Short name for CSVs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::NotRun => "not_run",
            Self::Solved => "solved",
            Self::AlmostSolved => "almost_solved",
            Self::MaxIterations => "max_iterations",
            Self::MaxTime => "max_time",
            Self::PrimalInfeasible => "primal_infeasible",
            Self::DualInfeasible => "dual_infeasible",
            Self::NumericalError => "numerical_error",
            Self::InvalidInput => "invalid_input",
            Self::LowSpeed => "low_speed",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_status_round_trips_its_wire_code_and_unknown_codes_are_refused() {
        for s in SolverStatus::ALL {
            assert_eq!(SolverStatus::from_u8(s as u8), Some(s));
        }
        assert_eq!(SolverStatus::from_u8(10), None);
        assert_eq!(SolverStatus::from_u8(255), None);
    }
}
