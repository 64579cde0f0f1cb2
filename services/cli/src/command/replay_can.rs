//! `ddev replay-can`: its command line, as the library's options.

use std::path::PathBuf;

use ddev_launch::replay_can::ReplayCanOptions;

#[derive(clap::Args)]
pub struct Args {
    /// The bus log (candump -L; `ddev run`'s can.log, or `candump -L -x can0` in a car).
    pub file: PathBuf,
    /// The drive's MCAP recording: its configs and its GNSS fixes.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Without --recording: the scenario (its road is the path to follow).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Without --recording: add the direct yaw moment control.
    #[arg(long)]
    pub dyc: bool,
    /// Replay this many times faster than recorded (0.01..=1000).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// As fast as the stack computes (no pacing).
    #[arg(long)]
    pub fast: bool,
    /// Output folder (the CSV).
    #[arg(long, default_value = "replay-can")]
    pub out: PathBuf,
}

impl Args {
    pub fn options(&self) -> ReplayCanOptions {
        ReplayCanOptions {
            file: self.file.clone(),
            recording: self.recording.clone(),
            scenario: self.scenario.clone(),
            dyc: self.dyc,
            rate: self.rate,
            fast: self.fast,
            out: self.out.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_launch::replay_can::run(&args.options())
}
