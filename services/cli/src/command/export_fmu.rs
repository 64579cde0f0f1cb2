//! `ddev export-fmu`: its command line, as the library's [`ExportFmuOptions`].

use std::path::PathBuf;

use ddev_studies::export_fmu::ExportFmuOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario whose path and speed profile the controllers follow; default: the embedded
    /// 72 km/h double lane change.
    pub scenario: Option<PathBuf>,
    /// Upper-layer steering controller.
    #[arg(long, value_enum, default_value = "ampc")]
    pub controller: crate::command::variant_args::ControllerArg,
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
    /// Export our two-track plant (the scenario's initial state and road) instead of the
    /// controller stack.
    #[arg(long)]
    pub plant: bool,
    /// Where to write the FMU (default: ddev_controller.fmu, or ddev_plant.fmu with --plant).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl Args {
    pub fn options(&self) -> ExportFmuOptions {
        ExportFmuOptions {
            scenario: self.scenario.clone(),
            controller: self.controller.into(),
            dyc: self.dyc,
            mpc_config: self.mpc_config.clone(),
            dyc_config: self.dyc_config.clone(),
            allocator_config: self.allocator_config.clone(),
            vehicle: self.vehicle.clone(),
            library: self.library.clone(),
            plant: self.plant,
            out: self.out.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::export_fmu::run(&args.options())
}
