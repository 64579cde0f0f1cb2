//! `ddev run`'s own iceoryx2 node: subscribes to the control topics and records every tick
//! as `ddev sim` does (the same CSV and summary). In lockstep it acknowledges each tick and
//! the plant waits for that, so nothing is lost; in real time it never holds the loop up, and
//! a tick with a message missing is counted, not recorded. Every message of every topic
//! also goes to the run's MCAP file (the tick's own here, the rest through [`super::taps`]).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, Sub};
use ddev_stack::RunSpec;
use ddev_types::{
    CHASSIS_DEMAND, ChassisDemand, ESTIMATED_STATE, Header, Health, Message, NodeState,
    PLANT_CHECKPOINT, PlantCheckpoint, RECORDED, STEERING_CMD, Stamp, SteeringCmd, Topic,
    VEHICLE_STATE, VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd, health_topic,
};

use crate::csv_out::CsvOut;
use crate::csv_schema::{self, Source};
use crate::derived::{self, TRACKING, TRACKING_TYPE};
use crate::record_sink::{Finished, RecordSink};
use crate::taps::{self, Tap};
use crate::tick_row::{TickMessages, sim_row};

pub struct Recorder {
    _node: ddev_runtime::IoxNode,
    state: Sub<VehicleState>,
    /// The estimator's state (`state_source = "estimator"`).
    estimate: Option<Sub<VehicleState>>,
    steering: Sub<SteeringCmd>,
    demand: Sub<ChassisDemand>,
    torque: Sub<WheelTorqueCmd>,
    checkpoint: Sub<PlantCheckpoint>,
    bridge_health: Sub<Health>,
    bridge_health_topic: Topic<Health>,
    /// Every other topic, drained into the MCAP file.
    taps: Vec<Box<dyn Tap>>,
    ack: Pub<Header>,
}

/// The plant's latest checkpoint, as the recorder saw it (for restarting a killed plant).
pub type LastCheckpoint = Arc<std::sync::Mutex<Option<PlantCheckpoint>>>;

/// What the recorder saw.
pub struct Recording {
    pub summary: ddev_sim::Summary,
    pub rows: u64,
    pub incomplete: u64,
    /// The bridge's safe-state episodes: (first tick, ticks), from its Health.
    pub safe_state: Vec<(u64, u64)>,
    /// SIGINT/SIGTERM ended the run early.
    pub interrupted: bool,
    /// Rows the CSV did not take (full disk, …), and the first error with the path.
    pub csv_failed: u64,
    pub csv_error: Option<String>,
    /// The MCAP file (still open: `ddev run` adds the deadline misses and the configs) and
    /// what the live view did.
    pub outputs: Finished,
}

/// What the recorder needs besides its ports: the run, the set-up to summarise with, where
/// the CSV goes, the stop flag and the checkpoint it keeps for a restarted plant.
pub struct RecordJob {
    pub spec: RunSpec,
    pub setup: ddev_sim::SimSetup,
    pub csv_path: PathBuf,
    /// None: `--no-mcap`.
    pub mcap_path: Option<PathBuf>,
    /// `--foxglove`: the live view's listening socket.
    pub live: Option<crate::live::LiveListener>,
    /// What the MCAP file begins with (a crash leaves them in it): the run's files by role,
    /// and its identity.
    pub attachments: Vec<(String, Vec<u8>)>,
    pub identity: Vec<(&'static str, String)>,
    pub stop: Arc<AtomicBool>,
    pub last_checkpoint: LastCheckpoint,
}

/// The bridge's safe-state episodes, from its Health each tick: a tick without the bridge's
/// Health (it was late) continues an episode.
fn note_safe_state(episodes: &mut Vec<(u64, u64)>, k: u64, health: Option<&Health>) {
    let open = episodes.last().is_some_and(|(from, n)| from + n == k);
    match (health.map(|h| h.state == NodeState::SafeState as u8), open) {
        (Some(true), false) => episodes.push((k, 1)),
        (Some(true) | None, true) => {
            if let Some((_, n)) = episodes.last_mut() {
                *n += 1;
            }
        }
        _ => {}
    }
}

/// The run's CSV (its header written) and, with a recording or a live view, the sink that
/// feeds them. Both are observers: a file that cannot be written is named once and counted,
/// and the recording (and the control loop) go on; every row is flushed as it is written.
fn outputs(job: &RecordJob) -> anyhow::Result<(CsvOut, Option<RecordSink>)> {
    let mut csv_out = CsvOut::create(&job.csv_path);
    let live = job
        .live
        .as_ref()
        .map(|l| derived::live_server(l, &job.spec))
        .transpose()?;
    let mcap = (job.mcap_path.is_some() || live.is_some()).then(|| {
        RecordSink::spawn(
            job.mcap_path.as_deref(),
            live,
            job.attachments.clone(),
            job.identity.clone(),
        )
    });
    csv_out.write(csv_schema::header());
    Ok((csv_out, mcap))
}

impl Recorder {
    /// The recorder's subscriptions; with `taps`, one on every other topic too (MCAP, live).
    pub fn open(spec: &RunSpec, taps: bool) -> anyhow::Result<Self> {
        let estimating = spec.estimating();
        let node = spec.node("recorder")?;
        const N: usize = 64;
        let bridge_health = health_topic("can-bridge").context("topic")?;
        let taken = [
            VEHICLE_STATE.name,
            ESTIMATED_STATE.name,
            STEERING_CMD.name,
            CHASSIS_DEMAND.name,
            WHEEL_TORQUE_CMD.name,
            PLANT_CHECKPOINT.name,
            bridge_health.name,
        ];
        Ok(Self {
            taps: match taps {
                true => taps::open(&node, &taken, spec.sensors_over_bus())?,
                false => Vec::new(),
            },
            state: Sub::open_buffered(&node, &VEHICLE_STATE, N)?,
            estimate: match estimating {
                true => Some(Sub::open_buffered(&node, &ESTIMATED_STATE, N)?),
                false => None,
            },
            steering: Sub::open_buffered(&node, &STEERING_CMD, N)?,
            demand: Sub::open_buffered(&node, &CHASSIS_DEMAND, N)?,
            torque: Sub::open_buffered(&node, &WHEEL_TORQUE_CMD, N)?,
            checkpoint: Sub::open_buffered(&node, &PLANT_CHECKPOINT, N)?,
            bridge_health: Sub::open_buffered(&node, &bridge_health, N)?,
            bridge_health_topic: bridge_health,
            ack: Pub::open(&node, &RECORDED)?,
            _node: node,
        })
    }

    /// The sample of tick `k` on `sub`: in lockstep it must come; in real time it has until
    /// three periods after the state was published (so the recorder never falls behind).
    fn take<T: Message>(
        sub: &Sub<T>,
        k: u64,
        spec: &RunSpec,
        published_ns: u64,
    ) -> anyhow::Result<Option<T>> {
        if spec.lockstep() {
            return Ok(Some(sub.take_seq(k, LOCKSTEP_TIMEOUT)?.with_context(
                || {
                    format!(
                        "{}: tick {k} not there within {LOCKSTEP_TIMEOUT:?}",
                        sub.topic()
                    )
                },
            )?));
        }
        let until = published_ns + 3 * u64::from(spec.period_ms) * 1_000_000;
        let left = Duration::from_nanos(until.saturating_sub(monotonic_ns()));
        Ok(sub.take_seq(k, left)?)
    }

    /// The plant's state of tick `k` (the plant is the clock: it comes every tick until the
    /// run ends); None when it was lost, the run is stopping, or a signal came
    /// (`interrupted`).
    fn wait_state(
        &self,
        k: u64,
        spec: &RunSpec,
        stop: &AtomicBool,
        interrupted: &mut bool,
    ) -> anyhow::Result<Option<VehicleState>> {
        let waiting = Instant::now();
        loop {
            match self.state.take_seq(k, Duration::from_millis(100))? {
                Some(s) => return Ok(Some(s)),
                None if self.state.has_ahead() => return Ok(None), // tick k's state was lost
                None if stop.load(Ordering::Relaxed) => return Ok(None),
                None if ddev_runtime::signals::termination_requested() => {
                    *interrupted = true;
                    return Ok(None);
                }
                None => anyhow::ensure!(
                    !spec.lockstep() || waiting.elapsed() < LOCKSTEP_TIMEOUT,
                    "no state for tick {k} within {LOCKSTEP_TIMEOUT:?}"
                ),
            }
        }
    }

    /// Tick `k`'s other messages, each with its own time limit.
    fn messages(&self, k: u64, spec: &RunSpec, s: &VehicleState) -> anyhow::Result<TickMessages> {
        let published = s.header.trace.get(Stamp::StatePublished).unwrap_or(0);
        Ok(TickMessages {
            steering: Self::take(&self.steering, k, spec, published)?,
            demand: Self::take(&self.demand, k, spec, published)?,
            torque: Self::take(&self.torque, k, spec, published)?,
            health: Self::take(&self.bridge_health, k, spec, published)?,
            estimate: match &self.estimate {
                Some(sub) => Self::take(sub, k, spec, published)?,
                None => None,
            },
        })
    }

    pub fn record(&self, job: &RecordJob) -> anyhow::Result<Recording> {
        let (spec, setup) = (&job.spec, &job.setup);
        let path = setup.scenario.build_path();
        let gates = setup.scenario.path.gates();
        let mut truth = ddev_sim::TruePathError::new(path.clone());
        let mut summary = ddev_sim::SummaryBuilder::new(setup.control_period_s);
        let (mut csv_out, mut mcap) = outputs(job)?;
        if spec.lockstep() {
            self.ack.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?;
        }
        let (mut rows, mut incomplete, mut interrupted) = (0, 0, false);
        let mut safe_state: Vec<(u64, u64)> = Vec::new();
        for k in 0..spec.tick_limit() {
            if ddev_runtime::signals::termination_requested() {
                interrupted = true; // SIGINT/SIGTERM: iceoryx2's handler saw it
                break;
            }
            let Some(s) = self.wait_state(k, spec, &job.stop, &mut interrupted)? else {
                if job.stop.load(Ordering::Relaxed) || interrupted {
                    break;
                }
                incomplete += 1;
                continue;
            };
            self.keep_checkpoints(&mut mcap, job)?;
            let m = self.messages(k, spec, &s)?;
            if let Some(out) = &mut mcap {
                self.to_mcap(out, &s, &m)?;
            }
            let complete = m.steering.is_some()
                && m.demand.is_some()
                && m.torque.is_some()
                && (self.estimate.is_none() || m.estimate.is_some());
            let row = sim_row(k, &s, &m, setup, &path, &mut truth);
            if let Some(out) = &mut mcap {
                let tracking = derived::tracking(&row, gates.as_ref().map(|g| &g[..]));
                out.write_named(TRACKING, TRACKING_TYPE, k, s.header.sim_time_ns, tracking);
            }
            note_safe_state(&mut safe_state, k, m.health.as_ref());
            csv_out.write(self.csv_record(k, &row, &m));
            if !complete {
                incomplete += 1;
                continue;
            }
            summary.add(&row);
            rows += 1;
            if spec.lockstep() {
                self.ack.send(Header::new(k, s.header.sim_time_ns))?;
            }
        }
        if let Some(out) = &mut mcap {
            self.drain_to_end(out, job, interrupted)?;
        }
        Ok(Recording {
            outputs: match mcap {
                Some(sink) => sink.finish(),
                None => Finished {
                    mcap: None,
                    live: None,
                    folder: None,
                },
            },
            summary: summary.finish(),
            rows,
            incomplete,
            safe_state,
            interrupted,
            csv_failed: csv_out.errors.failed,
            csv_error: csv_out.errors.error,
        })
    }

    /// Every checkpoint into the recording; the newest kept for a restarted plant.
    fn keep_checkpoints(
        &self,
        mcap: &mut Option<RecordSink>,
        job: &RecordJob,
    ) -> anyhow::Result<()> {
        let mut checkpoint = None;
        self.checkpoint.drain(|c| {
            if let Some(out) = mcap {
                out.write(&PLANT_CHECKPOINT, c);
            }
            checkpoint = Some(c);
        })?;
        if let Some(c) = checkpoint
            && let Ok(mut last) = job.last_checkpoint.lock()
        {
            *last = Some(c);
        }
        Ok(())
    }

    /// The last tick's frames, health and checkpoint, which come while the nodes stop.
    fn drain_to_end(
        &self,
        out: &mut RecordSink,
        job: &RecordJob,
        interrupted: bool,
    ) -> anyhow::Result<()> {
        loop {
            let stopped = job.stop.load(Ordering::Relaxed);
            taps::drain(&self.taps, out)?;
            self.checkpoint.drain(|c| out.write(&PLANT_CHECKPOINT, c))?;
            if stopped || interrupted || ddev_runtime::signals::termination_requested() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Tick `k`'s messages into the MCAP file, then whatever the taps hold.
    fn to_mcap(
        &self,
        out: &mut RecordSink,
        s: &VehicleState,
        m: &TickMessages,
    ) -> anyhow::Result<()> {
        out.write(&VEHICLE_STATE, *s);
        if let Some(e) = &m.estimate {
            out.write(&ESTIMATED_STATE, *e);
        }
        if let Some(c) = &m.steering {
            out.write(&STEERING_CMD, *c);
        }
        if let Some(d) = &m.demand {
            out.write(&CHASSIS_DEMAND, *d);
        }
        if let Some(t) = &m.torque {
            out.write(&WHEEL_TORQUE_CMD, *t);
        }
        if let Some(h) = &m.health {
            derived::write_bridge_health(out, &self.bridge_health_topic, *h);
        }
        taps::drain(&self.taps, out)?;
        Ok(())
    }

    /// The row's CSV record; in an outage (realtime) the messages that did not come leave
    /// their cells blank.
    fn csv_record(&self, k: u64, row: &ddev_sim::SimRow, m: &TickMessages) -> Vec<String> {
        let mut record = csv_schema::record(row);
        // (a message that did not come is its default, of tick 0)
        let (c, d, t) = (
            m.steering.unwrap_or_default(),
            m.demand.unwrap_or_default(),
            m.torque.unwrap_or_default(),
        );
        for (missing, source) in [
            (c.header.seq != k, Source::Ampc),
            (d.header.seq != k, Source::Dyc),
            (t.header.seq != k, Source::Allocator),
            (
                self.estimate.is_some() && m.estimate.is_none(),
                Source::Estimator,
            ),
            (m.health.is_none(), Source::Bridge),
        ] {
            if missing {
                csv_schema::blank(&mut record, source);
            }
        }
        record
    }
}
