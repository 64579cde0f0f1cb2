//! Which running stack a tool attaches to (`ddev monitor`, `ddev echo`, `ddev hz`): the run a
//! run folder's run.toml names, or a prefix given outright (its iceoryx2 folder found among
//! this user's runs, the user's folder and the units' /run/ddev/iceoryx2).

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_runtime::{EventKind, IoxNode};
use ddev_stack::RunSpec;

/// The units' iceoryx2 folder (configs/systemd/run.toml).
const UNITS_ROOT: &str = "/run/ddev/iceoryx2";

#[derive(Clone, Debug)]
pub struct RunRef {
    /// The run's output folder (its run.toml names the prefix).
    pub out: PathBuf,
    /// The run's iceoryx2 prefix (instead of --out).
    pub prefix: Option<String>,
    /// With --prefix: the run's event kind (`socket` or `semaphore`; from run.toml otherwise).
    pub events: EventKind,
}

/// A running stack as a tool reaches it.
pub struct Attached {
    pub prefix: String,
    pub events: EventKind,
    /// The run's iceoryx2 folder.
    pub root: PathBuf,
}

impl Attached {
    /// A node of the tool's own in the run's folder.
    pub fn node(&self, name: &str) -> anyhow::Result<IoxNode> {
        Ok(ddev_runtime::create_node_in(
            name,
            &self.prefix,
            self.events,
            &self.root,
        )?)
    }
}

impl RunRef {
    /// The run's prefix, event kind and iceoryx2 folder.
    pub fn resolve(&self) -> anyhow::Result<Attached> {
        if let Some(p) = &self.prefix {
            ddev_stack::spec::check_prefix("--prefix", p)?;
            let root = ddev_runtime::ports::root::find_prefix(p, &[Path::new(UNITS_ROOT)])
                .with_context(|| {
                    format!("--prefix {p}: no run of this user under that prefix (ddev run prints its prefix)")
                })?;
            return Ok(Attached {
                prefix: p.clone(),
                events: self.events,
                root,
            });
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
        let root = match spec.iceoryx2_root {
            Some(r) => r,
            None => ddev_runtime::ports::process_root()?,
        };
        anyhow::ensure!(
            root.is_dir(),
            "{}: its run has ended (its iceoryx2 folder {} is gone)",
            path.display(),
            root.display()
        );
        Ok(Attached {
            prefix: spec.prefix,
            events: spec.topology.events,
            root,
        })
    }
}
