//! The replay's ports, typed by each topic's payload: publishers of the node's inputs (the
//! recorded JSON decoded and validated first: a recording is input like any other) and
//! subscribers of its outputs (each compared with the recorded message of the same tick).

use std::time::Duration;

use ddev_runtime::{IoxNode, LOCKSTEP_TIMEOUT, Pub, Sub};
use ddev_stack::RunSpec;
use ddev_types::{Message, NodeId, PayloadVisitor, Topic, TopicInfo, visit_payload};
use serde_json::Value;

/// A topic the node reads: the replay publishes its recorded messages.
pub trait Input {
    fn topic(&self) -> &TopicInfo;
    /// Whether its producer is downstream of the node (the bridge's actuator status for the
    /// estimator, DYC and allocator): tick k's comes after the node's tick k, as in the run.
    fn after_output(&self) -> bool;
    /// Until the node has subscribed.
    fn wait_for_node(&self) -> anyhow::Result<()>;
    /// Publish one tick's recorded messages; returns how many failed validation (and were
    /// not published).
    fn publish(&self, recorded: Vec<&[u8]>) -> anyhow::Result<u64>;
}

/// A topic the node writes: the replay compares it with the recording, tick by tick.
pub trait Output {
    fn topic(&self) -> &TopicInfo;
    fn take(&mut self, k: u64, recorded: Option<&[u8]>, timeout: Duration) -> anyhow::Result<()>;
    fn comparison(&self) -> &Comparison;
}

/// How the node's messages compare with the recorded ones.
#[derive(Default)]
pub struct Comparison {
    pub compared: u64,
    pub identical: u64,
    /// Ticks the node published nothing for (or the recording has nothing of).
    pub missing: u64,
    /// The largest difference of a numeric field: (field, |Δ|, tick).
    pub largest: Option<(String, f64, u64)>,
}

struct InputPort<T: Message> {
    topic: Topic<T>,
    port: Pub<T>,
    after_output: bool,
}

impl<T: Message> Input for InputPort<T> {
    fn topic(&self) -> &TopicInfo {
        &self.topic
    }
    fn after_output(&self) -> bool {
        self.after_output
    }
    fn wait_for_node(&self) -> anyhow::Result<()> {
        Ok(self.port.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?)
    }
    fn publish(&self, recorded: Vec<&[u8]>) -> anyhow::Result<u64> {
        let mut invalid = 0;
        for json in recorded {
            match serde_json::from_slice::<T>(json) {
                Ok(m) if m.check().is_ok() => {
                    self.port.send(m)?;
                }
                _ => invalid += 1,
            }
        }
        Ok(invalid)
    }
}

struct OutputPort<T: Message> {
    topic: Topic<T>,
    port: Sub<T>,
    comparison: Comparison,
}

impl<T: Message> Output for OutputPort<T> {
    fn topic(&self) -> &TopicInfo {
        &self.topic
    }
    fn comparison(&self) -> &Comparison {
        &self.comparison
    }
    fn take(&mut self, k: u64, recorded: Option<&[u8]>, timeout: Duration) -> anyhow::Result<()> {
        let got = self.port.take_seq(k, timeout)?;
        let want = recorded.and_then(|j| serde_json::from_slice::<Value>(j).ok());
        let (Some(got), Some(mut want)) = (got, want) else {
            self.comparison.missing += 1;
            return Ok(());
        };
        let mut got = serde_json::to_value(got)?;
        // the clock stamps of the trace are the one thing a replay cannot reproduce
        for v in [&mut got, &mut want] {
            if let Some(h) = v.get_mut("header").and_then(Value::as_object_mut) {
                h.remove("trace");
            }
        }
        let c = &mut self.comparison;
        c.compared += 1;
        if got == want {
            c.identical += 1;
            return Ok(());
        }
        let mut largest = c.largest.take();
        largest_difference("", &got, &want, k, &mut largest);
        c.largest = largest;
        Ok(())
    }
}

/// The largest |Δ| between the numeric leaves of `a` and `b` (and a field of different
/// shape counts as infinitely different).
fn largest_difference(
    path: &str,
    a: &Value,
    b: &Value,
    k: u64,
    largest: &mut Option<(String, f64, u64)>,
) {
    fn note(largest: &mut Option<(String, f64, u64)>, path: &str, d: f64, k: u64) {
        if largest.as_ref().is_none_or(|(_, m, _)| d > *m) {
            *largest = Some((path.trim_start_matches('.').to_string(), d, k));
        }
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (key, va) in x {
                match y.get(key) {
                    Some(vb) => largest_difference(&format!("{path}.{key}"), va, vb, k, largest),
                    None => note(largest, path, f64::INFINITY, k),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                largest_difference(&format!("{path}[{i}]"), va, vb, k, largest);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let d = (x.as_f64().unwrap_or(f64::NAN) - y.as_f64().unwrap_or(f64::NAN)).abs();
            if d > 0.0 || d.is_nan() {
                note(largest, path, if d.is_nan() { f64::INFINITY } else { d }, k);
            }
        }
        _ if a != b => note(largest, path, f64::INFINITY, k),
        _ => {}
    }
}

struct OpenInput<'a>(&'a IoxNode, NodeId);
impl PayloadVisitor for OpenInput<'_> {
    type Out = anyhow::Result<Box<dyn Input>>;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Out {
        Ok(Box::new(InputPort::<T> {
            topic,
            port: Pub::open(self.0, &topic)?,
            after_output: pipeline_position(topic.producer) > pipeline_position(self.1),
        }))
    }
}

/// Where a process is in a tick's pipeline: the plant first, the bridge last.
fn pipeline_position(n: NodeId) -> usize {
    let from_end = NodeId::PROCESSES.iter().position(|p| *p == n);
    NodeId::PROCESSES.len() - from_end.unwrap_or(0)
}

struct OpenOutput<'a>(&'a IoxNode);
impl PayloadVisitor for OpenOutput<'_> {
    type Out = anyhow::Result<Box<dyn Output>>;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Out {
        Ok(Box::new(OutputPort::<T> {
            topic,
            port: Sub::open_buffered(self.0, &topic, 64)?,
            comparison: Comparison::default(),
        }))
    }
}

/// Publishers of every topic `node` reads in this run (its state source's state included),
/// its `trigger` last.
pub fn inputs(
    iox: &IoxNode,
    spec: &RunSpec,
    node: NodeId,
    trigger: TopicInfo,
) -> anyhow::Result<Vec<Box<dyn Input>>> {
    let mut read: Vec<&'static TopicInfo> = ddev_types::TOPICS
        .iter()
        .filter(|t| t.readers(spec.estimating()).contains(&node))
        .collect();
    read.sort_by_key(|t| t.name == trigger.name);
    read.into_iter()
        .filter_map(|t| visit_payload(t, OpenInput(iox, node)))
        .collect()
}

/// Subscribers of every control topic `node` produces (the recorded ones: its debug topic
/// holds its own step time, which no replay reproduces).
pub fn outputs(iox: &IoxNode, node: NodeId) -> anyhow::Result<Vec<Box<dyn Output>>> {
    ddev_types::TOPICS
        .iter()
        .filter(|t| t.producer == node && t.recorded)
        .filter_map(|t| visit_payload(t, OpenOutput(iox)))
        .collect()
}
