//! The deploy topology, `configs/deploy/*.toml`: clock, CAN backend, latency budgets,
//! supervision, the nodes, RT settings and the state source, checked on load.

use ddev_config::{FieldError, Validate, check_positive};
use ddev_types::{NodeId, TOPICS};
use ddev_vehicle::StateSource;
use serde::{Deserialize, Serialize};

pub use ddev_runtime::Clock;

/// Where the bridge's frames go and the emulated ECUs read them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CanBackend {
    /// The virtual CAN bus over iceoryx2 (`ddev/can/vehicle`).
    Virtual,
    /// A Linux CAN interface (`can0` on the vehicle, `vcan0` on a bench).
    Socketcan,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanSpec {
    pub backend: CanBackend,
    /// SocketCAN interface; also the interface name in the candump log.
    pub interface: String,
    /// Log every frame the bridge sends in candump -L format (can-utils, python-can).
    pub log: bool,
    /// On estimated state, how the sensors reach the estimator: `bus` (the plant's sensor
    /// ECUs send their frames, the bridge's gateway publishes the sensor topics) or `direct`
    /// (the plant publishes the sensor topics itself).
    #[serde(default)]
    pub sensors: ddev_vehicle::SensorLink,
}

/// Per-hop latency budgets (µs) the bridge checks in realtime mode; a cycle over budget is a
/// deadline miss named after the hop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budgets {
    /// Each hop between processes (publish → the next stage has it).
    pub transport_us: f64,
    pub ampc_us: f64,
    pub dyc_us: f64,
    pub allocator_us: f64,
    pub bridge_us: f64,
    /// State published → CAN frames sent.
    pub end_to_end_us: f64,
}

impl Budgets {
    /// The budget of a stage's own work, µs (the plant's is its period, checked by its clock;
    /// the estimator has none).
    pub fn work_us(&self, node: NodeId) -> Option<f64> {
        match node {
            NodeId::Ampc => Some(self.ampc_us),
            NodeId::Dyc => Some(self.dyc_us),
            NodeId::Allocator => Some(self.allocator_us),
            NodeId::CanBridge => Some(self.bridge_us),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    Never,
    OnFailure,
}

/// How `ddev run` supervises the nodes (as systemd would with `Restart=`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Supervision {
    /// Realtime only: a lockstep run cannot continue without the crashed node's tick.
    pub restart: Restart,
    pub max_restarts: u32,
    /// Wait this long before a restart (systemd's `RestartSec=`).
    pub restart_delay_ms: u64,
    /// SIGTERM, then SIGKILL after this long.
    pub stop_timeout_ms: u64,
}

/// A deploy topology, `configs/deploy/<name>.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Topology {
    pub clock: Clock,
    /// Realtime: a node's input deadline is the control period plus this jitter allowance.
    pub deadline_tolerance_ms: f64,
    pub can: CanSpec,
    pub budgets: Budgets,
    pub supervision: Supervision,
    /// The processes, started in this order (the clock source, the plant, last).
    pub nodes: Vec<NodeId>,
    /// Real-time settings per node (`[rt.ampc]` …); a node without an entry runs normally.
    #[serde(default)]
    pub rt: std::collections::BTreeMap<NodeId, ddev_runtime::rt::RtSettings>,
    /// Where the controllers' state comes from: `plant` (ground truth) or `estimator` (the
    /// estimator node on the plant's simulated sensors; it must be listed in `nodes`).
    #[serde(default)]
    pub state_source: StateSource,
    /// How listeners are woken in every service of the run: `socket` (iceoryx2's default)
    /// or `semaphore` (a futex wake; `ddev bench latency` measures both).
    #[serde(default)]
    pub events: ddev_runtime::EventKind,
    /// Realtime: hold a CPU wake-up latency request of this many µs for the run (0: stay
    /// out of deep idle states; `/dev/cpu_dma_latency`, a warning where not permitted).
    #[serde(default)]
    pub cpu_latency_us: Option<u32>,
    /// Realtime: keep every CPU out of its idle halt for the run ([`ddev_runtime::rt::IdlePoll`], a
    /// SCHED_IDLE spinner per CPU in `ddev run`, what `idle=poll` does), for a VM without a
    /// cpuidle driver, where `cpu_latency_us` has nothing to act on. Every node must then run
    /// at a SCHED_FIFO priority (`[rt.<node>] priority`): a node of normal scheduling loses
    /// its CPU to a spinner for a scheduler slice, milliseconds. Costs the CPUs' idle time.
    #[serde(default)]
    pub idle_poll: bool,
    /// Processes outside this run that publish its topics (`ddev replay` plays them from a
    /// recording): present for the wiring checks, never started or waited for.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<NodeId>,
    /// The GNSS receiver's serial line (`[gnss]`), read by the `gnss` node with `[can]
    /// sensors = "bus"` on estimated state.
    #[serde(default)]
    pub gnss: ddev_gnss::GnssConfig,
}

impl Validate for Supervision {
    fn validate(&self) -> Result<(), FieldError> {
        if self.max_restarts > MAX_RESTARTS {
            return Err(FieldError::new(
                "supervision.max_restarts",
                self.max_restarts,
                format!("allowed: 0..={MAX_RESTARTS}"),
            ));
        }
        if self.restart_delay_ms > MAX_SUPERVISION_MS {
            return Err(FieldError::new(
                "supervision.restart_delay_ms",
                self.restart_delay_ms,
                format!("allowed: 0..={MAX_SUPERVISION_MS} (ms)"),
            ));
        }
        if !(1..=MAX_SUPERVISION_MS).contains(&self.stop_timeout_ms) {
            return Err(FieldError::new(
                "supervision.stop_timeout_ms",
                self.stop_timeout_ms,
                format!("allowed: 1..={MAX_SUPERVISION_MS} (ms)"),
            ));
        }
        Ok(())
    }
}

/// The longest a supervision wait may be (a restart delay, a stop timeout), ms: the
/// supervisor stays responsive to signals, and a node restarts within a minute.
pub const MAX_SUPERVISION_MS: u64 = 60_000;
/// The most restarts per node a topology may allow.
pub const MAX_RESTARTS: u32 = 1000;

impl Validate for Topology {
    fn validate(&self) -> Result<(), FieldError> {
        self.supervision.validate()?;
        self.check_limits()?;
        self.check_node_names()?;
        self.check_wiring()
    }
}

impl Topology {
    /// `idle_poll`: realtime only, and every node at a SCHED_FIFO priority.
    fn check_idle_poll(&self) -> Result<(), FieldError> {
        if !self.idle_poll {
            return Ok(());
        }
        if self.clock == Clock::Lockstep {
            return Err(FieldError::new(
                "idle_poll",
                true,
                "allowed: with clock = \"realtime\" only (a lockstep run never sleeps between ticks)",
            ));
        }
        let normal = self
            .nodes
            .iter()
            .find(|n| self.rt.get(n).is_none_or(|r| r.priority == 0));
        match normal {
            Some(n) => Err(FieldError::new(
                "idle_poll",
                true,
                format!(
                    "allowed: with every node at a SCHED_FIFO priority; [rt.{n}] has none \
                     (priority = 1..99: a node of normal scheduling loses its CPU to the idle \
                     spinners for milliseconds)"
                ),
            )),
            None => Ok(()),
        }
    }

    /// Whether the sensors are on the vehicle's lines (on estimated state, `[can] sensors =
    /// "bus"`): the IMU, wheel speeds and steering angle as CAN frames, the GNSS on its serial
    /// line (the gnss node then reads it).
    pub fn sensors_over_bus(&self) -> bool {
        self.state_source == StateSource::Estimator
            && self.can.sensors == ddev_vehicle::SensorLink::Bus
    }

    /// The deadline tolerance, the budgets and the CAN interface name in their ranges.
    fn check_limits(&self) -> Result<(), FieldError> {
        if !(self.deadline_tolerance_ms > 0.0 && self.deadline_tolerance_ms <= 1000.0) {
            return Err(FieldError::new(
                "deadline_tolerance_ms",
                ddev_config::show(self.deadline_tolerance_ms),
                "allowed: (0, 1000] (an input's deadline, the period plus this, must be longer \
                 than its period)",
            ));
        }
        let b = &self.budgets;
        for (field, v) in [
            ("budgets.transport_us", b.transport_us),
            ("budgets.ampc_us", b.ampc_us),
            ("budgets.dyc_us", b.dyc_us),
            ("budgets.allocator_us", b.allocator_us),
            ("budgets.bridge_us", b.bridge_us),
            ("budgets.end_to_end_us", b.end_to_end_us),
        ] {
            check_positive(field, v, 1e6)?;
        }
        if let Some(us) = self.cpu_latency_us
            && us > ddev_runtime::rt::MAX_CPU_LATENCY_US
        {
            return Err(FieldError::new(
                "cpu_latency_us",
                us,
                format!("allowed: 0..={} (µs)", ddev_runtime::rt::MAX_CPU_LATENCY_US),
            ));
        }
        self.check_idle_poll()?;
        self.gnss.validate()?;
        if self.can.interface.is_empty() || self.can.interface.len() > 15 {
            return Err(FieldError::new(
                "can.interface",
                &self.can.interface,
                "1 to 15 characters (a Linux interface name)",
            ));
        }
        Ok(())
    }

    /// An external node is not also in `nodes` (every name is a [`NodeId`] once read); RT
    /// priorities in range.
    fn check_node_names(&self) -> Result<(), FieldError> {
        if let Some(n) = self.external.iter().find(|n| self.nodes.contains(n)) {
            return Err(FieldError::new(
                "external",
                n,
                "allowed: a node not also in nodes",
            ));
        }
        for (n, r) in &self.rt {
            if r.priority > 99 {
                return Err(FieldError::new(
                    format!("rt.{n}.priority"),
                    r.priority,
                    "allowed: 0 (normal) or 1..=99 (SCHED_FIFO)",
                ));
            }
        }
        Ok(())
    }

    /// The node list as a stack: each node once, the estimator exactly with
    /// `state_source = "estimator"`, every topic read has its publisher listed (the topic
    /// table), the plant (the clock) last.
    fn check_wiring(&self) -> Result<(), FieldError> {
        if let Some(n) = self
            .nodes
            .iter()
            .enumerate()
            .find_map(|(i, n)| self.nodes[..i].contains(n).then_some(n))
        {
            return Err(FieldError::new(
                "nodes",
                n,
                "allowed: each node once (it is listed twice)",
            ));
        }
        let estimating = self.state_source == StateSource::Estimator;
        let present = |n: NodeId| self.nodes.iter().chain(&self.external).any(|m| *m == n);
        if estimating != present(NodeId::Estimator) {
            return Err(FieldError::new(
                "state_source",
                self.state_source.name(),
                "allowed: \"estimator\" exactly when the estimator is in nodes (and \"plant\" \
                 without it)",
            ));
        }
        if present(NodeId::Gnss) != self.sensors_over_bus() {
            return Err(FieldError::new(
                "nodes",
                self.node_list(),
                "allowed: the gnss node exactly with the sensors on the vehicle's lines \
                 (state_source = \"estimator\", [can] sensors = \"bus\"; else the plant \
                 publishes the GNSS fix)",
            ));
        }
        let listed = |n: NodeId| self.nodes.contains(&n);
        for t in TOPICS.map(|t| t.as_published(self.sensors_over_bus())) {
            for reader in t.readers(estimating).iter().filter(|r| listed(**r)) {
                if !present(t.producer) {
                    return Err(FieldError::new(
                        "nodes",
                        self.node_list(),
                        format!(
                            "allowed: a topology where every topic read has its publisher; \
                             {} (read by {}) needs {}",
                            t.name,
                            reader.name(),
                            t.producer.name()
                        ),
                    ));
                }
            }
        }
        if !self.external.contains(&NodeId::Plant) && self.nodes.last() != Some(&NodeId::Plant) {
            return Err(FieldError::new(
                "nodes",
                self.node_list(),
                "a list ending with the plant (the clock source)",
            ));
        }
        Ok(())
    }

    /// The node list as written: `[can-bridge, …, plant]`.
    fn node_list(&self) -> String {
        let names: Vec<&str> = self.nodes.iter().map(|n| n.name()).collect();
        format!("[{}]", names.join(", "))
    }

    /// The checks that need the control period: a cycle's end-to-end budget (its deadline)
    /// must fit in one period.
    pub fn check_period(&self, period_ms: u32) -> Result<(), FieldError> {
        let period_us = f64::from(period_ms) * 1e3;
        if self.budgets.end_to_end_us > period_us {
            return Err(FieldError::new(
                "budgets.end_to_end_us",
                self.budgets.end_to_end_us,
                format!("allowed: at most the control period, {period_us} µs"),
            ));
        }
        Ok(())
    }
}
