//! The controller flags, declared once: `ddev sim`, `run`, `explain` and `export-fmu`
//! flatten them and hand the library a plain [`Variant`].

use std::path::PathBuf;

use ddev_variant::{Controller, Fault, Variant};
use ddev_vehicle::{SensorLink, StateSource};

/// `--controller`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerArg {
    /// LTV MPC with fixed parameters (default file: ltv_mpc_40kmh.toml).
    #[value(name = "ltv_mpc")]
    LtvMpc,
    /// Adaptive MPC: Np, Qy, R_delta from speed (ampc.toml).
    Ampc,
    /// Friction-aware AMPC: Np, Qy, R_delta from speed and the road μ it is told
    /// (ampc_mu.toml).
    #[value(name = "ampc_mu")]
    AmpcMu,
}

impl From<ControllerArg> for Controller {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::LtvMpc => Controller::LtvMpc,
            ControllerArg::Ampc => Controller::Ampc,
            ControllerArg::AmpcMu => Controller::AmpcMu,
        }
    }
}

/// `--sensors bus|direct`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SensorArg {
    Bus,
    Direct,
}

impl From<SensorArg> for SensorLink {
    fn from(s: SensorArg) -> Self {
        match s {
            SensorArg::Bus => SensorLink::Bus,
            SensorArg::Direct => SensorLink::Direct,
        }
    }
}

/// `--state plant|estimator`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StateArg {
    Plant,
    Estimator,
}

impl From<StateArg> for StateSource {
    fn from(s: StateArg) -> Self {
        match s {
            StateArg::Plant => StateSource::Plant,
            StateArg::Estimator => StateSource::Estimator,
        }
    }
}

/// The controller stack's flags: the controllers and their files. `ddev export-fmu` takes
/// these alone; every closed-loop verb takes them within [`VariantArgs`].
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct ControllerArgs {
    /// Upper-layer steering controller.
    #[arg(long, value_enum, default_value = "ampc")]
    pub controller: ControllerArg,
    /// Add LQR direct yaw moment control (the lower layer's M_z; in an exported FMU, the
    /// start value of its `dyc_enabled` parameter).
    #[arg(long)]
    pub dyc: bool,
    /// MPC config file (overrides the --controller default).
    #[arg(long)]
    pub mpc_config: Option<PathBuf>,
    /// DYC config file (default: the embedded configs/controllers/dyc.toml).
    #[arg(long)]
    pub dyc_config: Option<PathBuf>,
    /// Torque allocator config file (default: the embedded configs/controllers/allocator.toml).
    #[arg(long)]
    pub allocator_config: Option<PathBuf>,
    /// Vehicle parameter file (default: the paper's vehicle, configs/vehicle/paper.toml).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
}

/// The flags of a [`Variant`].
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct VariantArgs {
    #[command(flatten)]
    pub stack: ControllerArgs,
    /// Control period, ms (every stage).
    #[arg(long, default_value_t = 10)]
    pub period_ms: u32,
    #[arg(long = "fault", value_name = "SPEC", help = ddev_variant::fault::HELP)]
    pub faults: Vec<Fault>,
    /// Where the controllers' state comes from: the plant's ground truth, or the estimator
    /// on the simulated sensors (the scenario's [sensors]).
    #[arg(long, value_enum, default_value = "plant")]
    pub state: StateArg,
    /// Estimator config file (default: configs/controllers/estimator.toml).
    #[arg(long)]
    pub estimator_config: Option<PathBuf>,
    /// On estimated state, how the sensors reach the estimator: `bus` (their CAN frames
    /// through the bridge's gateway, as on the vehicle; the default) or `direct` (unquantised,
    /// for the figures without the bus). `ddev run`: default the topology's `[can] sensors`.
    #[arg(long, value_enum)]
    pub sensors: Option<SensorArg>,
}

impl VariantArgs {
    pub fn variant(&self) -> Variant {
        let c = &self.stack;
        Variant {
            controller: c.controller.into(),
            dyc: c.dyc,
            mpc_config: c.mpc_config.clone(),
            dyc_config: c.dyc_config.clone(),
            allocator_config: c.allocator_config.clone(),
            vehicle: c.vehicle.clone(),
            period_ms: self.period_ms,
            faults: self.faults.clone(),
            state: self.state.into(),
            estimator_config: self.estimator_config.clone(),
            sensors: self.sensors.map(Into::into),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        variant: VariantArgs,
    }

    #[test]
    fn the_default_variant_is_the_flags_defaults() {
        assert_eq!(
            Flags::parse_from(["ddev"]).variant.variant(),
            Variant::default()
        );
        let v = Flags::parse_from(["ddev", "--dyc", "--controller", "ltv_mpc"])
            .variant
            .variant();
        assert_eq!(v.label(), "ltv_mpc_dyc");
        assert_eq!(
            v.controller.default_config(),
            ddev_vehicle::config::embedded::LTV_MPC_40
        );
        // every --controller value is the name the library gives it
        for c in [
            ControllerArg::LtvMpc,
            ControllerArg::Ampc,
            ControllerArg::AmpcMu,
        ] {
            let name = clap::ValueEnum::to_possible_value(&c).map(|p| p.get_name().to_string());
            assert_eq!(name.as_deref(), Some(Controller::from(c).name()));
        }
    }
}
