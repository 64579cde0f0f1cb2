//! What every node shares (the first part; the tick loops, health, tracing and signals follow
//! with the node binaries): an iceoryx2 node under a run-specific prefix, so that parallel runs
//! and tests never collide, and typed ports that pair each pub-sub topic with its event service
//! of the same name (notify after send; wait on the listener), with latest-value QoS.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use ddev_types::Topic;

/// Why a port could not be opened or used. The iceoryx2 error text is kept.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("iceoryx2 node {name}: {reason}")]
    Node { name: String, reason: String },
    #[error("topic {topic}: {reason}")]
    Topic { topic: &'static str, reason: String },
}

fn topic_err(topic: &'static str) -> impl Fn(&dyn Debug) -> RuntimeError {
    move |e| RuntimeError::Topic {
        topic,
        reason: format!("{e:?}"),
    }
}

/// An iceoryx2 node whose resources all carry `prefix` (e.g. `ddev_<run id>_`).
pub fn create_node(name: &str, prefix: &str) -> Result<Node<ipc::Service>, RuntimeError> {
    let err = |e: &dyn Debug| RuntimeError::Node {
        name: name.to_string(),
        reason: format!("{e:?}"),
    };
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| err(&e))?;
    let node_name: NodeName = name.try_into().map_err(|e| err(&e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| err(&e))
}

/// The only publisher of a topic (max_publishers = 1: a second one is refused), with the
/// notifier of the topic's event service.
pub struct Pub<T: Debug + ZeroCopySend + Copy + 'static> {
    topic: &'static str,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

/// A subscriber of a topic with the listener of its event service.
pub struct Sub<T: Debug + ZeroCopySend + Copy + 'static> {
    topic: &'static str,
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

/// Buffer of each subscriber: latest value wins, one spare for lockstep.
const BUFFER: usize = 2;

type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn service<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: &Topic,
) -> Result<(PubSubFactory<T>, EventFactory), RuntimeError> {
    let err = topic_err(topic.name);
    let name: ServiceName = topic.name.try_into().map_err(|e| err(&e))?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .history_size(0)
        .subscriber_max_buffer_size(BUFFER)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| err(&e))?;
    let event = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .map_err(|e| err(&e))?;
    Ok((pubsub, event))
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Pub<T> {
    pub fn open(node: &Node<ipc::Service>, topic: &Topic) -> Result<Self, RuntimeError> {
        let err = topic_err(topic.name);
        let (pubsub, event) = service::<T>(node, topic)?;
        let publisher = pubsub.publisher_builder().create().map_err(|e| err(&e))?;
        let notifier = event.notifier_builder().create().map_err(|e| err(&e))?;
        Ok(Self {
            topic: topic.name,
            publisher,
            notifier,
        })
    }

    /// Send a copy of `value`, then wake the listeners. Returns how many subscribers got it.
    pub fn send(&self, value: T) -> Result<usize, RuntimeError> {
        let err = topic_err(self.topic);
        let n = self.publisher.send_copy(value).map_err(|e| err(&e))?;
        self.notifier.notify().map_err(|e| err(&e))?;
        Ok(n)
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sub<T> {
    pub fn open(node: &Node<ipc::Service>, topic: &Topic) -> Result<Self, RuntimeError> {
        let err = topic_err(topic.name);
        let (pubsub, event) = service::<T>(node, topic)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| err(&e))?;
        let listener = event.listener_builder().create().map_err(|e| err(&e))?;
        Ok(Self {
            topic: topic.name,
            subscriber,
            listener,
        })
    }

    /// Every sample waiting, oldest first.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, RuntimeError> {
        let err = topic_err(self.topic);
        let mut n = 0;
        while let Some(sample) = self.subscriber.receive().map_err(|e| err(&e))? {
            f(*sample.payload());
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

    /// Block until a notification arrives or `timeout` passes; `true` when notified.
    pub fn wait(&self, timeout: Duration) -> Result<bool, RuntimeError> {
        let err = topic_err(self.topic);
        let mut woke = false;
        self.listener
            .timed_wait(|_| woke = true, timeout)
            .map_err(|e| err(&e))?;
        Ok(woke)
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
