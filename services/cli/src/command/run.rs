//! `ddev run`: its command line, as the library's options.

use std::path::PathBuf;

use ddev_launch::run::{NodeOptions, RunOptions};

#[derive(clap::Args)]
pub struct Args {
    /// Deploy topology (configs/deploy/*.toml); default: the embedded lockstep.toml.
    pub topology: Option<PathBuf>,
    /// Scenario TOML; default: the embedded 72 km/h double lane change.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: crate::command::variant_args::VariantArgs,
    /// Run this long instead of the scenario's duration, s (e.g. a 60 s realtime run).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder (run spec, configs, CSVs, node logs, CAN log, latency, deadline misses).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// iceoryx2 prefix of the run's resources (default: ddev_<pid>_).
    #[arg(long)]
    pub prefix: Option<String>,
    /// The file mode mask of everything the run writes (octal): by default its folders are
    /// 0750 and its files 0640, a vehicle's logs being private; `--umask 022` opens them to
    /// every user.
    #[arg(long, default_value = "027", value_parser = ddev_launch::run::parse_umask)]
    pub umask: u32,
    /// Make a node exit with a failure at a tick, once (to show supervision): `ampc@200`.
    #[arg(long)]
    pub inject_crash: Option<ddev_stack::spec::Crash>,
    /// Make a node's work take longer on purpose (deadline misses to trace and show):
    /// `ampc=15@every 100` (ms; every 100th tick), `dyc=2` (every tick).
    #[arg(long)]
    pub inject_delay: Option<ddev_stack::spec::Delay>,
    /// Write a Chrome/Perfetto trace of the run (ui.perfetto.dev opens it): a track per
    /// process, a slice per cycle, flows along the pipeline, an event per deadline miss.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// How the run's listeners are woken, overriding the topology's `events`: `socket`
    /// (iceoryx2's Unix datagram sockets) or `semaphore` (a futex wake in shared memory).
    #[arg(long, env = "DDEV_EVENTS")]
    pub events: Option<ddev_runtime::EventKind>,
    /// Do not write the run's MCAP recording (`<scenario>_<variant>.mcap`: every topic, the
    /// CAN frames, Health, deadline misses, the configs; Foxglove opens it).
    #[arg(long)]
    pub no_mcap: bool,
    /// Serve the run's topics live on the Foxglove WebSocket protocol, read-only (Foxglove →
    /// Open connection → Foxglove WebSocket → ws://ADDR; layout: configs/foxglove/dlc.json).
    /// `--foxglove` alone serves on 127.0.0.1:8765 (loopback); `--foxglove ADDR` on another
    /// address; port 0 picks a free one.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Print the report as one JSON object on stdout instead of the text (the summary's
    /// figures, per-hop latency, every node's counters, the outputs).
    #[arg(long)]
    pub json: bool,
}

impl Args {
    pub fn options(&self) -> RunOptions {
        RunOptions {
            topology: self.topology.clone(),
            scenario: self.scenario.clone(),
            variant: self.variant.variant(),
            duration: self.duration,
            out: self.out.clone(),
            prefix: self.prefix.clone(),
            umask: self.umask,
            inject_crash: self.inject_crash.clone(),
            inject_delay: self.inject_delay.clone(),
            trace: self.trace.clone(),
            events: self.events,
            no_mcap: self.no_mcap,
            foxglove: self.foxglove,
            json: self.json,
        }
    }
}

/// The hidden `ddev node <name> --spec FILE`.
#[derive(clap::Args)]
pub struct NodeArgs {
    /// The node process: can-bridge, allocator, dyc, ampc, estimator, gnss or plant.
    pub name: ddev_types::NodeId,
    /// The run spec the node reads (`ddev run` writes it; the units read
    /// /etc/ddev/run.toml).
    #[arg(long)]
    pub spec: PathBuf,
}

impl NodeArgs {
    pub fn options(&self) -> NodeOptions {
        NodeOptions {
            name: self.name,
            spec: self.spec.clone(),
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_launch::run::run(&args.options())
}

pub fn node(args: &NodeArgs) -> anyhow::Result<()> {
    ddev_launch::run::node(&args.options())
}
