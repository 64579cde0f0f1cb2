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
    /// The FMU's Linux library (default: libddev_fmu.so of `cargo build --profile fmu -p
    /// ddev-fmu` beside this executable; when it is missing there and this ddev runs from the
    /// source tree's build, export-fmu runs that build first).
    #[arg(long, value_name = "SO")]
    pub library: Option<PathBuf>,
    /// The FMU's Windows DLL, packed as binaries/win64 (default: ddev_fmu.dll of `cargo build
    /// --profile fmu -p ddev-fmu --target x86_64-pc-windows-gnu` beside this executable's build,
    /// when it was built; without one the FMU is for Linux only, and export-fmu says so).
    #[arg(long, value_name = "DLL")]
    pub windows_library: Option<PathBuf>,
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
            windows_library: self.windows_library.clone(),
            plant: self.plant,
            out: self.out.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::export_fmu::run(&args.options())
}
