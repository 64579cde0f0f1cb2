//! `ddev recover FILE [--out COPY]`.

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (e.g. of a run that was killed before it could close it).
    pub file: PathBuf,
    /// Where the finished copy goes (default: FILE with `.recovered.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    ddev_record::mcap_salvage::recover(&args.file, args.out.as_deref())
}
