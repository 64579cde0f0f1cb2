//! `ddev tune-ampc`: its command line, as the library's [`TuneOptions`].

use std::path::PathBuf;

use ddev_studies::tune::TuneOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Speeds of the table, km/h.
    #[arg(long, value_delimiter = ',', default_value = "18,35,40,60,62,72")]
    pub speeds: Vec<f64>,
    /// Prediction horizons N_p of the grid (each ≤ 75, the paper's limit).
    #[arg(long, value_delimiter = ',', default_value = "12,16,21,30,45,63,75")]
    pub np: Vec<usize>,
    /// Lateral-error weights Q_y of the grid (each ≥ 2).
    #[arg(long, value_delimiter = ',', default_value = "2,4,20,100,600,2400")]
    pub q_y: Vec<f64>,
    /// Steering-rate weights R_Δδ of the grid.
    #[arg(long, value_delimiter = ',', default_value = "500,1500,2500,3700")]
    pub r_delta: Vec<f64>,
    /// Scenario whose path and friction are used (its speed is replaced); default: the
    /// embedded double lane change on mu = 0.6.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Road friction coefficients, one table each, the controllers told the road's μ: the
    /// first is the file's own `points`, the others `[[schedule.roads]]` (default: the
    /// scenario's road alone).
    #[arg(long, value_delimiter = ',')]
    pub mu: Vec<f64>,
    /// MPC file whose common settings the table inherits (default: the embedded ampc_paper.toml).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// Where to write the table config.
    #[arg(long, default_value = "out/ampc_tuned.toml")]
    pub out: PathBuf,
    /// Run only part I (from 0) of N of the grid's runs and write their scores to
    /// `tune-ampc.shard-I-of-N.json` beside --out; `ddev merge` writes the table.
    #[arg(long)]
    pub shard: Option<ddev_studies::shard::Shard>,
}

impl Args {
    pub fn options(&self) -> TuneOptions {
        TuneOptions {
            speeds: self.speeds.clone(),
            np: self.np.clone(),
            q_y: self.q_y.clone(),
            r_delta: self.r_delta.clone(),
            scenario: self.scenario.clone(),
            mu: self.mu.clone(),
            base: self.base.clone(),
            out: self.out.clone(),
            shard: self.shard,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::tune::run(&args.options())
}
