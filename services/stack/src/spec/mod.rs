//! What a run is made of: the deploy topology (`configs/deploy/*.toml`: clock, CAN backend,
//! latency budgets, supervision, the nodes) and the run spec `ddev run` hands every node.

mod checks;
mod injection;
mod recording;
mod topology;

use std::path::PathBuf;

use ddev_config::{FieldError, Validate};
use ddev_types::NodeId;
use ddev_vehicle::StateSource;
use serde::{Deserialize, Serialize};

pub use checks::{MAX_PREFIX_LEN, MAX_TICKS, PERIOD_MS, check_period_ms, check_prefix};
use ddev_runtime::RuntimeError;
pub use injection::{Crash, Delay};
pub use recording::Recording;
pub use topology::{
    Budgets, CanBackend, CanSpec, Clock, MAX_RESTARTS, MAX_SUPERVISION_MS, Restart, Supervision,
    Topology,
};

impl ddev_runtime::StageSpec for RunSpec {
    fn frame(&self, node: NodeId) -> ddev_runtime::Frame {
        ddev_runtime::Frame {
            prefix: self.prefix.clone(),
            iceoryx2_root: self.iceoryx2_root.clone(),
            events: self.topology.events,
            clock: self.topology.clock,
            period_ms: self.period_ms,
            input_deadline: self.input_deadline(),
            deadline_log: self.deadline_log.clone(),
            cycles_dir: self.cycles_dir.clone(),
            rt: self.topology.rt.get(&node).cloned(),
            cpu_latency_us: self.topology.cpu_latency_us,
            work_budget_us: self.topology.budgets.work_us(node),
            crash_tick: self.crash_tick(node),
            delay: self.delay_of(node),
        }
    }
}

impl Validate for RunSpec {
    fn validate(&self) -> Result<(), FieldError> {
        check_prefix("prefix", &self.prefix)?;
        if let Some(t) = self.ticks
            && !(1..=MAX_TICKS).contains(&t)
        {
            return Err(FieldError::new(
                "ticks",
                t,
                format!("allowed: 1..={MAX_TICKS}, or no `ticks` to run until stopped"),
            ));
        }
        check_period_ms("period_ms", self.period_ms)?;
        self.topology.validate().map_err(|e| e.within("topology"))?;
        self.topology
            .check_period(self.period_ms)
            .map_err(|e| e.within("topology"))?;
        if let Some(root) = &self.iceoryx2_root
            && (!root.is_absolute() || root.as_os_str().len() > 200)
        {
            return Err(FieldError::new(
                "iceoryx2_root",
                root.display(),
                "allowed: an absolute path of at most 200 bytes",
            ));
        }
        if let Some(r) = &self.recording {
            r.validate().map_err(|e| e.within("recording"))?;
        }
        if let Some(d) = &self.delay {
            d.check().map_err(|e| FieldError::new("delay", d.node, e))?;
        }
        if let Some((from, to)) = self.ampc_garbage_ticks
            && from >= to
        {
            return Err(FieldError::new(
                "ampc_garbage_ticks",
                format!("[{from}, {to}]"),
                "allowed: [from, to] with from < to",
            ));
        }
        Ok(())
    }
}

/// What `ddev run` hands every node: the run's prefix, tick count, topology and the files
/// to load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub prefix: String,
    /// The run's length in ticks; absent: run until stopped (systemd's default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ticks: Option<u64>,
    pub period_ms: u32,
    pub topology: Topology,
    pub vehicle: Option<PathBuf>,
    pub scenario: PathBuf,
    pub mpc: PathBuf,
    pub dyc: PathBuf,
    pub allocator: PathBuf,
    pub bridge: PathBuf,
    /// configs/controllers/estimator.toml (needed with `state_source = "estimator"`).
    #[serde(default)]
    pub estimator: Option<PathBuf>,
    pub dyc_enabled: bool,
    /// Where the plant writes its state trace.
    pub plant_csv: PathBuf,
    /// Where the CAN bridge logs every frame it sends (candump -L format).
    pub can_log: PathBuf,
    /// The run's deadline-miss log (JSON lines, appended by every node).
    pub deadline_log: PathBuf,
    /// Where the bridge writes the per-hop latency statistics at the end.
    pub latency_json: PathBuf,
    /// Where every node writes its cycles (`<node>.csv`: seq, start, end) at the end.
    pub cycles_dir: PathBuf,
    /// Whether `ddev run` records the control topics (one more subscriber on each).
    pub recorder: bool,
    /// Whose samples a consumer takes: `supervisor` (`ddev run`), `systemd` (the units), or
    /// `any` (a test rig); see [`crate::identity`].
    pub publisher_check: ddev_runtime::identity::PublisherCheck,
    /// The folder of the run's iceoryx2 files (nodes, services, segments, event sockets), which
    /// only the stack's user may enter (`ports::root`): `ddev run` makes one per run, the units
    /// use /run/ddev/iceoryx2; absent: the user's folder, /dev/shm/ddev-<uid>.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iceoryx2_root: Option<PathBuf>,
    pub crash: Option<Crash>,
    pub delay: Option<Delay>,
    /// Fault injection: every n-th AMPC QP ends at its iteration limit (0 = off).
    #[serde(default)]
    pub solver_fault_every: u64,
    /// Where `ddev run` leaves the plant's last checkpoint before restarting a killed plant
    /// (realtime); the restarted plant continues from it.
    #[serde(default)]
    pub plant_checkpoint: Option<PathBuf>,
    /// Fault injection (`--fault garbage:ampc@T..T2`): the AMPC publishes garbage (NaN, Inf,
    /// huge values, an unknown status, a repeated seq) on the ticks in [from, to).
    #[serde(default)]
    pub ampc_garbage_ticks: Option<(u64, u64)>,
    /// What the systemd recorder (`ddev record`) writes where; absent: it cannot start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<Recording>,
}

impl RunSpec {
    /// The vehicle of the run (the paper's when the spec names none).
    pub fn vehicle_params(&self) -> Result<ddev_vehicle::VehicleParams, RuntimeError> {
        use ddev_config::Load;
        Ok(match &self.vehicle {
            Some(p) => ddev_vehicle::VehicleParams::load(p)?,
            None => ddev_vehicle::VehicleParams::paper()?,
        })
    }

    /// Read and validate the spec a node was started with (`--spec FILE`): every value is
    /// checked before anything is sized or started by it.
    pub fn from_args() -> Result<Self, RuntimeError> {
        let err = |reason: String| RuntimeError::Node {
            name: "spec".into(),
            reason,
        };
        let args: Vec<String> = std::env::args().collect();
        let path = args
            .iter()
            .position(|a| a == "--spec")
            .and_then(|i| args.get(i + 1))
            .ok_or_else(|| err("usage: --spec FILE".into()))?;
        Self::load(std::path::Path::new(path))
    }

    /// Read and validate the spec at `path`, then take it as this process's: the publishers
    /// it trusts (a node's supervisor is its parent) and iceoryx2's root folder.
    pub fn load(path: &std::path::Path) -> Result<Self, RuntimeError> {
        let spec: Self = ddev_config::load_toml(path)?;
        // SAFETY: getppid(2) has no preconditions.
        spec.trust_publishers(unsafe { libc::getppid() });
        if let Some(root) = &spec.iceoryx2_root {
            ddev_runtime::ports::set_root_path(root);
        }
        Ok(spec)
    }

    /// Make this process's consumers take samples only from the publishers this spec trusts,
    /// `supervisor` being the PID of the run's supervisor.
    pub fn trust_publishers(&self, supervisor: i32) {
        ddev_runtime::identity::set_policy(ddev_runtime::identity::Policy {
            check: self.publisher_check,
            supervisor,
        });
    }

    /// One past the last tick: the tick count, or no end (run until stopped).
    pub fn tick_limit(&self) -> u64 {
        self.ticks.unwrap_or(u64::MAX)
    }

    /// Subscribers a publisher of `topic` waits for (lockstep): its readers in this topology
    /// (the topic table) plus the recorder, if it records the topic.
    pub fn subscribers_of(&self, topic: &ddev_types::TopicInfo) -> usize {
        let readers = topic.readers(self.estimating());
        let listed = readers
            .iter()
            .filter(|r| self.topology.nodes.contains(r))
            .count();
        listed + usize::from(self.recorder && topic.recorded)
    }

    pub fn period_s(&self) -> f64 {
        f64::from(self.period_ms) / 1000.0
    }

    /// After the stage has done tick `seq`: done at the run's last tick.
    pub fn flow_after(&self, seq: u64) -> ddev_runtime::Flow {
        if self.ticks.is_some_and(|t| seq + 1 >= t) {
            ddev_runtime::Flow::Done
        } else {
            ddev_runtime::Flow::Continue
        }
    }

    pub fn lockstep(&self) -> bool {
        self.topology.clock == Clock::Lockstep
    }

    /// Whether the sensors' frames cross the bus (on estimated state, `[can] sensors = "bus"`):
    /// the bridge's gateway then publishes the IMU, wheel-speed and steering topics.
    pub fn sensors_over_bus(&self) -> bool {
        self.topology.sensors_over_bus()
    }

    /// A sensor topic with its producer under this spec (the plant, or on the vehicle's
    /// lines the bridge's gateway and, for the GNSS fix, the GNSS ingest).
    pub fn sensor_topic<T>(&self, t: &ddev_types::Topic<T>) -> ddev_types::Topic<T> {
        t.as_published(self.sensors_over_bus())
    }

    /// Whether the controllers run on the estimator's state.
    pub fn estimating(&self) -> bool {
        self.topology.state_source == StateSource::Estimator
    }

    /// The topic the controllers read their state from.
    pub fn state_topic(&self) -> ddev_types::Topic<ddev_types::VehicleState> {
        if self.estimating() {
            ddev_types::ESTIMATED_STATE
        } else {
            ddev_types::VEHICLE_STATE
        }
    }

    /// This run's iceoryx2 node `name` (its prefix, its event kind, its folder).
    pub fn node(&self, name: &str) -> Result<ddev_runtime::IoxNode, RuntimeError> {
        ddev_runtime::frame::run_node(
            name,
            &self.prefix,
            self.topology.events,
            self.iceoryx2_root.as_deref(),
        )
    }

    /// This process's nodes of the run are gone: release what iceoryx2 keeps of the prefix
    /// when no other node uses it.
    pub fn release(&self) {
        ddev_runtime::frame::release_run(&self.prefix, self.iceoryx2_root.as_deref());
    }

    /// How long a stage waits for its input before that is a deadline miss: the period plus
    /// the jitter allowance in realtime; in lockstep, [`ddev_runtime::LOCKSTEP_TIMEOUT`] (then
    /// the run has failed).
    pub fn input_deadline(&self) -> std::time::Duration {
        match self.topology.clock {
            Clock::Lockstep => ddev_runtime::LOCKSTEP_TIMEOUT,
            Clock::Realtime => std::time::Duration::from_secs_f64(
                self.period_s() + self.topology.deadline_tolerance_ms * 1e-3,
            ),
        }
    }

    /// The delay to inject into `node`'s work: (how long, every N-th tick).
    pub fn delay_of(&self, node: NodeId) -> Option<(std::time::Duration, u64)> {
        self.delay
            .as_ref()
            .filter(|d| d.node == node)
            .map(|d| (std::time::Duration::from_secs_f64(d.ms * 1e-3), d.every))
    }

    /// Whether this process is a restart (`ddev run` sets `DDEV_INCARNATION`).
    pub fn restarted() -> bool {
        std::env::var("DDEV_INCARNATION").is_ok_and(|v| v != "0")
    }

    /// The tick at which `node` is to crash on purpose, if any (first incarnation only).
    pub fn crash_tick(&self, node: NodeId) -> Option<u64> {
        let first = !Self::restarted();
        self.crash
            .as_ref()
            .filter(|c| c.node == node && first)
            .map(|c| c.tick)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The spec the systemd units read parses, its topology validates, and every config it
    /// names is a file the install script puts under /etc/ddev (from configs/).
    #[test]
    fn the_systemd_run_spec_is_valid_and_names_installed_files() {
        use ddev_config::Validate;
        let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let text = std::fs::read_to_string(root.join("configs/systemd/run.toml")).unwrap();
        let spec: RunSpec = toml::from_str(&text).unwrap();
        spec.validate().unwrap();
        assert_eq!(spec.ticks, None, "under systemd a node runs until stopped");
        assert_eq!(
            spec.publisher_check,
            ddev_runtime::identity::PublisherCheck::Systemd
        );
        assert_eq!(spec.topology.clock, Clock::Realtime);
        assert_eq!(spec.topology.can.backend, CanBackend::Socketcan);
        let estimator = spec.estimator.clone().unwrap();
        assert!(
            spec.estimating(),
            "on the vehicle the controllers run on the estimate"
        );
        for p in [
            &spec.scenario,
            &spec.mpc,
            &spec.dyc,
            &spec.allocator,
            &spec.bridge,
            &estimator,
        ] {
            let rel = p.strip_prefix("/etc/ddev").unwrap();
            assert!(root.join("configs").join(rel).is_file(), "{}", p.display());
        }
    }

    fn systemd_spec() -> RunSpec {
        let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let text = std::fs::read_to_string(root.join("configs/systemd/run.toml")).unwrap();
        toml::from_str(&text).unwrap()
    }

    /// Every value a node sizes or sleeps by has a range, checked when the spec is read.
    #[test]
    fn each_stage_has_its_own_work_budget_and_the_clock_none() {
        let b = systemd_spec().topology.budgets;
        assert_eq!(b.work_us(NodeId::Ampc), Some(b.ampc_us));
        assert_eq!(b.work_us(NodeId::CanBridge), Some(b.bridge_us));
        assert_eq!(b.work_us(NodeId::Plant), None);
        assert_eq!(b.work_us(NodeId::Estimator), None);
    }

    #[test]
    fn out_of_range_spec_values_are_refused_naming_the_field() {
        use ddev_config::Validate;
        type Spoil = (&'static str, fn(&mut RunSpec));
        let cases: [Spoil; 14] = [
            ("ticks", |s| s.ticks = Some(i64::MAX as u64)),
            ("topology.idle_poll", |s| {
                s.topology.clock = ddev_runtime::Clock::Lockstep;
                s.topology.idle_poll = true;
            }),
            // a node of normal scheduling beside the spinners
            ("topology.idle_poll", |s| {
                s.topology.idle_poll = true;
                s.topology.rt.clear();
            }),
            ("topology.cpu_latency_us", |s| {
                s.topology.cpu_latency_us = Some(u32::MAX)
            }),
            ("ticks", |s| s.ticks = Some(0)),
            ("topology.deadline_tolerance_ms", |s| {
                s.topology.deadline_tolerance_ms = -50.0
            }),
            ("topology.deadline_tolerance_ms", |s| {
                s.topology.deadline_tolerance_ms = 1e300
            }),
            ("topology.supervision.restart_delay_ms", |s| {
                s.topology.supervision.restart_delay_ms = 100_000_000_000
            }),
            ("topology.supervision.stop_timeout_ms", |s| {
                s.topology.supervision.stop_timeout_ms = u64::MAX
            }),
            ("period_ms", |s| s.period_ms = 0),
            ("prefix", |s| s.prefix = "a/b".into()),
            ("prefix", |s| s.prefix = String::new()),
            ("prefix", |s| s.prefix = "x".repeat(300)),
            ("delay", |s| {
                s.delay = Some(Delay {
                    node: NodeId::Ampc,
                    ms: f64::INFINITY,
                    every: 1,
                })
            }),
        ];
        for (field, spoil) in cases {
            let mut s = systemd_spec();
            spoil(&mut s);
            let e = s.validate().expect_err(field);
            assert_eq!(e.field, field, "{e}");
            assert!(e.allowed.starts_with("allowed:"), "{e}");
        }
        let mut s = systemd_spec();
        s.ticks = Some(MAX_TICKS);
        s.validate().unwrap();
        // idle_poll with every node at a SCHED_FIFO priority
        for n in s.topology.nodes.clone() {
            s.topology.rt.entry(n).or_default().priority = 10;
        }
        s.topology.idle_poll = true;
        s.validate().unwrap();
    }

    #[test]
    fn fault_injections_parse_and_bad_ones_say_why() {
        let d: Delay = "ampc=15ms@every 100".parse().unwrap();
        assert_eq!((d.node, d.ms, d.every), (NodeId::Ampc, 15.0, 100));
        let d: Delay = "dyc=2.5".parse().unwrap();
        assert_eq!((d.ms, d.every), (2.5, 1));
        for bad in ["ampc", "nobody=3", "ampc=-1", "ampc=3@every 0", "ampc=x"] {
            assert!(bad.parse::<Delay>().is_err(), "{bad}");
        }
        let c: Crash = "allocator@42".parse().unwrap();
        assert_eq!((c.node, c.tick), (NodeId::Allocator, 42));
        assert!("allocator@x".parse::<Crash>().is_err());
    }
}
