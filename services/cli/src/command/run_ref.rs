//! The flags that name a running stack (`ddev monitor`, `echo`, `hz`).

use std::path::PathBuf;

use ddev_launch::attach::RunRef;

#[derive(clap::Args)]
pub struct RunRefArgs {
    /// The run's output folder (its run.toml names the prefix).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// The run's iceoryx2 prefix (instead of --out).
    #[arg(long)]
    pub prefix: Option<String>,
    /// With --prefix: the run's event kind (`socket` or `semaphore`; from run.toml otherwise).
    #[arg(long, env = "DDEV_EVENTS", default_value = "socket")]
    pub events: ddev_runtime::EventKind,
}

impl RunRefArgs {
    pub fn options(&self) -> RunRef {
        RunRef {
            out: self.out.clone(),
            prefix: self.prefix.clone(),
            events: self.events,
        }
    }
}
