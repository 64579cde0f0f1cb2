//! The common header of every message: tick, simulated time and per-stage stamps.

use iceoryx2::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The points of the pipeline whose CLOCK_MONOTONIC stamps travel in [`Trace`], in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Stamp {
    StatePublished = 0,
    AmpcReceived,
    AmpcPublished,
    DycReceived,
    DycPublished,
    AllocatorReceived,
    AllocatorPublished,
    BridgeReceived,
    BridgeSent,
}

impl Stamp {
    /// Number of stamps in a [`Trace`].
    pub const COUNT: usize = 9;
    /// All stages in pipeline order.
    pub const ALL: [Stamp; Stamp::COUNT] = [
        Stamp::StatePublished,
        Stamp::AmpcReceived,
        Stamp::AmpcPublished,
        Stamp::DycReceived,
        Stamp::DycPublished,
        Stamp::AllocatorReceived,
        Stamp::AllocatorPublished,
        Stamp::BridgeReceived,
        Stamp::BridgeSent,
    ];
    /// Name used in traces and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Stamp::StatePublished => "state_published",
            Stamp::AmpcReceived => "ampc_received",
            Stamp::AmpcPublished => "ampc_published",
            Stamp::DycReceived => "dyc_received",
            Stamp::DycPublished => "dyc_published",
            Stamp::AllocatorReceived => "allocator_received",
            Stamp::AllocatorPublished => "allocator_published",
            Stamp::BridgeReceived => "bridge_received",
            Stamp::BridgeSent => "bridge_sent",
        }
    }
}

/// CLOCK_MONOTONIC stamps in ns, one per [`Stamp`]; 0 = not stamped yet. Each stage copies
/// the trace of its input and adds its own two stamps, so the bridge sees the whole cycle.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.Trace.v1")]
#[repr(C)]
pub struct Trace {
    pub stamps_ns: [u64; Stamp::COUNT],
}

impl Trace {
    /// Record `stage` at `now_ns`.
    pub fn stamp(&mut self, stage: Stamp, now_ns: u64) {
        self.stamps_ns[stage as usize] = now_ns;
    }
    /// The stamp of `stage`, if set.
    pub fn get(&self, stage: Stamp) -> Option<u64> {
        match self.stamps_ns[stage as usize] {
            0 => None,
            t => Some(t),
        }
    }
    /// Time from `from` to `to` in ns, when both are stamped and in order.
    pub fn span_ns(&self, from: Stamp, to: Stamp) -> Option<u64> {
        let (a, b) = (self.get(from)?, self.get(to)?);
        b.checked_sub(a)
    }
}

/// Header of every message: tick `seq` (k), simulated time, and the trace of the cycle.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.Header.v1")]
#[repr(C)]
pub struct Header {
    /// Control tick k; strictly increasing per publisher.
    pub seq: u64,
    /// Simulated (lockstep) or vehicle (realtime) time of tick k, ns.
    pub sim_time_ns: u64,
    pub trace: Trace,
}

impl Header {
    pub fn new(seq: u64, sim_time_ns: u64) -> Self {
        Self {
            seq,
            sim_time_ns,
            trace: Trace::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_spans_need_both_stamps_in_order() {
        let mut t = Trace::default();
        assert_eq!(t.span_ns(Stamp::StatePublished, Stamp::AmpcReceived), None);
        t.stamp(Stamp::StatePublished, 1_000);
        t.stamp(Stamp::AmpcReceived, 1_250);
        assert_eq!(
            t.span_ns(Stamp::StatePublished, Stamp::AmpcReceived),
            Some(250)
        );
        assert_eq!(t.span_ns(Stamp::AmpcReceived, Stamp::StatePublished), None);
        assert_eq!(Stamp::ALL.len(), Stamp::COUNT);
        for (i, s) in Stamp::ALL.iter().enumerate() {
            assert_eq!(*s as usize, i);
        }
    }
}
