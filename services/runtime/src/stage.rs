//! The loop every control stage shares: wait on the trigger topic's listener in a WaitSet
//! with the expected period as the deadline, check each sample (seq increasing, gaps counted,
//! `validate()`), hand the newest valid one to the stage, publish Health, and stop on the last
//! tick or on SIGINT/SIGTERM (iceoryx2's signal handling, nothing else).
//!
//! A deadline miss (realtime) is a WARN trace event, a Health counter and a line in the run's
//! deadline-miss log; the stage is called with [`Input::Missed`] so it can act (the bridge
//! keeps sending and goes to the safe state). In lockstep the deadline is
//! [`crate::LOCKSTEP_TIMEOUT`] and a miss means the run has failed.

use std::io::Write;
use std::time::Duration;

use ddev_types::{Header, Health, Message, NodeState, Stamp, health_topic};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use iceoryx2_bb_posix::signal::SignalHandler;
use serde::{Deserialize, Serialize};

use std::sync::Arc;
use std::sync::atomic::Ordering;

use crate::clock::monotonic_ns;
pub use crate::cycles::Cycle;
use crate::cycles::{CYCLES_KEPT, CycleRing};
use crate::systemd::{Heartbeat, notify_stopping, start_watchdog};
use crate::{Pub, RunSpec, RuntimeError, Sub};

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

/// The budget of a stage's own work (the plant's is its period, checked by its clock).
fn work_budget_us(name: &str, b: &crate::spec::Budgets) -> Option<f64> {
    match name {
        "ampc" => Some(b.ampc_us),
        "dyc" => Some(b.dyc_us),
        "allocator" => Some(b.allocator_us),
        "can-bridge" => Some(b.bridge_us),
        _ => None,
    }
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
    crash_tick: Option<u64>,
    delay: Option<(Duration, u64)>,
    /// Shared with the systemd watchdog thread.
    heartbeat: Arc<Heartbeat>,
    /// The budget of this stage's own work, µs (the topology's `[budgets]`).
    work_budget_us: Option<f64>,
    /// The newest cycles' work, for the run's trace (a fixed ring, allocated at start).
    cycles: CycleRing,
    cycles_path: std::path::PathBuf,
    /// For the exit report's `notes`.
    notes: Vec<String>,
}

impl Monitor {
    pub fn open(
        node: &Node<ipc::Service>,
        name: &'static str,
        spec: &RunSpec,
    ) -> Result<Self, RuntimeError> {
        let topic = health_topic(name).ok_or_else(|| RuntimeError::Node {
            name: name.into(),
            reason: "no health topic for this node".into(),
        })?;
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&spec.deadline_log)
            .map_err(|e| RuntimeError::Node {
                name: name.into(),
                reason: format!("{}: {e}", spec.deadline_log.display()),
            })?;
        if let Some(rt) = spec.topology.rt.get(name) {
            crate::rt::apply(name, rt);
        }
        let heartbeat = Arc::new(Heartbeat::default());
        start_watchdog(name, heartbeat.clone());
        Ok(Self {
            name,
            lockstep: spec.lockstep(),
            deadline: spec.input_deadline(),
            health: Pub::open(node, &topic)?,
            counters: Counters::default(),
            state: NodeState::Starting,
            last_status: 0,
            last_seq: None,
            last_input_ns: monotonic_ns(),
            log: Some(log),
            crash_tick: spec.crash_tick(name),
            delay: spec.delay_of(name),
            heartbeat,
            work_budget_us: work_budget_us(name, &spec.topology.budgets),
            cycles: CycleRing::new(CYCLES_KEPT),
            cycles_path: spec.cycles_dir.join(format!("{name}.csv")),
            notes: Vec::new(),
        })
    }

    pub fn set_state(&mut self, s: NodeState) {
        self.state = s;
    }

    /// The solver status of the last tick ([`ddev_types::SolverStatus`] as u8).
    pub fn set_status(&mut self, status: u8, fallback: bool) {
        self.last_status = status;
        self.counters.fallbacks += u64::from(fallback);
    }

    /// Check a trigger sample: seq strictly increasing (gaps counted) and `validate()`.
    fn admit<T: Message>(&mut self, topic: &str, v: T) -> Option<T> {
        let seq = v.header().seq;
        if self.last_seq.is_some_and(|l| seq <= l) {
            self.counters.invalid_inputs += 1;
            tracing::warn!(node = self.name, topic, seq, "seq not increasing: rejected");
            return None;
        }
        if let Err(e) = v.check() {
            self.counters.invalid_inputs += 1;
            tracing::warn!(node = self.name, topic, seq, error = %e, "invalid input: rejected");
            return None;
        }
        if let Some(l) = self.last_seq {
            self.counters.seq_gaps += seq - l - 1;
        }
        self.last_seq = Some(seq);
        Some(v)
    }

    /// A side input of tick `k` (e.g. the state beside the steering command): it was
    /// published before the trigger, so it is there; waits at most the input deadline.
    pub fn side<T: Message>(&mut self, sub: &Sub<T>, k: u64) -> Result<Option<T>, RuntimeError> {
        let v = sub.take_seq(k, self.deadline)?;
        match v {
            Some(v) => match v.check() {
                Ok(()) => Ok(Some(v)),
                Err(e) => {
                    self.counters.invalid_inputs += 1;
                    tracing::warn!(node = self.name, topic = sub.topic(), seq = k, error = %e,
                        "invalid input: rejected");
                    Ok(None)
                }
            },
            None if self.lockstep => Err(RuntimeError::Topic {
                topic: sub.topic(),
                reason: format!("no sample of tick {k} within {:?}", self.deadline),
            }),
            None => {
                self.deadline_miss(&format!("input {}", sub.topic()), k, None, "missing");
                Ok(None)
            }
        }
    }

    /// An optional side input of tick `k` (a sensor that may not have sent this tick): it was
    /// published before the trigger if at all, so this does not wait; `None` when it is not
    /// there (not a deadline miss: the consumer tracks the sensor's silence). Invalid samples
    /// are rejected and counted.
    pub fn side_optional<T: Message>(
        &mut self,
        sub: &Sub<T>,
        k: u64,
    ) -> Result<Option<T>, RuntimeError> {
        match sub.take_seq(k, std::time::Duration::ZERO)? {
            Some(v) if v.check().is_err() => {
                self.counters.invalid_inputs += 1;
                tracing::warn!(
                    node = self.name,
                    topic = sub.topic(),
                    seq = k,
                    "invalid input: rejected"
                );
                Ok(None)
            }
            v => Ok(v),
        }
    }

    /// A latest-value side input published after tick `k` of its producer (e.g. the bridge's
    /// actuator status of tick k − 1 beside demand k): lockstep takes exactly tick `k`'s, as
    /// [`Monitor::side`]; realtime takes the newest there, without waiting, and `None` (keep
    /// the last) when nothing new came. Invalid samples are rejected and counted.
    pub fn side_latest<T: Message>(
        &mut self,
        sub: &Sub<T>,
        k: u64,
    ) -> Result<Option<T>, RuntimeError> {
        if self.lockstep {
            return self.side(sub, k);
        }
        sub.consume_events()?;
        match sub.latest()? {
            Some(v) if v.check().is_err() => {
                self.counters.invalid_inputs += 1;
                tracing::warn!(
                    node = self.name,
                    topic = sub.topic(),
                    seq = v.header().seq,
                    "invalid input: rejected"
                );
                Ok(None)
            }
            v => Ok(v),
        }
    }

    /// Count and report a deadline miss: WARN, Health counter, a line in the run's log.
    pub fn deadline_miss(
        &mut self,
        what: &str,
        tick: u64,
        budget_actual_us: Option<(f64, f64)>,
        cause: &str,
    ) {
        self.counters.deadline_misses += 1;
        self.heartbeat
            .deadline_misses
            .store(self.counters.deadline_misses, Ordering::Relaxed);
        let (budget, actual) = budget_actual_us.unwrap_or((
            self.deadline.as_secs_f64() * 1e6,
            (monotonic_ns().saturating_sub(self.last_input_ns)) as f64 * 1e-3,
        ));
        tracing::warn!(
            node = self.name,
            what,
            tick,
            budget_us = budget,
            actual_us = actual,
            cause,
            "deadline miss"
        );
        let line = serde_json::json!({
            "node": self.name, "tick": tick, "what": what,
            "budget_us": budget, "actual_us": actual, "cause": cause,
            "t_ns": monotonic_ns(),
        });
        if let Some(f) = &mut self.log {
            // one write per line: O_APPEND keeps the lines of several processes whole
            let _ = f.write_all(format!("{line}\n").as_bytes());
        }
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

    /// Fault injection (`--inject-delay node=ms@every N`): the work of ticks N, 2N, … takes
    /// longer.
    fn maybe_delay(&self, k: u64) {
        if let Some((d, _)) = self
            .delay
            .filter(|(_, every)| k > 0 && k.is_multiple_of(*every))
        {
            std::thread::sleep(d);
        }
    }

    /// Publish this tick's Health (once per tick: the alive counter advances).
    pub fn publish_health(&mut self, header: &Header) -> Result<(), RuntimeError> {
        self.counters.ticks += 1;
        self.beat();
        self.health
            .send(Health {
                header: Header::new(header.seq, header.sim_time_ns),
                alive_counter: self.counters.ticks,
                deadline_misses: self.counters.deadline_misses,
                invalid_inputs: self.counters.invalid_inputs,
                seq_gaps: self.counters.seq_gaps,
                fallbacks: self.counters.fallbacks,
                state: self.state as u8,
                last_status: self.last_status,
                _pad: [0; 6],
            })
            .map(|_| ())
    }

    /// Fault injection (`--inject-crash node@tick`): exit as a crash would, first run only.
    pub fn maybe_crash(&self, k: u64) {
        if self.crash_tick == Some(k) {
            eprintln!(
                "{}: crashing at tick {k} on purpose (--inject-crash)",
                self.name
            );
            std::process::exit(3);
        }
    }

    /// Tell `ddev run` the final counters (`DONE {json}` on stdout) and systemd STOPPING=1.
    pub fn report(&self, extra: &[(&str, u64)]) {
        self.heartbeat.stop.store(true, Ordering::Relaxed);
        notify_stopping(self.name, self.counters.ticks);
        let r = NodeReport {
            node: self.name.to_string(),
            counters: self.counters,
            extra: extra
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .chain([(
                    "foreign_publisher".to_string(),
                    crate::identity::foreign_samples(),
                )])
                .collect(),
            notes: self.notes.clone(),
        };
        if self.cycles.dropped() > 0 {
            tracing::info!(
                node = self.name,
                dropped = self.cycles.dropped(),
                "cycle trace: the oldest cycles were overwritten (ring of {CYCLES_KEPT})"
            );
        }
        if let Err(e) = std::fs::write(&self.cycles_path, self.cycles.to_csv()) {
            tracing::warn!(node = self.name, error = %e, "cycles not written");
        }
        if let Ok(json) = serde_json::to_string(&r) {
            let mut out = std::io::stdout();
            let _ = writeln!(out, "DONE {json}");
            let _ = out.flush();
        }
    }

    /// Run the stage on `trigger` until `step` says [`Flow::Done`] or a signal arrives. Each
    /// sample is stamped `received` in its trace as it is taken (the stage's work, and any
    /// injected delay, count from there).
    ///
    /// The deadline runs from the last **valid sample**, never from the last wake-up: the
    /// WaitSet only waits (up to the time left), and a notification that brings no valid
    /// sample (a rogue notifier, a rejected sample) leaves the deadline where it was. After a
    /// miss the next one is due a deadline later.
    pub fn run<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        received: Stamp,
        mut step: impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Ended, RuntimeError> {
        let ws_err = |e: &dyn std::fmt::Debug| RuntimeError::Topic {
            topic: trigger.topic(),
            reason: format!("waitset: {e:?}"),
        };
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| ws_err(&e))?;
        let guard = waitset
            .attach_notification(trigger.listener())
            .map_err(|e| ws_err(&e))?;
        let deadline_ns = u64::try_from(self.deadline.as_nanos()).unwrap_or(u64::MAX);
        self.state = NodeState::Running;
        let mut valid_ns = self.last_input_ns;
        let mut due_ns = monotonic_ns().saturating_add(deadline_ns);
        loop {
            let now = monotonic_ns();
            if now >= due_ns {
                self.beat();
                due_ns = now.saturating_add(deadline_ns);
                if self.on_missed(trigger, &mut step)? == Flow::Done {
                    return Ok(Ended::Done);
                }
                continue;
            }
            let mut outcome: Result<Flow, RuntimeError> = Ok(Flow::Continue);
            let run = waitset
                .wait_and_process_once_with_timeout(
                    |id: WaitSetAttachmentId<ipc::Service>| {
                        if !id.has_event_from(&guard) {
                            return CallbackProgression::Continue;
                        }
                        self.beat();
                        outcome = self.on_samples(trigger, received, &mut step);
                        match outcome {
                            Ok(Flow::Continue) => CallbackProgression::Continue,
                            _ => CallbackProgression::Stop,
                        }
                    },
                    Duration::from_nanos(due_ns - now),
                )
                .map_err(|e| ws_err(&e))?;
            if self.last_input_ns != valid_ns {
                valid_ns = self.last_input_ns;
                due_ns = valid_ns.saturating_add(deadline_ns);
            }
            match run {
                WaitSetRunResult::TerminationRequest => break,
                // an EINTR of the WaitSet's epoll is an "Interrupt" whatever caused it; after
                // a SIGSTOP/SIGCONT (a stalled process resuming) no signal asked us to end
                WaitSetRunResult::Interrupt if SignalHandler::termination_requested() => break,
                _ => {}
            }
            if outcome? == Flow::Done {
                self.state = NodeState::Stopping;
                return Ok(Ended::Done);
            }
        }
        self.state = NodeState::Stopping;
        Ok(Ended::Signal)
    }

    fn on_samples<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        received: Stamp,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Flow, RuntimeError> {
        trigger.consume_events()?;
        // latest value wins: a stage that fell behind acts on the newest (gaps are counted)
        let mut newest = None;
        trigger.drain(|v| newest = Some(v))?;
        let Some(v) = newest else {
            return Ok(Flow::Continue);
        };
        let now = monotonic_ns();
        let Some(mut v) = self.admit(trigger.topic(), v) else {
            return step(self, Input::Missed);
        };
        v.header_mut().trace.stamp(received, now);
        self.last_input_ns = now;
        let seq = v.header().seq;
        self.maybe_crash(seq);
        self.maybe_delay(seq);
        let flow = step(self, Input::Sample(v))?;
        let end = monotonic_ns();
        self.record_cycle(seq, now, end);
        // this stage's own work against its budget: the late hop names itself
        let actual_us = (end - now) as f64 * 1e-3;
        if let Some(budget) = self
            .work_budget_us
            .filter(|b| actual_us > *b && !self.lockstep)
        {
            let what = format!("hop {}", self.name);
            self.deadline_miss(&what, seq, Some((budget, actual_us)), "over budget");
        }
        Ok(flow)
    }

    fn on_missed<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Flow, RuntimeError> {
        if self.lockstep {
            return Err(RuntimeError::Topic {
                topic: trigger.topic(),
                reason: format!(
                    "no input for {:?} (lockstep: has a node died?)",
                    self.deadline
                ),
            });
        }
        let Some(last) = self.last_seq else {
            return Ok(Flow::Continue); // not started yet: nothing is late
        };
        let tick = last + 1;
        self.deadline_miss(
            &format!("input {}", trigger.topic()),
            tick,
            None,
            "input late",
        );
        step(self, Input::Missed)
    }
}
