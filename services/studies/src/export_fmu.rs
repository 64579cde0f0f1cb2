//! `ddev export-fmu`: the controller stack as an FMI 2.0 co-simulation FMU, with
//! the configuration files it was exported with under `resources/` and its library for
//! Linux (and Windows, when that was built: [`crate::fmu_library`]).

use std::path::{Path, PathBuf};

use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_dyc::DycConfig;
use ddev_fmi::controller::{self, Io, RESOURCE_FILES, VARS};
use ddev_fmi::description::{Export, model_description};
use ddev_fmi::package::{Binaries, write_fmu};
use ddev_fmi::plant;
use ddev_fmi::table::{Causality, Var};
use ddev_plant::Scenario;
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::{Validate, embedded};
use serde::de::DeserializeOwned;

use ddev_variant::Controller;

use crate::fmu_library::Libraries;

#[derive(Clone)]
pub struct ExportFmuOptions {
    /// Scenario whose path and speed profile the controllers follow; default: the embedded
    /// 72 km/h double lane change.
    pub scenario: Option<PathBuf>,
    /// Upper-layer steering controller.
    pub controller: Controller,
    /// The FMU's `dyc_enabled` parameter starts true (direct yaw moment control acts).
    pub dyc: bool,
    /// MPC config file (overrides the --controller default).
    pub mpc_config: Option<PathBuf>,
    /// DYC config file (default: the embedded configs/controllers/dyc.toml).
    pub dyc_config: Option<PathBuf>,
    /// Torque allocator config file (default: the embedded configs/controllers/allocator.toml).
    pub allocator_config: Option<PathBuf>,
    /// Vehicle parameter file (default: the paper's vehicle, configs/vehicle/paper.toml).
    pub vehicle: Option<PathBuf>,
    /// The FMU's shared library (default: libddev_fmu.so from `cargo build --profile fmu -p
    /// ddev-fmu`, found beside this executable, and built first if it is missing there).
    pub library: Option<PathBuf>,
    /// The FMU's Windows DLL (default: ddev_fmu.dll from `cargo build --profile fmu -p
    /// ddev-fmu --target x86_64-pc-windows-gnu`, when it was built).
    pub windows_library: Option<PathBuf>,
    /// Export our two-track plant (the scenario's initial state and road) instead of the
    /// controller stack.
    pub plant: bool,
    /// Where to write the FMU (default: ddev_controller.fmu, or ddev_plant.fmu with --plant).
    pub out: Option<PathBuf>,
}

/// The text of `path` (or of the embedded default), checked to load as a `T` first.
fn checked<T: DeserializeOwned + Validate>(
    path: Option<&PathBuf>,
    default: (&'static str, &'static str),
) -> anyhow::Result<(T, String)> {
    let value = embedded::load_or::<T>(path, default)?;
    let text = match path {
        Some(p) => {
            ddev_vehicle::config::bounded::read_text(p, ddev_vehicle::config::MAX_CONFIG_BYTES)?
        }
        None => default.1.to_string(),
    };
    Ok((value, text))
}

/// The shared libraries to package.
fn libraries(a: &ExportFmuOptions) -> anyhow::Result<Libraries> {
    crate::fmu_library::libraries(a.library.as_deref(), a.windows_library.as_deref())
}

/// The archive's binaries: the libraries as found.
fn binaries(libs: &Libraries) -> Binaries<'_> {
    Binaries {
        linux64: &libs.linux64,
        win64: libs.win64.as_deref(),
    }
}

fn print_done<Io>(
    out: &Path,
    what: &str,
    vars: &[Var<Io>],
    step_s: f64,
    libs: &Libraries,
    res: &[&str],
) {
    let count = |c| vars.iter().filter(|v| v.causality == c).count();
    ddev_runtime::outln!(
        "ddev export-fmu: {} (FMI 2.0 co-simulation, {what}, {} ms step, {} inputs, {} \
         outputs, {} parameters)",
        out.display(),
        step_s * 1000.0,
        count(Causality::Input),
        count(Causality::Output),
        count(Causality::Parameter),
    );
    crate::fmu_library::print(libs);
    ddev_runtime::outln!("  resources {}", res.join(", "));
}

pub fn run(a: &ExportFmuOptions) -> anyhow::Result<()> {
    if a.plant {
        return run_plant(a);
    }
    let (_, vehicle) = checked::<VehicleParams>(a.vehicle.as_ref(), embedded::VEHICLE_PAPER)?;
    let (_, mpc) = checked::<MpcConfig>(a.mpc_config.as_ref(), a.controller.default_config())?;
    let (_, dyc) = checked::<DycConfig>(a.dyc_config.as_ref(), embedded::DYC)?;
    let (_, alloc) = checked::<AllocatorConfig>(a.allocator_config.as_ref(), embedded::ALLOCATOR)?;
    let (scenario, scenario_text) =
        checked::<Scenario>(a.scenario.as_ref(), embedded::SCENARIO_DLC_72)?;
    let libs = libraries(a)?;
    let mut io = Io::default();
    io.params.dyc_enabled = a.dyc;
    let label = ddev_variant::Variant {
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
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| "ddev_controller.fmu".into());
    let xml = model_description::<controller::Controller>(&export);
    write_fmu(&out, &xml, binaries(&libs), &resources)?;
    print_done(&out, &label, VARS, export.step_s, &libs, &RESOURCE_FILES);
    Ok(())
}

/// `--plant`: the two-track plant on the scenario's road, from its initial state.
fn run_plant(a: &ExportFmuOptions) -> anyhow::Result<()> {
    let (_, vehicle) = checked::<VehicleParams>(a.vehicle.as_ref(), embedded::VEHICLE_PAPER)?;
    let (scenario, scenario_text) =
        checked::<Scenario>(a.scenario.as_ref(), embedded::SCENARIO_DLC_72)?;
    let libs = libraries(a)?;
    let export = Export {
        model_name: "ddev_plant".into(),
        description: format!(
            "ddev-control two-track plant (brush tires, hub-motor and steering lags) on the \
             road of {}, from its initial state",
            scenario.name
        ),
        stop_time_s: scenario.duration_s,
        step_s: 0.01,
        io: plant::Io::default(),
    };
    let resources: Vec<(&str, &str)> = plant::RESOURCE_FILES
        .iter()
        .zip([vehicle.as_str(), scenario_text.as_str()])
        .map(|(n, t)| (*n, t))
        .collect();
    let out = a.out.clone().unwrap_or_else(|| "ddev_plant.fmu".into());
    let xml = model_description::<plant::PlantModel>(&export);
    write_fmu(&out, &xml, binaries(&libs), &resources)?;
    print_done(
        &out,
        "two-track plant",
        plant::VARS,
        export.step_s,
        &libs,
        &plant::RESOURCE_FILES,
    );
    Ok(())
}
