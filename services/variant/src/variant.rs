//! One variant of the closed loop: which controllers, with which configuration files,
//! faults and state source. `ddev sim`, `run` and `explain` fill it from their flags;
//! `compare`, `limits` and `tune-ampc` build it from [`Default`], which equals the flags'
//! defaults (a test of the command line holds it).

use std::path::{Path, PathBuf};

use ddev_sim::SimSetup;
use ddev_vehicle::config::embedded;
use ddev_vehicle::{SensorLink, StateSource};

use crate::fault::{self, Fault};

/// Which upper-layer controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// LTV MPC with fixed parameters (default file: ltv_mpc_40kmh.toml).
    LtvMpc,
    /// Adaptive MPC: Np, Qy, R_delta from speed (ampc.toml).
    Ampc,
    /// Friction-aware AMPC: Np, Qy, R_delta from speed and the road μ it is told
    /// (ampc_mu.toml).
    AmpcMu,
}

impl Controller {
    /// The embedded MPC config of this controller, when no MPC config file is given.
    pub fn default_config(self) -> (&'static str, &'static str) {
        match self {
            Controller::Ampc => embedded::AMPC,
            Controller::AmpcMu => embedded::AMPC_MU,
            Controller::LtvMpc => embedded::LTV_MPC_40,
        }
    }

    /// The name on the command line and in labels: `ampc`, `ampc_mu`, `ltv_mpc`.
    pub fn name(self) -> &'static str {
        match self {
            Controller::Ampc => "ampc",
            Controller::AmpcMu => "ampc_mu",
            Controller::LtvMpc => "ltv_mpc",
        }
    }
}

/// The one description of a variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// Upper-layer steering controller.
    pub controller: Controller,
    /// With LQR direct yaw moment control (the lower layer's M_z).
    pub dyc: bool,
    /// MPC config file (overrides the controller's default).
    pub mpc_config: Option<PathBuf>,
    /// DYC config file (default: the embedded configs/controllers/dyc.toml).
    pub dyc_config: Option<PathBuf>,
    /// Torque allocator config file (default: the embedded configs/controllers/allocator.toml).
    pub allocator_config: Option<PathBuf>,
    /// Vehicle parameter file (default: the paper's vehicle).
    pub vehicle: Option<PathBuf>,
    /// Control period, ms (every stage).
    pub period_ms: u32,
    pub faults: Vec<Fault>,
    /// Where the controllers' state comes from.
    pub state: StateSource,
    /// Estimator config file (default: configs/controllers/estimator.toml).
    pub estimator_config: Option<PathBuf>,
    /// On estimated state, how the sensors reach the estimator (None: the default of the
    /// command: the bus in `ddev sim`, the topology's `[can] sensors` in `ddev run`).
    pub sensors: Option<SensorLink>,
}

impl Default for Variant {
    fn default() -> Self {
        Self {
            controller: Controller::Ampc,
            dyc: false,
            mpc_config: None,
            dyc_config: None,
            allocator_config: None,
            vehicle: None,
            period_ms: 10,
            faults: Vec::new(),
            state: StateSource::Plant,
            estimator_config: None,
            sensors: None,
        }
    }
}

impl Variant {
    /// The closed-loop set-up for `scenario` (None: the embedded default).
    pub fn setup(&self, scenario: Option<&PathBuf>) -> anyhow::Result<SimSetup> {
        ddev_stack::spec::check_period_ms("--period-ms", self.period_ms)?;
        let mut setup = SimSetup {
            params: load_vehicle(self.vehicle.as_ref())?,
            scenario: load_scenario(scenario, embedded::SCENARIO_DLC_72)?,
            mpc: embedded::load_or(self.mpc_config.as_ref(), self.controller.default_config())?,
            dyc: embedded::load_or(self.dyc_config.as_ref(), embedded::DYC)?,
            allocator: embedded::load_or(self.allocator_config.as_ref(), embedded::ALLOCATOR)?,
            bridge: embedded::load_or(None, embedded::BRIDGE)?,
            dyc_enabled: self.dyc,
            control_period_s: f64::from(self.period_ms) / 1000.0,
            solver_fault_every: 0,
            state_source: self.state,
            sensor_link: self.sensors.unwrap_or_default(),
            estimator: embedded::load_or(self.estimator_config.as_ref(), embedded::ESTIMATOR)?,
            mismatch: ddev_sim::Mismatch::default(),
        };
        fault::apply_to_setup(&self.faults, &mut setup);
        ddev_vehicle::config::Validate::validate(&setup.scenario)
            .map_err(|e| anyhow::anyhow!("--fault: {e}"))?;
        Ok(setup)
    }

    /// `ampc`, `ltv_mpc_dyc`, …
    pub fn label(&self) -> String {
        let c = self.controller.name();
        if self.dyc {
            format!("{c}_dyc")
        } else {
            c.to_string()
        }
    }
}

/// Load a scenario file, or the embedded default when `path` is `None`.
pub fn load_scenario(
    path: Option<&PathBuf>,
    embedded: (&str, &str),
) -> anyhow::Result<ddev_plant::Scenario> {
    Ok(embedded::load_or(path, embedded)?)
}

/// Load a vehicle file, or the paper's vehicle when `path` is `None`.
pub fn load_vehicle(path: Option<&PathBuf>) -> anyhow::Result<ddev_vehicle::VehicleParams> {
    Ok(match path {
        Some(p) => ddev_vehicle::config::load_toml(p as &Path)?,
        None => ddev_vehicle::VehicleParams::paper()?,
    })
}
