//! The vehicle model that closes the loop: our two-track plant, or an external one (a vehicle
//! FMU, `[plant] fmu`) behind [`ExternalPlant`].

use crate::{Commands, Plant, PlantOutputs, SNAPSHOT_LEN};

/// A vehicle model outside this crate, stepped once per control tick.
pub trait ExternalPlant: std::fmt::Debug + Send {
    /// The outputs now: after the last step, with the commands it held.
    fn outputs(&self) -> PlantOutputs;
    /// Hold `u` for `period_s`; an error ends the run (its text says why).
    fn advance(&mut self, u: &Commands, period_s: f64) -> Result<(), String>;
}

// the native plant is the hot path: kept inline rather than boxed like the rare external one
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum VehicleModel {
    Native(Plant),
    External(Box<dyn ExternalPlant>),
}

impl VehicleModel {
    /// Outputs now, with `u` the commands about to act.
    pub fn outputs(&self, u: &Commands) -> PlantOutputs {
        match self {
            Self::Native(p) => p.outputs(u),
            Self::External(p) => p.outputs(),
        }
    }

    /// The steering angle the actuator follows (an external model has no castor: checked at
    /// build time, no steering-free fault runs on it).
    pub fn steering_target_rad(&self, decoded_rad: f64, free: bool) -> f64 {
        match self {
            Self::Native(p) => p.steering_target_rad(decoded_rad, free),
            Self::External(_) => decoded_rad,
        }
    }

    pub fn advance(&mut self, u: &Commands, steps: usize, period_s: f64) -> Result<(), String> {
        match self {
            Self::Native(p) => {
                p.advance(u, steps);
                Ok(())
            }
            Self::External(p) => p.advance(u, period_s),
        }
    }

    /// Integration steps per control tick (an external model steps once per tick).
    pub fn steps_per(&self, period_s: f64) -> usize {
        match self {
            Self::Native(p) => p.steps_per(period_s),
            Self::External(_) => 1,
        }
    }

    /// Our plant's integrator state (a restarted plant node continues from it); None for an
    /// external model, which cannot be snapshot.
    pub fn snapshot(&self) -> Option<[f64; SNAPSHOT_LEN]> {
        match self {
            Self::Native(p) => Some(p.snapshot()),
            Self::External(_) => None,
        }
    }

    pub fn time_s(&self) -> f64 {
        match self {
            Self::Native(p) => p.time_s(),
            Self::External(p) => p.outputs().state.t_s,
        }
    }
}
