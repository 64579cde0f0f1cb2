//! Which running stack a tool attaches to (`ddev monitor`, `ddev echo`, `ddev hz`): the
//! prefix named in a run folder's run.toml, or a prefix given outright.

use std::path::PathBuf;

use anyhow::Context;
use ddev_runtime::{EventKind, RunSpec};

#[derive(clap::Args)]
pub struct RunRef {
    /// The run's output folder (its run.toml names the prefix).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// The run's iceoryx2 prefix (instead of --out).
    #[arg(long)]
    pub prefix: Option<String>,
    /// With --prefix: the run's event kind (`socket` or `semaphore`; from run.toml otherwise).
    #[arg(long, env = "DDEV_EVENTS", default_value = "socket")]
    pub events: EventKind,
}

impl RunRef {
    /// The run's prefix and event kind.
    pub fn resolve(&self) -> anyhow::Result<(String, EventKind)> {
        if let Some(p) = &self.prefix {
            ddev_runtime::spec::check_prefix("--prefix", p)?;
            return Ok((p.clone(), self.events));
        }
        let path = self.out.join("run.toml");
        let text =
            ddev_vehicle::config::bounded::read_text(&path, ddev_vehicle::config::MAX_CONFIG_BYTES)
                .with_context(|| {
                    format!(
                        "{}: no run there (start one with ddev run, or pass --prefix)",
                        path.display()
                    )
                })?;
        let spec: RunSpec =
            toml::from_str(&text).with_context(|| format!("{}: not a run spec", path.display()))?;
        Ok((spec.prefix, spec.topology.events))
    }
}
