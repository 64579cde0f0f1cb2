//! The loop every control stage shares: wait on the trigger topic's listener in a WaitSet
//! with the expected period as the deadline, check each sample (seq increasing, gaps counted,
//! `validate()`), hand the newest valid one to the stage, publish Health, and stop on the last
//! tick or on SIGINT/SIGTERM (iceoryx2's signal handling, nothing else).
//!
//! A deadline miss (realtime) is a WARN trace event, a Health counter and a line in the run's
//! deadline-miss log; the stage is called with [`Input::Missed`] so it can act (the bridge
//! keeps sending and goes to the safe state). In lockstep the deadline is
//! [`crate::LOCKSTEP_TIMEOUT`] and a miss means the run has failed.
//!
//! [`Monitor`] is one node's supervision, in small parts: input admission
//! (`admission.rs`), deadlines and budgets (`deadline.rs`), Health and the exit report
//! (`health.rs`), fault injection (`injection.rs`) and the WaitSet loop (`wait_loop.rs`).

mod admission;
mod deadline;
mod health;
mod injection;
mod wait_loop;

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use ddev_types::{Health, NodeState, health_topic};
use serde::{Deserialize, Serialize};

use crate::clock::monotonic_ns;
pub use crate::cycles::Cycle;
use crate::cycles::{CYCLES_KEPT, CycleRing};
use crate::systemd::{Heartbeat, start_watchdog};
use crate::{Frame, Pub, RuntimeError};
pub use deadline::{DeadlineMiss, LOG_LIMITS, LogRead, read_log};

/// What a stage is called with.
#[derive(Debug, Clone, Copy)]
pub enum Input<T> {
    /// The newest valid sample of the trigger topic.
    Sample(T),
    /// Nothing arrived within the deadline (realtime), or the sample was rejected.
    Missed,
}

/// What the stage says after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// The run's last tick is done.
    Done,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    Done,
    /// SIGINT or SIGTERM.
    Signal,
}

/// Supervision counters (alive, deadline, logical), reported in Health and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    pub ticks: u64,
    pub deadline_misses: u64,
    pub invalid_inputs: u64,
    pub seq_gaps: u64,
    pub fallbacks: u64,
}

/// What a node prints on stdout as it exits (`DONE {json}`), for `ddev run`'s summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeReport {
    pub node: String,
    pub counters: Counters,
    /// Node-specific counters (the bridge's rejections and safe-state entries, …).
    pub extra: Vec<(String, u64)>,
    /// What the supervisor should show the user (e.g. a log file that could not be written,
    /// with its path and error).
    #[serde(default)]
    pub notes: Vec<String>,
}

/// One node's supervision: counters, Health publishing, the deadline-miss log.
pub struct Monitor {
    name: &'static str,
    lockstep: bool,
    deadline: Duration,
    health: Pub<Health>,
    pub counters: Counters,
    state: NodeState,
    last_status: u8,
    last_seq: Option<u64>,
    last_input_ns: u64,
    log: Option<std::fs::File>,
    injection: injection::Injection,
    /// Shared with the systemd watchdog thread.
    heartbeat: Arc<Heartbeat>,
    /// The budget of this stage's own work, µs (the topology's `[budgets]`).
    work_budget_us: Option<f64>,
    /// The newest cycles' work, for the run's trace (a fixed ring, allocated at start).
    cycles: CycleRing,
    cycles_path: std::path::PathBuf,
    /// For the exit report's `notes`.
    notes: Vec<String>,
    /// Ticks per second: the period of the `DDEV_LOG=info` summary line.
    summary_every: u64,
}

impl Monitor {
    pub fn open(
        node: &crate::IoxNode,
        name: &'static str,
        frame: &Frame,
    ) -> Result<Self, RuntimeError> {
        let topic = health_topic(name).ok_or_else(|| RuntimeError::Node {
            name: name.into(),
            reason: "no health topic for this node".into(),
        })?;
        let log =
            ddev_config::output::create(&frame.deadline_log, ddev_config::output::Open::Append)
                .map_err(|e| RuntimeError::Node {
                    name: name.into(),
                    reason: format!("{}: {e}", frame.deadline_log.display()),
                })?;
        if let Some(rt) = &frame.rt {
            crate::rt::apply(name, rt);
        }
        if let Some(us) = frame.cpu_latency_us {
            crate::rt::hold_cpu_latency(name, us);
        }
        let heartbeat = Arc::new(Heartbeat::default());
        start_watchdog(name, heartbeat.clone());
        tracing::info!(
            node = name,
            prefix = %frame.prefix,
            clock = ?frame.clock,
            period_ms = frame.period_ms,
            events = ?frame.events,
            "starting"
        );
        Ok(Self {
            name,
            lockstep: frame.lockstep(),
            deadline: frame.input_deadline,
            health: Pub::open(node, &topic)?,
            counters: Counters::default(),
            state: NodeState::Starting,
            last_status: 0,
            last_seq: None,
            last_input_ns: monotonic_ns(),
            log: Some(log),
            injection: injection::Injection::of(name, frame),
            heartbeat,
            work_budget_us: frame.work_budget_us,
            cycles: CycleRing::new(CYCLES_KEPT),
            cycles_path: frame.cycles_dir.join(format!("{name}.csv")),
            notes: Vec::new(),
            summary_every: u64::from(1000 / frame.period_ms.max(1)).max(1),
        })
    }

    pub fn set_state(&mut self, s: NodeState) {
        if s != self.state {
            tracing::info!(node = self.name, from = ?self.state, to = ?s, "state");
        }
        self.state = s;
    }

    /// The solver status of the last tick ([`ddev_types::SolverStatus`] as u8).
    pub fn set_status(&mut self, status: u8, fallback: bool) {
        self.last_status = status;
        self.counters.fallbacks += u64::from(fallback);
    }

    /// Record one cycle of work (no allocation: the newest [`CYCLES_KEPT`] are kept).
    pub fn record_cycle(&mut self, seq: u64, start_ns: u64, end_ns: u64) {
        self.cycles.push(Cycle {
            seq,
            start_ns,
            end_ns,
        });
    }

    /// A line for the exit report (not on the control path: at the end of the run).
    pub fn note(&mut self, text: impl Into<String>) {
        self.notes.push(text.into());
    }

    /// The control loop is alive: one beat per loop cycle (the systemd watchdog pings only
    /// while this advances).
    pub fn beat(&self) {
        self.heartbeat.beats.fetch_add(1, Ordering::Relaxed);
    }
}
