//! `ddev compare`: its command line, as the library's [`CompareOptions`].

use std::path::PathBuf;

use ddev_studies::compare::CompareOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Experiment TOML (configs/experiments/*.toml).
    pub experiment: PathBuf,
    /// Output folder for CSVs, figures and report.md (default: out/<experiment>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the variants one after the other instead of in parallel (same results).
    #[arg(long)]
    pub serial: bool,
    /// Run only part I (from 0) of N of the variants and write their runs to
    /// `<out>/compare.shard-I-of-N.json`; `ddev merge` writes the CSVs, figures and report.
    #[arg(long)]
    pub shard: Option<ddev_studies::shard::Shard>,
}

impl Args {
    pub fn options(&self) -> CompareOptions {
        CompareOptions {
            experiment: self.experiment.clone(),
            out: self.out.clone(),
            serial: self.serial,
            shard: self.shard,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::compare::run(&args.options())
}
