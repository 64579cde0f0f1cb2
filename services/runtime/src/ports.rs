//! Typed iceoryx2 ports: an iceoryx2 node under a run-specific prefix, so that parallel runs
//! and tests never collide, and ports that pair each pub-sub topic with its event service of
//! the same name (notify after send; wait on the listener), with latest-value QoS.

use std::cell::Cell;
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use ddev_types::{Message, Topic};

use crate::RuntimeError;

/// For `map_err`: iceoryx2's error of `op` on `topic`.
fn topic_err<E: std::error::Error + Send + Sync + 'static>(
    topic: &'static str,
    op: &'static str,
) -> impl FnOnce(E) -> RuntimeError {
    RuntimeError::iceoryx2(topic, op)
}

static ROOT_PATH: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

/// Put this process's iceoryx2 files (nodes, services, event sockets) under `dir` instead of
/// iceoryx2's default /tmp/iceoryx2 (the units use /run/ddev/iceoryx2, the stack user's own).
/// The first call wins; call it before the first node.
pub fn set_root_path(dir: &std::path::Path) {
    let _ = ROOT_PATH.set(dir.to_path_buf());
}

/// An iceoryx2 node whose resources all carry `prefix` (e.g. `ddev_<run id>_`), with
/// iceoryx2's SIGINT/SIGTERM handling in place.
pub fn create_node(name: &str, prefix: &str) -> Result<Node<ipc::Service>, RuntimeError> {
    // iceoryx2 warns that no iceoryx2.toml was found: we configure it in code
    set_log_level_from_env_or(LogLevel::Error);
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(RuntimeError::iceoryx2(format!("node {name}"), "prefix"))?;
    if let Some(root) = ROOT_PATH.get() {
        // iceoryx2 wants the directory with its trailing slash
        let text = format!("{}/", root.display().to_string().trim_end_matches('/'));
        let path = iceoryx2::prelude::Path::new(text.as_bytes())
            .map_err(RuntimeError::iceoryx2(format!("node {name}"), "root path"))?;
        cfg.global.set_root_path(&path);
    }
    let node_name: NodeName = name
        .try_into()
        .map_err(RuntimeError::iceoryx2(format!("node {name}"), "node name"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(RuntimeError::iceoryx2(
            format!("node {name}"),
            "create node",
        ))?;
    restrict_management_segment(prefix);
    // iceoryx2 installs its SIGINT/SIGTERM handler on first use: use it now, so a signal
    // during start-up is a clean shutdown too (and not the default action, which would leave
    // the node's resources behind)
    let _ = node.wait(Duration::ZERO);
    Ok(node)
}

/// iceoryx2 0.10 makes its per-prefix management segment world-writable (0666, for
/// multi-user set-ups); the stack is one user, so its own is made owner-only (0600): another
/// user can neither corrupt nor read it.
fn restrict_management_segment(prefix: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: getuid(2) has no preconditions.
    let uid = unsafe { libc::getuid() };
    for path in management_segments(prefix) {
        if std::fs::metadata(&path).is_ok_and(|m| m.uid() == uid && m.mode() & 0o077 != 0) {
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// The management segment(s) iceoryx2 keeps in /dev/shm for `prefix` (one per prefix and
/// iceoryx2 version); it stays after every node has exited, by design.
pub fn management_segments(prefix: &str) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(prefix) && name.ends_with(".global_mgmt")
        })
        .map(|e| e.path())
        .collect()
}

/// The only publisher of a topic (max_publishers = 1: a second one is refused), with the
/// notifier of the topic's event service.
pub struct Pub<T: Debug + ZeroCopySend + Copy + 'static> {
    topic: &'static str,
    service: PubSubFactory<T>,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

/// A subscriber of a topic with the listener of its event service. It takes samples only
/// from the topic's producer ([`crate::identity`]); others are counted and dropped.
pub struct Sub<T: Debug + ZeroCopySend + Copy + 'static> {
    topic: &'static str,
    producer: &'static str,
    service: PubSubFactory<T>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    /// A sample read ahead of the tick asked for (see [`Sub::take_seq`]).
    ahead: Cell<Option<T>>,
    /// The publisher found to be the producer.
    trusted: Cell<Option<UniquePublisherId>>,
    /// The last publisher refused, and when (CLOCK_MONOTONIC ns): checked again 50 ms later
    /// (the supervisor writes a restarted producer's PID as it starts it).
    refused: Cell<Option<(UniquePublisherId, u64)>>,
}

/// How long a refused publisher stays refused before it is checked again.
const RECHECK_NS: u64 = 50_000_000;

/// Buffer of each subscriber: latest value wins with one spare for lockstep; a CAN bus keeps
/// every frame of a tick (and then some).
fn buffer(topic: &Topic) -> usize {
    if topic.name.starts_with("ddev/can/") {
        32
    } else {
        2
    }
}

/// The most a subscriber of a topic may buffer (a recorder reads behind the control loop).
const MAX_BUFFER: usize = 64;

type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn service<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: &Topic,
) -> Result<(PubSubFactory<T>, EventFactory), RuntimeError> {
    let name: ServiceName = topic
        .name
        .try_into()
        .map_err(topic_err(topic.name, "service name"))?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .history_size(0)
        .subscriber_max_buffer_size(MAX_BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(topic_err(topic.name, "open publish-subscribe service"))?;
    // one notifier, the publisher's: no other process can wake the topic's listeners
    // (and a deadline never counts from a wake-up anyway, see `Monitor::run`)
    let event = node
        .service_builder(&name)
        .event()
        .max_notifiers(1)
        .open_or_create()
        .map_err(topic_err(topic.name, "open event service"))?;
    Ok((pubsub, event))
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Pub<T> {
    pub fn open(node: &Node<ipc::Service>, topic: &Topic) -> Result<Self, RuntimeError> {
        let (pubsub, event) = service::<T>(node, topic)?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(topic_err(topic.name, "create publisher"))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(topic_err(topic.name, "create notifier"))?;
        Ok(Self {
            topic: topic.name,
            service: pubsub,
            publisher,
            notifier,
        })
    }

    /// Wait until at least `n` subscribers exist (lockstep start-up), then connect to them.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), RuntimeError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        use iceoryx2::service::port_factory::PortFactory;
        let start = std::time::Instant::now();
        while self.service.dynamic_config().number_of_subscribers() < n {
            if start.elapsed() > timeout {
                return Err(RuntimeError::Topic {
                    topic: self.topic,
                    reason: format!("fewer than {n} subscribers after {timeout:?}"),
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.publisher
            .update_connections()
            .map_err(topic_err(self.topic, "update connections"))
    }

    /// Send a copy of `value`, then wake the listeners. Returns how many subscribers got it.
    pub fn send(&self, value: T) -> Result<usize, RuntimeError> {
        let n = self
            .publisher
            .send_copy(value)
            .map_err(topic_err(self.topic, "send"))?;
        self.notifier
            .notify()
            .map_err(topic_err(self.topic, "notify"))?;
        Ok(n)
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sub<T> {
    /// A controller's subscriber (latest value wins).
    pub fn open(node: &Node<ipc::Service>, topic: &Topic) -> Result<Self, RuntimeError> {
        Self::open_buffered(node, topic, buffer(topic))
    }

    /// A subscriber that keeps up to `n` samples (≤ 64), e.g. a recorder's.
    pub fn open_buffered(
        node: &Node<ipc::Service>,
        topic: &Topic,
        n: usize,
    ) -> Result<Self, RuntimeError> {
        let (pubsub, event) = service::<T>(node, topic)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(n.min(MAX_BUFFER))
            .create()
            .map_err(topic_err(topic.name, "create subscriber"))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(topic_err(topic.name, "create listener"))?;
        Ok(Self {
            topic: topic.name,
            producer: topic.producer.name(),
            service: pubsub,
            subscriber,
            listener,
            ahead: Cell::new(None),
            trusted: Cell::new(None),
            refused: Cell::new(None),
        })
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// The event listener (a WaitSet attaches it with a deadline).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Take the pending wake-ups off the listener (a WaitSet reports them but does not
    /// consume them).
    pub fn consume_events(&self) -> Result<(), RuntimeError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(topic_err(self.topic, "try_wait"))
    }

    /// Whether a sample of a later tick was read ahead by [`Sub::take_seq`].
    pub fn has_ahead(&self) -> bool {
        let v = self.ahead.take();
        let some = v.is_some();
        self.ahead.set(v);
        some
    }

    /// The next sample of the producer: the one read ahead, if any, else the oldest waiting
    /// (a foreign publisher's samples are counted and skipped).
    fn receive_one(&self) -> Result<Option<T>, RuntimeError> {
        if let Some(v) = self.ahead.take() {
            return Ok(Some(v));
        }
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(topic_err(self.topic, "receive"))?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            if self.is_from_producer(sample.header().publisher_id()) {
                return Ok(Some(*sample.payload()));
            }
            crate::identity::count_foreign();
        }
    }

    /// Whether publisher `id` is the topic's producer (checked once per new publisher).
    fn is_from_producer(&self, id: UniquePublisherId) -> bool {
        let policy = crate::identity::policy();
        if policy.check == crate::identity::PublisherCheck::Any || self.trusted.get() == Some(id) {
            return true;
        }
        let now = crate::clock::monotonic_ns();
        if let Some((r, at)) = self.refused.get()
            && r == id
            && now.saturating_sub(at) < RECHECK_NS
        {
            return false;
        }
        use iceoryx2::service::port_factory::PortFactory;
        let mut pid = None;
        self.service.dynamic_config().list_publishers(|d| {
            if d.publisher_id == id {
                pid = d.node_id.pid::<ipc::Service>().ok().map(|p| p.value());
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        let ok = pid.is_some_and(|p| crate::identity::is_producer(policy, self.producer, p));
        if ok {
            self.trusted.set(Some(id));
        } else {
            if self.refused.get().is_none_or(|(r, _)| r != id) {
                tracing::warn!(topic = self.topic, producer = self.producer, pid = ?pid,
                    "foreign publisher: its samples are dropped");
            }
            self.refused.set(Some((id, now)));
        }
        ok
    }

    /// Every sample waiting, oldest first.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, RuntimeError> {
        let mut n = 0;
        while let Some(v) = self.receive_one()? {
            f(v);
            n += 1;
        }
        Ok(n)
    }

    /// The newest sample waiting, if any (older ones are dropped: latest value wins).
    pub fn latest(&self) -> Result<Option<T>, RuntimeError> {
        let mut last = None;
        self.drain(|v| last = Some(v))?;
        Ok(last)
    }

    /// Wait (up to `total`) for the first sample that `accept` takes; others are dropped.
    pub fn wait_for(
        &self,
        total: Duration,
        mut accept: impl FnMut(&T) -> bool,
    ) -> Result<T, RuntimeError> {
        let start = std::time::Instant::now();
        loop {
            let mut found = None;
            self.drain(|v| {
                if found.is_none() && accept(&v) {
                    found = Some(v);
                }
            })?;
            if let Some(v) = found {
                return Ok(v);
            }
            if start.elapsed() > total {
                return Err(RuntimeError::Topic {
                    topic: self.topic,
                    reason: format!("no matching sample within {total:?}"),
                });
            }
            self.wait(Duration::from_millis(5))?;
        }
    }

    /// Wait up to `timeout` for the sample of tick `k`. Older samples are dropped; a newer one
    /// means tick k's was lost, and stays for the next call. `None`: not there (lost or late).
    pub fn take_seq(&self, k: u64, timeout: Duration) -> Result<Option<T>, RuntimeError>
    where
        T: Message,
    {
        let start = std::time::Instant::now();
        loop {
            while let Some(v) = self.receive_one()? {
                let seq = v.header().seq;
                if seq == k {
                    return Ok(Some(v));
                }
                if seq > k {
                    self.ahead.set(Some(v));
                    return Ok(None);
                }
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            self.wait(left.min(Duration::from_millis(5)))?;
        }
    }

    /// Block until a notification arrives or `timeout` passes; `true` when notified. An
    /// EINTR that no termination signal caused (a SIGSTOP/SIGCONT) is just an early return.
    pub fn wait(&self, timeout: Duration) -> Result<bool, RuntimeError> {
        use iceoryx2::port::listener::ListenerWaitError;
        let mut woke = false;
        match self.listener.timed_wait(|_| woke = true, timeout) {
            Ok(_) => Ok(woke),
            Err(ListenerWaitError::InterruptSignal)
                if !iceoryx2_bb_posix::signal::SignalHandler::termination_requested() =>
            {
                Ok(woke)
            }
            Err(e) => Err(topic_err(self.topic, "timed_wait")(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddev_types::{VEHICLE_STATE, VehicleState};

    /// One prefix per test: tests run as threads of one process and must not share ports.
    /// (iceoryx2 leaves one 16-byte management file per prefix in /dev/shm by design.)
    fn prefix(tag: &str) -> String {
        format!("ddevtest_{tag}_")
    }

    #[test]
    fn an_iceoryx2_error_keeps_its_type_as_the_source() {
        let Err(e) = create_node("test_node", "bad/prefix") else {
            panic!("a prefix with a slash is not a file name")
        };
        assert!(
            matches!(&e, RuntimeError::Iceoryx2 { op: "prefix", .. }),
            "{e:?}"
        );
        let source = std::error::Error::source(&e).expect("iceoryx2's error is kept");
        assert!(!source.to_string().is_empty());
        assert_eq!(e.to_string(), "node test_node: iceoryx2 prefix");
    }

    #[test]
    fn a_sample_crosses_and_latest_value_wins() {
        let node = create_node("test_node", &prefix("latest")).unwrap();
        let publ = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
        let sub = Sub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
        for k in 1..=3 {
            let mut s = VehicleState::default();
            s.header.seq = k;
            publ.send(s).unwrap();
        }
        assert!(sub.wait(Duration::from_millis(100)).unwrap());
        let got = sub.latest().unwrap().unwrap();
        assert_eq!(got.header.seq, 3, "the buffer keeps the newest");
        assert!(sub.latest().unwrap().is_none());
    }

    /// A rogue notifier (issue 14): with its publisher up, no other notifier can be made on
    /// any topic's event service, so nobody else can wake its listeners.
    fn no_second_notifier<T: Debug + ZeroCopySend + Copy + 'static>(
        node: &Node<ipc::Service>,
        t: &Topic,
    ) {
        let _producer = Pub::<T>::open(node, t).unwrap();
        let name: ServiceName = t.name.try_into().unwrap();
        let event = node.service_builder(&name).event().open().unwrap();
        assert!(
            event.notifier_builder().create().is_err(),
            "{}: a second notifier was admitted",
            t.name
        );
    }

    #[test]
    fn a_rogue_notifier_is_refused_on_every_command_topic() {
        use ddev_types::*;
        let node = create_node("test_notifiers", &prefix("notifiers")).unwrap();
        no_second_notifier::<ImuSample>(&node, &IMU);
        no_second_notifier::<WheelSpeeds>(&node, &WHEEL_SPEED);
        no_second_notifier::<SteeringAngle>(&node, &STEERING_ANGLE);
        no_second_notifier::<GnssFix>(&node, &GNSS);
        no_second_notifier::<VehicleState>(&node, &VEHICLE_STATE);
        no_second_notifier::<VehicleState>(&node, &ESTIMATED_STATE);
        no_second_notifier::<SteeringCmd>(&node, &STEERING_CMD);
        no_second_notifier::<ChassisDemand>(&node, &CHASSIS_DEMAND);
        no_second_notifier::<WheelTorqueCmd>(&node, &WHEEL_TORQUE_CMD);
        no_second_notifier::<CanFrame>(&node, &CAN_BUS);
        no_second_notifier::<CanFrame>(&node, &CAN_FEEDBACK);
        no_second_notifier::<ActuatorStatus>(&node, &ACTUATOR_STATUS);
        assert_eq!(TOPICS.len(), 12, "every control topic is checked above");
    }

    #[test]
    fn a_second_publisher_on_a_command_topic_is_refused() {
        let node = create_node("test_node2", &prefix("rogue")).unwrap();
        let _first = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
        let second = Pub::<VehicleState>::open(&node, &VEHICLE_STATE);
        let Err(e) = second else {
            panic!("a second publisher must be refused")
        };
        assert!(e.to_string().contains("ddev/plant/vehicle_state"), "{e}");
    }
}
