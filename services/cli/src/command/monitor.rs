//! `ddev monitor`: its command line, as the library's options.

use ddev_launch::monitor::MonitorOptions;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub run: crate::command::run_ref::RunRefArgs,
    /// Refresh interval, ms.
    #[arg(long, default_value_t = 1000)]
    pub interval_ms: u64,
    /// Stop after this many refreshes (default: until Ctrl-C).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub count: Option<u64>,
}

impl Args {
    pub fn options(&self) -> MonitorOptions {
        MonitorOptions {
            run: self.run.options(),
            interval_ms: self.interval_ms,
            count: self.count,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_launch::monitor::run(&args.options())
}
