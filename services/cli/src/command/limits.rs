//! `ddev limits`: its command line, as the library's [`LimitsOptions`].

use std::path::PathBuf;

use ddev_studies::limits::LimitsOptions;

#[derive(clap::Args)]
pub struct Args {
    /// ISO 3888 scenario whose course and vehicle width are driven (its speed and friction
    /// are replaced); default: the embedded ISO 3888-1 lane change.
    pub scenario: Option<PathBuf>,
    /// Road friction coefficients, one column each.
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.6,0.9")]
    pub mu: Vec<f64>,
    /// Lowest entry speed tried, km/h.
    #[arg(long, default_value_t = 20)]
    pub min_kmh: u32,
    /// Highest entry speed tried, km/h.
    #[arg(long, default_value_t = 160)]
    pub max_kmh: u32,
    /// Also drive every speed from the lowest to the limit found and list the ones that fail
    /// (bisection assumes that a pass lies below every fail; this shows where it does not).
    #[arg(long)]
    pub check_below: bool,
    /// Output folder (limits.md, limits.csv, limits.png).
    #[arg(long, default_value = "out/limits")]
    pub out: PathBuf,
    /// Run only part I (from 0) of N of the bisections and write their results to
    /// `<out>/limits.shard-I-of-N.json`; `ddev merge` turns the N files into the table.
    #[arg(long)]
    pub shard: Option<ddev_studies::shard::Shard>,
}

impl Args {
    pub fn options(&self) -> LimitsOptions {
        LimitsOptions {
            scenario: self.scenario.clone(),
            mu: self.mu.clone(),
            min_kmh: self.min_kmh,
            max_kmh: self.max_kmh,
            check_below: self.check_below,
            out: self.out.clone(),
            shard: self.shard,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::limits::run(&args.options())
}
