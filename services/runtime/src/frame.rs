//! What the framework needs to know of a run to host one node: where its iceoryx2 files go,
//! which clock drives it, how long it waits for input, where its deadline log and cycles go,
//! its real-time settings, budget and fault injections. The application's run spec (its
//! topology, configs and sensors) builds one per node ([`StageSpec::frame`]); the runtime reads
//! nothing else of it.

use std::path::{Path, PathBuf};
use std::time::Duration;

use ddev_types::NodeId;
use serde::{Deserialize, Serialize};

use crate::rt::RtSettings;
use crate::{EventKind, IoxNode, RuntimeError};

/// Which clock drives the ticks: lockstep (the plant's tick, deterministic) or realtime (an
/// absolute periodic timer); the same stages run under both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// The plant waits for tick k's CAN frames before it integrates: deterministic.
    Lockstep,
    /// The plant ticks on an absolute periodic timer and applies what arrived (ZOH).
    Realtime,
}

/// One node's run, as the runtime sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The run's prefix, in front of every iceoryx2 name of the run.
    pub prefix: String,
    /// The run's iceoryx2 folder; absent: this process's ([`crate::ports::process_root`]).
    pub iceoryx2_root: Option<PathBuf>,
    pub events: EventKind,
    pub clock: Clock,
    pub period_ms: u32,
    /// How long the node waits for its input before that is a deadline miss.
    pub input_deadline: Duration,
    /// The run's deadline-miss log (JSON lines, appended by every node).
    pub deadline_log: PathBuf,
    /// Where the node writes its cycles (`<node>.csv`) at the end.
    pub cycles_dir: PathBuf,
    pub rt: Option<RtSettings>,
    /// A CPU wake-up latency request to hold for the run, µs.
    pub cpu_latency_us: Option<u32>,
    /// The budget of the node's own work, µs (none: not checked).
    pub work_budget_us: Option<f64>,
    /// The tick at which the node crashes on purpose (fault injection).
    pub crash_tick: Option<u64>,
    /// A delay injected into the node's work: how long, every N-th tick.
    pub delay: Option<(Duration, u64)>,
}

/// A run spec the runtime can host a node of.
pub trait StageSpec {
    /// The frame of `node` under this spec.
    fn frame(&self, node: NodeId) -> Frame;
}

impl Frame {
    pub fn lockstep(&self) -> bool {
        self.clock == Clock::Lockstep
    }

    /// The run's iceoryx2 node `name` (its prefix, its event kind, its folder).
    pub fn node(&self, name: &str) -> Result<IoxNode, RuntimeError> {
        run_node(
            name,
            &self.prefix,
            self.events,
            self.iceoryx2_root.as_deref(),
        )
    }

    /// This process's nodes of the run are gone: release what iceoryx2 keeps of the prefix.
    pub fn release(&self) {
        release_run(&self.prefix, self.iceoryx2_root.as_deref());
    }
}

/// The iceoryx2 node `name` of the run under `prefix`, in `root` (absent: this process's
/// folder).
pub fn run_node(
    name: &str,
    prefix: &str,
    events: EventKind,
    root: Option<&Path>,
) -> Result<IoxNode, RuntimeError> {
    match root {
        Some(root) => crate::ports::create_node_in(name, prefix, events, root),
        None => crate::create_node_with(name, prefix, events),
    }
}

/// This process's nodes of the run under `prefix` are gone: release what iceoryx2 keeps of
/// the prefix when no other node uses it ([`crate::ports::release_prefix`]).
pub fn release_run(prefix: &str, root: Option<&Path>) {
    let root = match root {
        Some(r) => r.to_path_buf(),
        None => match crate::ports::process_root() {
            Ok(r) => r,
            Err(_) => return,
        },
    };
    crate::ports::release_prefix(&root, prefix);
}
