//! `ddev open-loop`: its command line, as the library's [`OpenLoopOptions`].

use std::path::PathBuf;

use ddev_studies::open_loop::OpenLoopOptions;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML (path, speed, friction, initial state, duration); default: embedded
    /// straight road at 72 km/h on mu = 0.9.
    pub scenario: Option<PathBuf>,
    /// Road-wheel steering profile, rad: const:V | step:V[@T0] | sine:AMP:FREQ_HZ[@T0] |
    /// ramp:RATE[:LIMIT][@T0] | csv:FILE (t,delta).
    #[arg(long, default_value = "step:0.02@1")]
    pub steer: String,
    /// Hub-motor torque profile per wheel, N m (same forms; csv may give t,FL,FR,RL,RR).
    /// The default balances drag and rolling resistance near 72 km/h.
    #[arg(long, default_value = "const:28")]
    pub torque: String,
    /// Write the time series here (its columns: docs/open-loop.md).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Sample period of the CSV, ms (the plant integrates at 1 ms).
    #[arg(long, default_value_t = 10)]
    pub sample_ms: u32,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Vehicle parameter file; default: the paper's vehicle (configs/vehicle/paper.toml).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
}

impl Args {
    pub fn options(&self) -> OpenLoopOptions {
        OpenLoopOptions {
            scenario: self.scenario.clone(),
            steer: self.steer.clone(),
            torque: self.torque.clone(),
            csv: self.csv.clone(),
            sample_ms: self.sample_ms,
            duration: self.duration,
            vehicle: self.vehicle.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_studies::open_loop::run(&args.options())
}
