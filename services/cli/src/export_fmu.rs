//! `ddev export-fmu`: the controller stack as an FMI 2.0 co-simulation FMU (issue 21), with
//! the configuration files it was exported with under `resources/`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_dyc::DycConfig;
use ddev_fmu::controller::{self, Io, RESOURCE_FILES, VARS};
use ddev_fmu::description::{Export, model_description};
use ddev_fmu::package::{find_library, write_fmu};
use ddev_fmu::table::Causality;
use ddev_plant::Scenario;
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::{Validate, embedded};
use serde::de::DeserializeOwned;

use crate::sim::Controller;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario whose path and speed profile the controllers follow; default: the embedded
    /// 72 km/h double lane change.
    pub scenario: Option<PathBuf>,
    /// Upper-layer steering controller.
    #[arg(long, value_enum, default_value = "ampc")]
    pub controller: Controller,
    /// The FMU's `dyc_enabled` parameter starts true (direct yaw moment control acts).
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
    /// The FMU's shared library (default: libddev_fmu.so from `cargo build --profile fmu -p
    /// ddev-fmu`, found beside this executable).
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Where to write the FMU.
    #[arg(long, default_value = "ddev_controller.fmu")]
    pub out: PathBuf,
}

/// The text of `path` (or of the embedded default), checked to load as a `T` first.
fn checked<T: DeserializeOwned + Validate>(
    path: Option<&PathBuf>,
    default: (&'static str, &'static str),
) -> anyhow::Result<(T, String)> {
    let value = embedded::load_or::<T>(path, default)?;
    let text = match path {
        Some(p) => std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?,
        None => default.1.to_string(),
    };
    Ok((value, text))
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let (_, vehicle) = checked::<VehicleParams>(a.vehicle.as_ref(), embedded::VEHICLE_PAPER)?;
    let (_, mpc) = checked::<MpcConfig>(a.mpc_config.as_ref(), a.controller.default_config())?;
    let (_, dyc) = checked::<DycConfig>(a.dyc_config.as_ref(), embedded::DYC)?;
    let (_, alloc) = checked::<AllocatorConfig>(a.allocator_config.as_ref(), embedded::ALLOCATOR)?;
    let (scenario, scenario_text) =
        checked::<Scenario>(a.scenario.as_ref(), embedded::SCENARIO_DLC_72)?;
    let exe = std::env::current_exe().context("where is this executable")?;
    let library = find_library(a.library.as_deref(), exe.parent().unwrap_or(Path::new(".")))?;
    let mut io = Io::default();
    io.params.dyc_enabled = a.dyc;
    let label = crate::sim::VariantArgs {
        controller: a.controller,
        dyc: a.dyc,
        ..Default::default()
    }
    .label();
    let export = Export {
        model_name: format!("ddev_controller_{label}"),
        description: format!(
            "ddev-control controller stack ({label}): AMPC steering, LQR DYC, speed loop and \
             four-wheel torque allocation, one control tick per step ({})",
            scenario.name
        ),
        stop_time_s: scenario.duration_s,
        step_s: io.params.period_s,
        io,
    };
    let texts = [vehicle, mpc, dyc, alloc, scenario_text];
    let resources: Vec<(&str, &str)> = RESOURCE_FILES
        .iter()
        .zip(&texts)
        .map(|(n, t)| (*n, t.as_str()))
        .collect();
    write_fmu(
        &a.out,
        &model_description::<controller::Controller>(&export),
        &library,
        &resources,
    )?;
    let count = |c| VARS.iter().filter(|v| v.causality == c).count();
    println!(
        "ddev export-fmu: {} (FMI 2.0 co-simulation, {label}, {} ms step, {} inputs, {} \
         outputs, {} parameters)",
        a.out.display(),
        export.io.params.period_s * 1000.0,
        count(Causality::Input),
        count(Causality::Output),
        count(Causality::Parameter),
    );
    println!("  library   {}", library.display());
    println!("  resources {}", RESOURCE_FILES.join(", "));
    Ok(())
}
