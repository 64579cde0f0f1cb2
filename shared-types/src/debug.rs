//! The AMPC's view of one step (`ddev/ampc/debug`), as controller debug topics are in this
//! field (Autoware's, acados' solver statistics): the predicted outputs over the horizon
//! beside their reference, the weights in force, the solver's effort. Published every tick,
//! read by recorders and tools only.

use iceoryx2::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::header::Header;
use crate::validate::{ValidationError, range};

/// `N` numbers as a JSON array (serde's own arrays stop at 32).
mod numbers {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer, const N: usize>(a: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(a.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| D::Error::invalid_length(n, &"the horizon's numbers"))
    }
}

/// One AMPC step laid open. Horizon arrays hold steps 1..=`np` (then zeros), in the QP's
/// frame (origin and heading of the path point nearest the vehicle: `ddev explain ampc`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("ddev.AmpcDebug.v1")]
#[repr(C)]
pub struct AmpcDebug {
    pub header: Header,
    /// Prediction and control horizon, and the weights (eq. 16) in force this tick.
    pub np: u32,
    pub nc: u32,
    pub q_y: f64,
    pub r_delta: f64,
    /// Slack ε of the softened stability constraints (the ρε² term of eq. 15).
    pub slack: f64,
    /// Solver iterations and the constraints active at its solution.
    pub iterations: u32,
    pub active_constraints: u32,
    /// Wall time of the step (linearise, condense, solve), ns (the node's clock).
    pub step_ns: u64,
    /// [`crate::SolverStatus`] as u8; the fallback as in `SteeringCmd` (0 this tick's
    /// solution, 1 the previous plan, 2 δ held).
    #[schemars(schema_with = "crate::codes::solver_status")]
    pub status: u8,
    #[schemars(schema_with = "crate::codes::fallback")]
    pub fallback: u8,
    #[serde(skip)]
    pub _pad: [u8; 6],
    /// Predicted heading θ and lateral position Y, and their reference (eq. 14).
    #[serde(with = "numbers")]
    #[schemars(with = "Vec<f64>")]
    pub predicted_heading_rad: [f64; AmpcDebug::HORIZON],
    #[serde(with = "numbers")]
    #[schemars(with = "Vec<f64>")]
    pub predicted_y_m: [f64; AmpcDebug::HORIZON],
    #[serde(with = "numbers")]
    #[schemars(with = "Vec<f64>")]
    pub reference_heading_rad: [f64; AmpcDebug::HORIZON],
    #[serde(with = "numbers")]
    #[schemars(with = "Vec<f64>")]
    pub reference_y_m: [f64; AmpcDebug::HORIZON],
    /// ΔU: the steering increments of the solution, one per sample over N_c (δ over the
    /// horizon is δ(k−1) plus their running sum).
    #[serde(with = "numbers")]
    #[schemars(with = "Vec<f64>")]
    pub steering_increments_rad: [f64; AmpcDebug::CONTROL],
}

impl AmpcDebug {
    /// The longest prediction horizon (the AMPC table's N_p ≤ 75) and control horizon.
    pub const HORIZON: usize = 75;
    pub const CONTROL: usize = 30;

    pub fn zeroed(header: Header) -> Self {
        Self {
            header,
            np: 0,
            nc: 0,
            q_y: 0.0,
            r_delta: 0.0,
            slack: 0.0,
            iterations: 0,
            active_constraints: 0,
            step_ns: 0,
            status: 0,
            fallback: 0,
            _pad: [0; 6],
            predicted_heading_rad: [0.0; Self::HORIZON],
            predicted_y_m: [0.0; Self::HORIZON],
            reference_heading_rad: [0.0; Self::HORIZON],
            reference_y_m: [0.0; Self::HORIZON],
            steering_increments_rad: [0.0; Self::CONTROL],
        }
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        if self.np as usize > Self::HORIZON || self.nc as usize > Self::CONTROL {
            return Err(ValidationError::Invalid {
                field: "np",
                reason: "np ≤ 75 and nc ≤ 30",
            });
        }
        range("q_y", self.q_y, 0.0, 1.0e9)?;
        range("r_delta", self.r_delta, 0.0, 1.0e9)?;
        if self.fallback > 2 {
            return Err(ValidationError::Invalid {
                field: "fallback",
                reason: "0, 1 or 2",
            });
        }
        let all = [
            &self.predicted_heading_rad,
            &self.predicted_y_m,
            &self.reference_heading_rad,
            &self.reference_y_m,
        ];
        if all.iter().any(|a| a.iter().any(|v| !v.is_finite()))
            || self.steering_increments_rad.iter().any(|v| !v.is_finite())
        {
            return Err(ValidationError::Invalid {
                field: "predicted",
                reason: "not finite",
            });
        }
        Ok(())
    }
}
