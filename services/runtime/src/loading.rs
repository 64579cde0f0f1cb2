//! Loading what a run spec names (one place for every node and `ddev run`).

use ddev_vehicle::config::{Validate, load_toml};
use serde::de::DeserializeOwned;

use crate::RunSpec;

/// Load a config file named by the spec, with the file in the error.
pub fn load<T: DeserializeOwned + Validate>(path: &std::path::Path) -> anyhow_free::Result<T> {
    Ok(load_toml(path)?)
}

/// The vehicle of the run (the paper's when the spec names none).
pub fn vehicle(spec: &RunSpec) -> anyhow_free::Result<ddev_vehicle::VehicleParams> {
    match &spec.vehicle {
        Some(p) => load(p),
        None => ddev_vehicle::VehicleParams::paper().map_err(|e| crate::RuntimeError::Node {
            name: "config".into(),
            reason: e.to_string(),
        }),
    }
}

/// Result alias without anyhow (the runtime is a library).
pub mod anyhow_free {
    pub type Result<T> = std::result::Result<T, crate::RuntimeError>;
}
