//! `ddev echo` and `ddev hz`: their command lines, as the library's options.

use ddev_launch::topic_tools::{EchoOptions, HzOptions};

#[derive(clap::Args)]
pub struct EchoArgs {
    /// The topic (`ddev/plant/vehicle_state`; the leading `ddev/` may be left out).
    pub topic: String,
    /// Only these fields, as dotted paths: `--fields header.seq,state.vx_mps`.
    #[arg(long, value_delimiter = ',')]
    pub fields: Vec<String>,
    /// Stop after this many samples (default: until Ctrl-C).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub count: Option<u64>,
    /// Give up when no sample has come for this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Read this recording instead of a running stack.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub run: crate::command::run_ref::RunRefArgs,
}

impl EchoArgs {
    pub fn options(&self) -> EchoOptions {
        EchoOptions {
            topic: self.topic.clone(),
            fields: self.fields.clone(),
            count: self.count,
            timeout: self.timeout,
            mcap: self.mcap.clone(),
            run: self.run.options(),
        }
    }
}

#[derive(clap::Args)]
pub struct HzArgs {
    /// The topic (`ddev/ampc/steering_cmd`; the leading `ddev/` may be left out).
    pub topic: String,
    /// Length of each measuring window, s (0.2..=60).
    #[arg(long, default_value_t = 1.0)]
    pub window: f64,
    /// Stop after this many windows (default: until Ctrl-C).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub count: Option<u64>,
    /// Give up when no sample has come for this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Read this recording instead of a running stack.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub run: crate::command::run_ref::RunRefArgs,
}

impl HzArgs {
    pub fn options(&self) -> HzOptions {
        HzOptions {
            topic: self.topic.clone(),
            window: self.window,
            count: self.count,
            timeout: self.timeout,
            mcap: self.mcap.clone(),
            run: self.run.options(),
        }
    }
}

pub fn echo(args: &EchoArgs) -> anyhow::Result<()> {
    ddev_launch::topic_tools::echo(&args.options())
}

pub fn hz(args: &HzArgs) -> anyhow::Result<()> {
    ddev_launch::topic_tools::hz(&args.options())
}
