//! `ddev replay`: its command line, as the library's options.

use std::path::PathBuf;

use ddev_launch::replay::ReplayOptions;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (`ddev run` writes `<out>/<scenario>_<variant>.mcap`).
    pub file: PathBuf,
    /// The node to drive with the recorded inputs: ampc, dyc, allocator or estimator.
    #[arg(long, value_parser = replayable)]
    pub node: ddev_types::NodeId,
    /// Use this config instead of the recorded one: `mpc=configs/controllers/ampc.toml`
    /// (scenario, vehicle, mpc, dyc, allocator, bridge, estimator); repeatable.
    #[arg(long = "config", value_name = "NAME=FILE")]
    pub configs: Vec<String>,
    /// Realtime recordings: replay this many times faster than recorded (0.1..=100).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Folder for the node's spec, logs and the extracted configs.
    #[arg(long, default_value = "out/replay")]
    pub out: PathBuf,
}

impl Args {
    pub fn options(&self) -> ReplayOptions {
        ReplayOptions {
            file: self.file.clone(),
            node: self.node,
            configs: self.configs.clone(),
            rate: self.rate,
            out: self.out.clone(),
        }
    }
}

/// `--node`: a node a replay can drive ([`ddev_launch::replay::REPLAYABLE`]).
fn replayable(s: &str) -> Result<ddev_types::NodeId, String> {
    let replayable = ddev_launch::replay::REPLAYABLE;
    match ddev_types::NodeId::from_name(s) {
        Some(n) if replayable.contains(&n) => Ok(n),
        _ => Err(format!(
            "allowed: one of {}",
            replayable.map(ddev_types::NodeId::name).join(", ")
        )),
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_launch::replay::run(&args.options())
}
