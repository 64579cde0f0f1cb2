//! The subscribing side of a topic: the newest sample, a tick's sample by seq (reading
//! ahead keeps a later one), draining, waiting on the listener, and the publisher identity
//! check (a foreign publisher's samples are counted and skipped).

use std::time::Duration;

use iceoryx2::port::ReceiveError;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;
use iceoryx2::service::Service;

use ddev_types::{Message, Topic, TopicInfo};

use super::*;

/// How a subscriber is made: whether it may create the topic's services, and whether it
/// has a listener.
#[derive(Clone, Copy)]
struct How {
    open: Open,
    listen: bool,
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> SubPorts<S, T> {
    fn open(node: &Node<S>, topic: &TopicInfo, n: usize, how: How) -> Result<Self, RuntimeError> {
        let (pubsub, event) = service::<S, T>(node, topic, how.open)?;
        let listen = how.listen;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(n.min(MAX_BUFFER))
            .create()
            .map_err(|e| {
                slots_taken(&pubsub, topic)
                    .unwrap_or_else(|| topic_err(topic.name, "create subscriber")(e))
            })?;
        let listener = match listen {
            true => Some(
                event
                    .listener_builder()
                    .create()
                    .map_err(topic_err(topic.name, "create listener"))?,
            ),
            false => None,
        };
        Ok(Self {
            service: pubsub,
            subscriber,
            listener,
        })
    }

    /// The next sample and its publisher.
    fn receive(&self) -> Result<Option<(UniquePublisherId, T)>, ReceiveError> {
        Ok(self
            .subscriber
            .receive()?
            .map(|s| (s.header().publisher_id(), *s.payload())))
    }

    /// The process that made publisher `id`'s node, and when, if it is still registered.
    fn publisher(&self, id: UniquePublisherId) -> Option<crate::identity::Registered> {
        use iceoryx2::service::port_factory::PortFactory;
        let mut found = None;
        self.service.dynamic_config().list_publishers(|d| {
            if d.publisher_id == id {
                let pid = d.node_id.pid::<S>().ok().map(|p| p.value());
                let created = d.node_id.creation_time::<S>().ok().map(|t| {
                    t.seconds()
                        .saturating_mul(1_000_000_000)
                        .saturating_add(u64::from(t.nanoseconds()))
                });
                found =
                    pid.zip(created)
                        .map(|(pid, node_created_ns)| crate::identity::Registered {
                            pid,
                            node_created_ns,
                        });
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        found
    }
}

/// The error of a subscriber that found every subscriber slot of `topic` taken (None: they
/// were not): how many the topic has, how many the stack itself takes, how many are left
/// for observers (`ddev echo`, `hz`, `monitor`).
fn slots_taken<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    pubsub: &PubSubFactory<S, T>,
    topic: &TopicInfo,
) -> Option<RuntimeError> {
    use iceoryx2::service::port_factory::PortFactory;
    let max = pubsub.static_config().max_subscribers();
    let now = pubsub.dynamic_config().number_of_subscribers();
    if now < max {
        return None;
    }
    // the readers of the topic table and the run's recorder
    let readers = |estimating| {
        topic
            .readers(estimating)
            .iter()
            .filter(|r| **r != ddev_types::NodeId::Recorder)
            .count()
    };
    let stack = readers(true).max(readers(false)) + 1;
    Some(RuntimeError::Topic {
        topic: topic.name,
        reason: format!(
            "all {max} subscriber slots of the topic are taken ({now} subscribers): the stack \
             takes up to {stack}, the other {} are for observers (ddev echo, hz, monitor) at a \
             time; stop one and try again",
            max.saturating_sub(stack)
        ),
    })
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sub<T> {
    /// A controller's subscriber (latest value wins).
    pub fn open(node: &IoxNode, topic: &Topic<T>) -> Result<Self, RuntimeError> {
        Self::open_buffered(node, topic, buffer(topic))
    }

    /// A subscriber that keeps up to `n` samples (≤ 64), e.g. a recorder's.
    pub fn open_buffered(node: &IoxNode, topic: &Topic<T>, n: usize) -> Result<Self, RuntimeError> {
        let how = How {
            open: Open::OrCreate,
            listen: true,
        };
        Self::open_with(node, topic, n, how)
    }

    /// A running stack's topic, for a tool that looks on (`ddev echo`): it never creates the
    /// topic's services (an error when no stack runs under the prefix).
    pub fn attach(node: &IoxNode, topic: &Topic<T>, n: usize) -> Result<Self, RuntimeError> {
        let how = How {
            open: Open::Existing,
            listen: true,
        };
        Self::open_with(node, topic, n, how)
    }

    /// A subscriber that is only ever drained, never waited on (a recorder's tap): it has no
    /// listener, so the producer's notify does not wake it (one syscall or futex post less
    /// on the control path per sample); [`Sub::wait`] on it just sleeps.
    pub fn open_drain_only(
        node: &IoxNode,
        topic: &Topic<T>,
        n: usize,
    ) -> Result<Self, RuntimeError> {
        let how = How {
            open: Open::OrCreate,
            listen: false,
        };
        Self::open_with(node, topic, n, how)
    }

    fn open_with(
        node: &IoxNode,
        topic: &Topic<T>,
        n: usize,
        how: How,
    ) -> Result<Self, RuntimeError> {
        let ports = match node {
            IoxNode::Socket(node) => ByKind::Socket(SubPorts::open(node, topic, n, how)?),
            IoxNode::Semaphore(node) => ByKind::Semaphore(SubPorts::open(node, topic, n, how)?),
        };
        Ok(Self {
            topic: topic.name,
            producer: topic.producer.name(),
            ports,
            ahead: Cell::new(None),
            trusted: Cell::new(None),
            refused: Cell::new(None),
            new_producer: Cell::new(false),
        })
    }

    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// The socket event listener, which a WaitSet attaches with a deadline (`None` for
    /// semaphore events: wait with [`Sub::wait_until`]).
    pub fn socket_listener(&self) -> Option<&Listener<SocketService>> {
        match &self.ports {
            ByKind::Socket(p) => p.listener.as_ref(),
            ByKind::Semaphore(_) => None,
        }
    }

    /// Take the pending wake-ups off the listener (a WaitSet reports them but does not
    /// consume them).
    pub fn consume_events(&self) -> Result<(), RuntimeError> {
        on_ports!(&self.ports, p => match &p.listener {
            Some(l) => l.try_wait(|_| {}).map(|_| ()),
            None => Ok(()),
        })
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
            let sample = on_ports!(&self.ports, p => p.receive())
                .map_err(topic_err(self.topic, "receive"))?;
            let Some((publisher, value)) = sample else {
                return Ok(None);
            };
            if self.is_from_producer(publisher) {
                return Ok(Some(value));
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
        let who = on_ports!(&self.ports, p => p.publisher(id));
        let ok = who.is_some_and(|w| crate::identity::is_producer(policy, self.producer, w));
        if ok {
            // a verified publisher after another one: the producer restarted
            if self.trusted.replace(Some(id)).is_some() {
                self.new_producer.set(true);
            }
        } else {
            if self.refused.get().is_none_or(|(r, _)| r != id) {
                tracing::warn!(topic = self.topic, producer = self.producer,
                    pid = ?who.map(|w| w.pid), "foreign publisher: its samples are dropped");
            }
            self.refused.set(Some((id, now)));
        }
        ok
    }

    /// Whether a new verified publisher (a restarted producer) has taken the topic over since
    /// the last call: its sequence starts afresh. A refused publisher never sets this.
    pub fn take_new_producer(&self) -> bool {
        self.new_producer.replace(false)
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
        let listening = on_ports!(&self.ports, p => p.listener.is_some());
        if !listening {
            std::thread::sleep(timeout);
            return Ok(false);
        }
        match &self.ports {
            ByKind::Socket(SubPorts {
                listener: Some(l), ..
            }) => {
                let mut woke = false;
                match l.timed_wait(|_| woke = true, timeout) {
                    Ok(_) => Ok(woke),
                    Err(ListenerWaitError::InterruptSignal) if !termination_requested() => Ok(woke),
                    Err(e) => Err(topic_err(self.topic, "timed_wait")(e)),
                }
            }
            _ => {
                let timeout_ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
                self.wait_until(crate::clock::monotonic_ns().saturating_add(timeout_ns))
            }
        }
    }

    /// Semaphore events: block until a notification arrives or CLOCK_MONOTONIC passes
    /// `due_ns` ([`WakeTimer`]: iceoryx2's own timed wait on a semaphore polls); `true` when
    /// notified. Socket events: [`Sub::wait`] for the time left.
    pub fn wait_until(&self, due_ns: u64) -> Result<bool, RuntimeError> {
        let r = self.wait_until_armed(due_ns);
        WakeTimer::disarm_this_thread();
        r
    }

    /// [`Sub::wait_until`], but the thread's wake timer stays armed after the wake-up: its
    /// disarm (a syscall) is taken off the path from the wake-up to the sample. The caller
    /// disarms ([`WakeTimer::disarm_this_thread`]) once it has acted and published, or waits
    /// again, which re-arms. Until then the timer may still signal the thread at `due_ns`
    /// (a no-op handler; the node is then past its own deadline anyway).
    pub fn wait_until_armed(&self, due_ns: u64) -> Result<bool, RuntimeError> {
        let listener = match &self.ports {
            ByKind::Semaphore(SubPorts {
                listener: Some(l), ..
            }) => l,
            _ => {
                let left = due_ns.saturating_sub(crate::clock::monotonic_ns());
                return self.wait(Duration::from_nanos(left));
            }
        };
        let mut woke = false;
        // a wake-up already pending costs no wait
        listener
            .try_wait(|_| woke = true)
            .map_err(topic_err(self.topic, "try_wait"))?;
        if woke || crate::clock::monotonic_ns() >= due_ns {
            return Ok(woke);
        }
        let timer = WakeTimer::this_thread().map_err(|e| RuntimeError::Topic {
            topic: self.topic,
            reason: format!("wake timer: {e}"),
        })?;
        timer.arm(due_ns);
        let r = listener.blocking_wait(|_| woke = true);
        match r {
            Ok(_) => Ok(woke),
            // the timer's signal, a termination signal or a SIGCONT: the caller looks at the
            // clock and at the signal flag (iceoryx2's reports a signal only once)
            Err(ListenerWaitError::InterruptSignal) => Ok(woke),
            Err(e) => Err(topic_err(self.topic, "blocking_wait")(e)),
        }
    }
}

fn termination_requested() -> bool {
    crate::signals::termination_requested()
}
