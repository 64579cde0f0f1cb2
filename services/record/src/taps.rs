//! The recorder's taps: a subscriber on every topic of the run that the recorder does not
//! take tick by tick (sensors, CAN frames both ways, the actuators' status, every Health but
//! the bridge's), drained into the MCAP file each tick. Buffered (64 samples) so that a
//! tick's CAN frames all arrive; in lockstep the plant waits for the recorder's tick, so
//! nothing is dropped.

use ddev_runtime::{IoxNode, Sub};
use ddev_types::{Message, PayloadVisitor, Topic, visit_payload};

use crate::record_sink::RecordSink;

/// One topic's subscriber, drained into the recording.
pub trait Tap {
    fn drain_into(&self, out: &mut RecordSink) -> anyhow::Result<usize>;
}

struct TopicTap<T: Message> {
    topic: Topic<T>,
    sub: Sub<T>,
}

impl<T: Message> Tap for TopicTap<T> {
    fn drain_into(&self, out: &mut RecordSink) -> anyhow::Result<usize> {
        Ok(self.sub.drain(|m| out.write(&self.topic, m))?)
    }
}

/// A node, and whether the sensors' frames are on the bus (the gateway publishes them).
struct OpenTap<'a>(&'a IoxNode, bool);

impl PayloadVisitor for OpenTap<'_> {
    type Out = anyhow::Result<Box<dyn Tap>>;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Out {
        Ok(Box::new(TopicTap::<T> {
            topic,
            sub: Sub::open_drain_only(self.0, &topic.as_published(self.1), 64)?,
        }))
    }
}

/// Taps on every topic of the run but `taken` (the ones the recorder reads per tick), each
/// trusting its producer under the run's sensor link.
pub fn open(
    node: &IoxNode,
    taken: &[&str],
    sensors_on_bus: bool,
) -> anyhow::Result<Vec<Box<dyn Tap>>> {
    ddev_types::all_topics()
        .filter(|t| !taken.contains(&t.name))
        .filter_map(|t| visit_payload(t, OpenTap(node, sensors_on_bus)))
        .collect()
}

/// Drain every tap (a failed receive is the recorder's error, as for its own topics).
pub fn drain(taps: &[Box<dyn Tap>], out: &mut RecordSink) -> anyhow::Result<usize> {
    taps.iter().map(|t| t.drain_into(out)).sum()
}
