//! The bridge's side of one control tick, composed once: the ECUs' feedback frames of the
//! tick read into the bridge's view of the actuators ([`FeedbackMonitor`]), that view
//! followed by the transmit side ([`BridgeTx::follow_feedback`]), then the tick's command
//! through the safety rules and the DBC ([`BridgeTx::send`]). The CAN bridge node, `ddev sim`
//! and `ddev replay-can` all step this one piece, so they cannot drift apart.
//!
//! The vehicle's side of the same tick (the plant, its ECUs and sensors) is
//! `ddev_plant::VehicleSide`. The cut between the two is the bus itself: everything here
//! reads and writes frames only, which is what the bridge process does; the vehicle's half
//! needs the plant model, which the bridge process must not link. `ddev sim` composes the two
//! halves in one process in the order the processes of a lockstep run act.

use crate::bridge::{Bridge, BridgeCommand, BridgeConfig, BridgeOutput};
use crate::bus::{BridgeTx, TickFrames};
use crate::codec::{Frame, VehicleCodec};
use crate::feedback::{ActuatorStatus, FeedbackCounters, FeedbackMonitor};

/// What the bridge made of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeTick {
    /// Its view of the actuators after this tick's feedback (what it publishes before the
    /// frames, so that the allocator's next tick reads it).
    pub status: ActuatorStatus,
    /// The command as the safety rules let it out.
    pub out: BridgeOutput,
    /// The five command frames of the tick.
    pub frames: TickFrames,
}

/// The bridge: its receive side (the actuators' feedback) and its transmit side (safety
/// rules, DBC encoding).
#[derive(Debug, Clone)]
pub struct BridgeSide {
    tx: BridgeTx,
    feedback: FeedbackMonitor,
}

impl BridgeSide {
    /// The bridge with limits `cfg`; an ECU silent for more than `feedback_timeout_ticks`
    /// ticks counts as lost.
    pub fn new(cfg: BridgeConfig, codec: VehicleCodec, feedback_timeout_ticks: u32) -> Self {
        Self {
            tx: BridgeTx::new(cfg, codec.clone()),
            feedback: FeedbackMonitor::new(codec, feedback_timeout_ticks),
        }
    }

    /// One tick: the feedback frames that arrived for it (any number, any order), then `cmd`,
    /// this tick's command if one arrived in time.
    pub fn tick<'a>(
        &mut self,
        feedback: impl IntoIterator<Item = &'a Frame>,
        cmd: Option<&BridgeCommand>,
    ) -> BridgeTick {
        let status = self.feedback.receive(feedback);
        self.tx.follow_feedback(&status);
        let (out, frames) = self.tx.send(cmd, status.available);
        BridgeTick {
            status,
            out,
            frames,
        }
    }

    /// The safety rules' state and counters.
    pub fn bridge(&self) -> &Bridge {
        self.tx.bridge()
    }

    /// The feedback's counters (accepted, E2E errors, timeouts, faults).
    pub fn feedback_counters(&self) -> FeedbackCounters {
        self.feedback.counters()
    }
}
