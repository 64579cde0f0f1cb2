//! The framework every node runs on: typed iceoryx2 ports under a run-specific prefix
//! ([`ports`]), what it needs to know of a run to host a node ([`frame`]), the stage loop with
//! WaitSet deadlines, Health and the deadline-miss log ([`monitor`]), both clocks ([`clock`]),
//! real-time settings ([`rt`]), systemd, tracing ([`telemetry`]). It knows nothing of the
//! application's topology, configs or sensors: `ddev-stack` holds those.

use std::time::Duration;

pub mod clock;
pub mod console;
pub mod cycles;
pub mod frame;
pub mod identity;
pub mod monitor;
pub mod observer;
pub mod ports;
pub mod rt;
pub mod run_stage;
pub mod serial;
pub mod signals;
pub mod systemd;
pub mod telemetry;

pub use frame::{Clock, Frame, StageSpec};
pub use monitor::{Ended, Flow, Input, Monitor};
pub use ports::{EventKind, IoxNode, Pub, Sub, create_node, create_node_in, create_node_with};
pub use run_stage::{Stage, run_stage};

/// Why a port could not be opened or used, a config not loaded, a core not built.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// An iceoryx2 call failed: on which node or topic, which operation, and iceoryx2's own
    /// typed error as the source.
    #[error("{on}: iceoryx2 {op}")]
    Iceoryx2 {
        on: String,
        op: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("iceoryx2 node {name}: {reason}")]
    Node { name: String, reason: String },
    #[error("topic {topic}: {reason}")]
    Topic { topic: &'static str, reason: String },
    /// SIGINT or SIGTERM came while the node was `during` something (waiting for its
    /// readers, …): a clean stop, not a failure.
    #[error("stopped by a signal while {during}")]
    Stopped { during: String },
    #[error("CAN {interface}: {reason}")]
    Can { interface: String, reason: String },
    /// A config file the spec names (its file, field and allowed range are in the error).
    #[error(transparent)]
    Config(#[from] ddev_config::ConfigError),
    /// A stage's core refused its configuration.
    #[error("{stage}")]
    Build {
        stage: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl RuntimeError {
    /// For `map_err`: iceoryx2's error of operation `op` on `on` (a node or topic name).
    pub fn iceoryx2<E: std::error::Error + Send + Sync + 'static>(
        on: impl Into<String>,
        op: &'static str,
    ) -> impl FnOnce(E) -> RuntimeError {
        let on = on.into();
        move |e| RuntimeError::Iceoryx2 {
            on,
            op,
            source: Box::new(e),
        }
    }

    /// Whether this is a stop a signal asked for ([`RuntimeError::Stopped`]).
    pub fn is_stop(&self) -> bool {
        matches!(self, Self::Stopped { .. })
    }

    /// For `map_err`: the core of `stage` could not be built.
    pub fn build<E: std::error::Error + Send + Sync + 'static>(
        stage: &'static str,
    ) -> impl FnOnce(E) -> RuntimeError {
        move |e| RuntimeError::Build {
            stage,
            source: Box::new(e),
        }
    }
}

/// Tell the supervisor that this node's ports are up: one line on stdout for `ddev run`,
/// READY=1 for systemd.
pub fn ready(name: &str) {
    use std::io::Write;
    systemd::notify_ready(name);
    let mut out = std::io::stdout();
    let _ = writeln!(out, "READY {name}");
    let _ = out.flush();
}

/// How long a lockstep stage waits for its input before it gives up.
pub const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);
