//! `ddev record --spec RUN.toml`: the recorder of a deployed stack.

use std::path::PathBuf;

use ddev_record::deployed::RecordOptions;

#[derive(clap::Args)]
pub struct Args {
    /// The run spec of the deployed stack (its prefix, iceoryx2 root and `[recording]`).
    #[arg(long)]
    pub spec: PathBuf,
    /// Record into this folder instead of `recording.dir`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Instead of `recording.max_file_mib`: begin the next file past this size, MiB.
    #[arg(long)]
    pub max_file_mib: Option<f64>,
    /// Instead of `recording.max_total_mib`: delete the oldest files past this total, MiB.
    #[arg(long)]
    pub max_total_mib: Option<f64>,
    /// Instead of `recording.foxglove`: serve the topics live on this address.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<String>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_record::deployed::run(&RecordOptions {
        spec: args.spec.clone(),
        out: args.out.clone(),
        max_file_mib: args.max_file_mib,
        max_total_mib: args.max_total_mib,
        foxglove: args.foxglove.clone(),
    })
}
