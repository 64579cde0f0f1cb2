//! A vehicle FMU as the plant of `ddev sim` and of the plant process (`[plant] fmu`): the
//! archive unpacked, its library loaded, its variables mapped to ours by name — ours are
//! those of `ddev export-fmu --plant`, so our own plant FMU needs no mapping — and stepped
//! once per control tick.
//!
//! - `archive`: the `.fmu` unpacked and its `modelDescription.xml` read;
//! - `library`: the shared library loaded and one co-simulation instance of it;
//! - [`fmi2`]: the C types of the FMI 2.0 interface (shared with the export side, ddev-fmi);
//! - [`table`], [`plant`]: the variable table and the plant's variables in it, by which an
//!   FMU's variables are mapped to ours;
//! - [`FmuPlant`]: the FMU stepped as an [`ExternalPlant`](ddev_plant::ExternalPlant).
//!
//! This crate links no controller: the plant process depends on it, never on the export.
//! Loading a library is Linux's `dlopen`, so `library`, [`FmuPlant`] and [`vehicle_model`] are
//! Unix only; the rest (the archive, the tables, the C types) also builds for Windows, where
//! the export side compiles into the FMU's DLL.

mod archive;
pub mod fmi2;
#[cfg(unix)]
mod fmu_plant;
#[cfg(unix)]
mod library;
pub mod plant;
pub mod table;

use std::path::PathBuf;

pub use archive::{Description, Variable, parse};
#[cfg(unix)]
pub use fmu_plant::FmuPlant;

/// Why a vehicle FMU cannot be used (one line each).
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    #[error("{fmu}: {why}")]
    Archive { fmu: PathBuf, why: String },
    #[error("{path}: {why}")]
    Library { path: PathBuf, why: String },
    #[error("{call} failed ({status}){}", if log.is_empty() { String::new() } else { format!(": {log}") })]
    Call {
        call: &'static str,
        status: String,
        log: String,
    },
    #[error("[plant.variables]: {0}")]
    Mapping(String),
    #[error("{0}")]
    Output(String),
}

/// The vehicle model a scenario names: its `[plant] fmu`, or our two-track plant.
#[cfg(unix)]
pub fn vehicle_model(
    params: &ddev_vehicle::VehicleParams,
    scenario: &ddev_plant::Scenario,
) -> Result<ddev_plant::VehicleModel, HostError> {
    Ok(match &scenario.plant.fmu {
        Some(fmu) => ddev_plant::VehicleModel::External(Box::new(FmuPlant::open(
            fmu,
            &scenario.plant.variables,
        )?)),
        None => ddev_plant::VehicleModel::Native(ddev_plant::Plant::for_scenario(params, scenario)),
    })
}
