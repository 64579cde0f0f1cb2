//! Typed iceoryx2 ports: an iceoryx2 node under a run-specific prefix, so that parallel runs
//! and tests never collide, and ports that pair each pub-sub topic with its event service of
//! the same name (notify after send; wait on the listener), with latest-value QoS. A run's
//! services all use one [`EventKind`]: iceoryx2's socket events or semaphore events
//! ([`events`]); the ports hide which.

use std::cell::Cell;
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;

use ddev_types::{Topic, TopicInfo};

use crate::RuntimeError;

pub mod events;
pub mod root;
mod subscriber;

pub use events::{EventKind, SemService, SocketService, WakeTimer};

/// For `map_err`: iceoryx2's error of `op` on `topic`.
fn topic_err<E: std::error::Error + Send + Sync + 'static>(
    topic: &'static str,
    op: &'static str,
) -> impl FnOnce(E) -> RuntimeError {
    RuntimeError::iceoryx2(topic, op)
}

static ROOT_PATH: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

/// Put this process's iceoryx2 files (nodes, services, segments, event sockets) under `dir`
/// ([`root`]: a folder only the stack's user may enter). The first call wins; call it before
/// the first node. Without it a node's files go to the user's folder
/// ([`root::user_folder`]).
pub fn set_root_path(dir: &std::path::Path) {
    let _ = ROOT_PATH.set(dir.to_path_buf());
}

/// The folder this process's nodes use when none is named (see [`set_root_path`]).
pub fn process_root() -> Result<std::path::PathBuf, RuntimeError> {
    match ROOT_PATH.get() {
        Some(dir) => Ok(dir.clone()),
        None => root::user_folder().map_err(|e| RuntimeError::Node {
            name: "iceoryx2".into(),
            reason: e.to_string(),
        }),
    }
}

/// An iceoryx2 node of one of the two service types: the run's [`EventKind`].
pub enum IoxNode {
    Socket(Node<SocketService>),
    Semaphore(Node<SemService>),
}

impl IoxNode {
    pub fn events(&self) -> EventKind {
        match self {
            Self::Socket(_) => EventKind::Socket,
            Self::Semaphore(_) => EventKind::Semaphore,
        }
    }

    /// iceoryx2's `Node::wait`: `Err` once a termination signal has arrived.
    pub fn wait(&self, d: Duration) -> Result<(), RuntimeError> {
        let r = match self {
            Self::Socket(n) => n.wait(d),
            Self::Semaphore(n) => n.wait(d),
        };
        r.map_err(RuntimeError::iceoryx2("node", "wait"))
    }
}

/// An iceoryx2 node with socket events (see [`create_node_with`]).
pub fn create_node(name: &str, prefix: &str) -> Result<IoxNode, RuntimeError> {
    create_node_with(name, prefix, EventKind::Socket)
}

/// An iceoryx2 node whose resources all carry `prefix` (e.g. `ddev_<run id>_`), in this
/// process's root folder ([`process_root`]), with iceoryx2's SIGINT/SIGTERM handling in
/// place, of the service type of `events`.
pub fn create_node_with(
    name: &str,
    prefix: &str,
    events: EventKind,
) -> Result<IoxNode, RuntimeError> {
    create_node_in(name, prefix, events, &process_root()?)
}

/// [`create_node_with`] in the root folder `root` (a run's: its spec names it).
pub fn create_node_in(
    name: &str,
    prefix: &str,
    events: EventKind,
    root: &std::path::Path,
) -> Result<IoxNode, RuntimeError> {
    root::ensure_private(root).map_err(|e| RuntimeError::Node {
        name: name.into(),
        reason: e.to_string(),
    })?;
    Ok(match events {
        EventKind::Socket => IoxNode::Socket(node_of::<SocketService>(name, prefix, root)?),
        EventKind::Semaphore => IoxNode::Semaphore(node_of::<SemService>(name, prefix, root)?),
    })
}

fn node_of<S: Service>(
    name: &str,
    prefix: &str,
    root: &std::path::Path,
) -> Result<Node<S>, RuntimeError> {
    // iceoryx2 warns that no iceoryx2.toml was found: we configure it in code
    set_log_level_from_env_or(LogLevel::Error);
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(RuntimeError::iceoryx2(format!("node {name}"), "prefix"))?;
    // iceoryx2 wants the directory with its trailing slash
    let text = format!("{}/", root.display().to_string().trim_end_matches('/'));
    let path = iceoryx2::prelude::Path::new(text.as_bytes())
        .map_err(RuntimeError::iceoryx2(format!("node {name}"), "root path"))?;
    cfg.global.set_root_path(&path);
    let node_name: NodeName = name
        .try_into()
        .map_err(RuntimeError::iceoryx2(format!("node {name}"), "node name"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .create::<S>()
        .map_err(RuntimeError::iceoryx2(
            format!("node {name}"),
            "create node",
        ))?;
    // a signal from now on is a clean shutdown (not the default action, which would leave
    // the node's resources behind), seen by every wait of the process
    crate::signals::install();
    Ok(node)
}

/// After this process's last node of `prefix` is gone (a clean stop): when no other node of
/// the prefix has files in `root` (none runs, none died without being reclaimed), the
/// management segment iceoryx2 keeps per prefix goes too, so that a stopped stack leaves
/// nothing. A node starting at the same moment still works: its mapping stays valid, and its
/// id is unique by its PID and time alone.
pub fn release_prefix(root: &std::path::Path, prefix: &str) {
    let others = [
        root.to_path_buf(),
        root.join("nodes"),
        root.join("services"),
    ]
    .iter()
    .any(|d| root::holds_prefix(d, prefix));
    if !others {
        for path in management_segments(root, prefix) {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// The management segment(s) iceoryx2 keeps in `root` for `prefix` (one per prefix and
/// iceoryx2 version); it stays after every node has exited, by design.
pub fn management_segments(root: &std::path::Path, prefix: &str) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir(root) else {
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
    ports: ByKind<PubPorts<SocketService, T>, PubPorts<SemService, T>>,
}

/// A subscriber of a topic with the listener of its event service. It takes samples only
/// from the topic's producer ([`crate::identity`]); others are counted and dropped.
pub struct Sub<T: Debug + ZeroCopySend + Copy + 'static> {
    topic: &'static str,
    producer: &'static str,
    ports: ByKind<SubPorts<SocketService, T>, SubPorts<SemService, T>>,
    /// A sample read ahead of the tick asked for (see [`Sub::take_seq`]).
    ahead: Cell<Option<T>>,
    /// The publisher found to be the producer.
    trusted: Cell<Option<UniquePublisherId>>,
    /// The last publisher refused, and when (CLOCK_MONOTONIC ns): checked again 50 ms later.
    refused: Cell<Option<(UniquePublisherId, u64)>>,
    /// A verified publisher replaced the trusted one (see [`Sub::take_new_producer`]).
    new_producer: Cell<bool>,
}

/// The same ports on either service type.
enum ByKind<A, B> {
    Socket(A),
    Semaphore(B),
}

/// `$body` with `$p` bound to the ports of whichever service type `$ports` holds.
macro_rules! on_ports {
    ($ports:expr, $p:ident => $body:expr) => {
        match $ports {
            ByKind::Socket($p) => $body,
            ByKind::Semaphore($p) => $body,
        }
    };
}
use on_ports;

struct PubPorts<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    service: PubSubFactory<S, T>,
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
}

struct SubPorts<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    service: PubSubFactory<S, T>,
    subscriber: Subscriber<S, T, ()>,
    /// None for a drain-only subscriber ([`Sub::open_drain_only`]): the producer's notify
    /// then has one listener less to wake.
    listener: Option<Listener<S>>,
}

/// How long a refused publisher stays refused before it is checked again.
const RECHECK_NS: u64 = 50_000_000;

/// Buffer of each subscriber: latest value wins with one spare for lockstep; a CAN bus keeps
/// every frame of a tick (and then some).
fn buffer(topic: &TopicInfo) -> usize {
    if topic.name.starts_with("ddev/can/") {
        32
    } else {
        2
    }
}

/// The most a subscriber of a topic may buffer (a recorder reads behind the control loop).
const MAX_BUFFER: usize = 64;

type PubSubFactory<S, T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>;
type EventFactory<S> = iceoryx2::service::port_factory::event::PortFactory<S>;

/// Whether a port may create its topic's services or only opens a running stack's.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Open {
    OrCreate,
    Existing,
}

fn service<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<S>,
    topic: &TopicInfo,
    how: Open,
) -> Result<(PubSubFactory<S, T>, EventFactory<S>), RuntimeError> {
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
        .enable_safe_overflow(true);
    let op = "open publish-subscribe service";
    let pubsub = match how {
        Open::OrCreate => pubsub.open_or_create().map_err(topic_err(topic.name, op)),
        Open::Existing => pubsub.open().map_err(topic_err(topic.name, op)),
    }?;
    // one notifier, the publisher's: no other process can wake the topic's listeners
    // (and a deadline never counts from a wake-up anyway, see `Monitor::run`)
    let event = node.service_builder(&name).event().max_notifiers(1);
    let event = match how {
        Open::OrCreate => event
            .open_or_create()
            .map_err(topic_err(topic.name, "open event service")),
        Open::Existing => event
            .open()
            .map_err(topic_err(topic.name, "open event service")),
    }?;
    Ok((pubsub, event))
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> PubPorts<S, T> {
    fn open(node: &Node<S>, topic: &TopicInfo) -> Result<Self, RuntimeError> {
        let (pubsub, event) = service::<S, T>(node, topic, Open::OrCreate)?;
        let publisher = pubsub.publisher_builder().create().map_err(|e| {
            let op = "create publisher";
            match slot_holders(&pubsub) {
                Some(who) => RuntimeError::Topic {
                    topic: topic.name,
                    reason: format!(
                        "iceoryx2 {op}: {e:?}: the topic's one publisher slot is held by {who}"
                    ),
                },
                None => topic_err(topic.name, op)(e),
            }
        })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(topic_err(topic.name, "create notifier"))?;
        Ok(Self {
            service: pubsub,
            publisher,
            notifier,
        })
    }

    fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory;
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// Who holds a topic's publisher slots: each holder's PID and command line, for the error
/// of a producer that cannot start (a killed node's slot taken by another process).
fn slot_holders<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    pubsub: &PubSubFactory<S, T>,
) -> Option<String> {
    use iceoryx2::service::port_factory::PortFactory;
    let mut who = Vec::new();
    pubsub.dynamic_config().list_publishers(|d| {
        if let Ok(pid) = d.node_id.pid::<S>() {
            who.push(crate::identity::describe_process(pid.value()));
        }
        CallbackProgression::Continue
    });
    (!who.is_empty()).then(|| who.join(", "))
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Pub<T> {
    pub fn open(node: &IoxNode, topic: &Topic<T>) -> Result<Self, RuntimeError> {
        let ports = match node {
            IoxNode::Socket(n) => ByKind::Socket(PubPorts::open(n, topic)?),
            IoxNode::Semaphore(n) => ByKind::Semaphore(PubPorts::open(n, topic)?),
        };
        Ok(Self {
            topic: topic.name,
            ports,
        })
    }

    /// Wait until at least `n` subscribers exist (start-up), then connect to them. SIGINT or
    /// SIGTERM ends the wait at once (an error naming the signal).
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), RuntimeError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        let start = std::time::Instant::now();
        while on_ports!(&self.ports, p => p.subscribers()) < n {
            let reason = if crate::signals::termination_requested() {
                return Err(RuntimeError::Stopped {
                    during: format!("{} waited for its {n} subscribers", self.topic),
                });
            } else if start.elapsed() > timeout {
                format!("fewer than {n} subscribers after {timeout:?}")
            } else {
                std::thread::sleep(Duration::from_millis(1));
                continue;
            };
            return Err(RuntimeError::Topic {
                topic: self.topic,
                reason,
            });
        }
        on_ports!(&self.ports, p => p.publisher.update_connections())
            .map_err(topic_err(self.topic, "update connections"))
    }

    /// Send a copy of `value`, then wake the listeners. Returns how many subscribers got it.
    pub fn send(&self, value: T) -> Result<usize, RuntimeError> {
        on_ports!(&self.ports, p => {
            let n = p
                .publisher
                .send_copy(value)
                .map_err(topic_err(self.topic, "send"))?;
            p.notifier
                .notify()
                .map_err(topic_err(self.topic, "notify"))?;
            Ok(n)
        })
    }
}

/// A notifier on a topic's event service without a publisher: what another process on the
/// machine could try to make (the tests play that rogue with it). While the producer's
/// notifier exists it is refused (`max_notifiers = 1`).
pub struct BareNotifier {
    topic: &'static str,
    notifier: ByKind<Notifier<SocketService>, Notifier<SemService>>,
}

impl BareNotifier {
    pub fn open(node: &IoxNode, topic: &TopicInfo) -> Result<Self, RuntimeError> {
        fn make<S: Service>(
            node: &Node<S>,
            topic: &TopicInfo,
        ) -> Result<Notifier<S>, RuntimeError> {
            let name: ServiceName = topic
                .name
                .try_into()
                .map_err(topic_err(topic.name, "service name"))?;
            node.service_builder(&name)
                .event()
                .open()
                .map_err(topic_err(topic.name, "open event service"))?
                .notifier_builder()
                .create()
                .map_err(topic_err(topic.name, "create notifier"))
        }
        let notifier = match node {
            IoxNode::Socket(n) => ByKind::Socket(make(n, topic)?),
            IoxNode::Semaphore(n) => ByKind::Semaphore(make(n, topic)?),
        };
        Ok(Self {
            topic: topic.name,
            notifier,
        })
    }

    pub fn notify(&self) -> Result<(), RuntimeError> {
        on_ports!(&self.notifier, n => n.notify())
            .map(|_| ())
            .map_err(topic_err(self.topic, "notify"))
    }
}

#[cfg(test)]
mod tests;
