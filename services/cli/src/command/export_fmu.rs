//! `ddev export-fmu`: its command line, as the library's [`ExportFmuOptions`].

use std::path::PathBuf;

use ddev_studies::export_fmu::ExportFmuOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario whose path and speed profile the controllers follow; default: the embedded
    /// 72 km/h double lane change.
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub stack: crate::command::variant_args::ControllerArgs,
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
            controller: self.stack.controller.into(),
            dyc: self.stack.dyc,
            mpc_config: self.stack.mpc_config.clone(),
            dyc_config: self.stack.dyc_config.clone(),
            allocator_config: self.stack.allocator_config.clone(),
            vehicle: self.stack.vehicle.clone(),
            library: self.library.clone(),
            plant: self.plant,
            out: self.out.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::export_fmu::run(&args.options())
}
