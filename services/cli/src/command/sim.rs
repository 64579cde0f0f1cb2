//! `ddev sim`: its command line, as the library's [`SimOptions`].

use std::path::PathBuf;

use ddev_studies::sim::SimOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML; default: the embedded 72 km/h double lane change on mu = 0.6.
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: crate::command::variant_args::VariantArgs,
    /// Write `<scenario>_<controller>[_dyc].csv` and its `.mcap` recording into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --out: no MCAP recording (the CSV only).
    #[arg(long)]
    pub no_mcap: bool,
    /// Print the CSV's columns (name, unit, the stage that fills it) and exit.
    #[arg(long)]
    pub columns: bool,
    /// Print the summary as one JSON object (stdout) instead of the text lines.
    #[arg(long)]
    pub json: bool,
}

impl Args {
    pub fn options(&self) -> SimOptions {
        SimOptions {
            scenario: self.scenario.clone(),
            variant: self.variant.variant(),
            out: self.out.clone(),
            no_mcap: self.no_mcap,
            columns: self.columns,
            json: self.json,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::sim::run(&args.options())
}
