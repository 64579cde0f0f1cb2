//! `ddev explain`: its command line, as the library's [`ExplainOptions`].

use std::path::PathBuf;

use ddev_studies::explain::ExplainOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Which controller to explain (only `ampc` is explainable: the MPC layer).
    #[arg(value_parser = ["ampc"])]
    pub what: String,
    /// Scenario of the closed-loop run that leads to the explained state (default: the
    /// embedded 72 km/h double lane change).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: crate::command::variant_args::VariantArgs,
    /// When: a time in s (`2.5`), or an arc length along the path (`s=45`).
    #[arg(long)]
    pub at: String,
    /// Write the whole problem as JSON (fields documented in docs/explain-json.md).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

impl Args {
    pub fn options(&self) -> ExplainOptions {
        ExplainOptions {
            what: self.what.clone(),
            scenario: self.scenario.clone(),
            variant: self.variant.variant(),
            at: self.at.clone(),
            json: self.json.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::explain::run(&args.options())
}
