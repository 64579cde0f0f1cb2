//! The bridge's receive side: the hub-motor inverters' and the steering ECU's feedback frames,
//! E2E-checked and decoded through the DBC, and which wheels the allocator may use.
//!
//! A wheel is unavailable when its inverter reports a fault (latched: a faulted inverter
//! needs a service action, here a restart of the bridge) or has been silent — no valid
//! feedback frame — for more than `timeout_ticks` ticks (it is available again once valid
//! frames return). An unavailable wheel gets zero torque with its enable bit cleared, and
//! the allocator re-allocates [F_x, M_z] on the others (eq. 30-33 with ū_i = 0).

use crate::codec::{Frame, VehicleCodec};
use crate::e2e::{E2eError, WatchedSenders};

/// What the bridge knows of the actuators after this tick's feedback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorStatus {
    /// Wheel i may be driven (FL, FR, RL, RR).
    pub available: [bool; 4],
    /// Inverter i reported a fault (latched).
    pub motor_fault: [bool; 4],
    /// No valid feedback from inverter i for more than the timeout.
    pub motor_silent: [bool; 4],
    /// Last valid feedback: actual torque, N m, and wheel speed, rad/s.
    pub torque_actual_nm: [f64; 4],
    pub wheel_speed_radps: [f64; 4],
    /// The steering ECU reported a fault, or was silent for more than the timeout.
    pub steering_fault: bool,
    pub steering_silent: bool,
    /// The steering ECU's last valid reported angle, rad (None until its first valid frame).
    pub steering_angle_rad: Option<f64>,
}

impl ActuatorStatus {
    /// The steering cannot be relied on: its ECU reported a fault or fell silent.
    pub fn steering_failed(&self) -> bool {
        self.steering_fault || self.steering_silent
    }

    /// The wire's steering flags: bit 0 fault reported, bit 1 silent.
    pub fn steering_flags(&self) -> u8 {
        u8::from(self.steering_fault) | (u8::from(self.steering_silent) << 1)
    }
}

impl Default for ActuatorStatus {
    fn default() -> Self {
        Self {
            available: [true; 4],
            motor_fault: [false; 4],
            motor_silent: [false; 4],
            torque_actual_nm: [0.0; 4],
            wheel_speed_radps: [0.0; 4],
            steering_fault: false,
            steering_silent: false,
            steering_angle_rad: None,
        }
    }
}

/// Bit i set = wheel i (FL, FR, RL, RR).
pub fn wheel_mask(flags: &[bool; 4]) -> u8 {
    flags
        .iter()
        .enumerate()
        .fold(0, |m, (i, f)| m | (u8::from(*f) << i))
}

/// Counters for Health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FeedbackCounters {
    pub accepted: u64,
    pub crc_errors: u64,
    pub counter_errors: u64,
    pub unknown_ids: u64,
    /// Times an ECU went silent (one per episode).
    pub timeouts: u64,
    /// Inverters that reported a fault (one per inverter, latched).
    pub motor_faults: u64,
}

/// The bridge's view of the actuators.
#[derive(Debug, Clone)]
pub struct FeedbackMonitor {
    codec: VehicleCodec,
    senders: WatchedSenders<5>,
    status: ActuatorStatus,
    counters: FeedbackCounters,
}

impl FeedbackMonitor {
    /// Every ECU counts as fresh at start-up; silence is a timeout after `timeout_ticks`.
    pub fn new(codec: VehicleCodec, timeout_ticks: u32) -> Self {
        Self {
            codec,
            senders: WatchedSenders::new(timeout_ticks),
            status: ActuatorStatus::default(),
            counters: FeedbackCounters::default(),
        }
    }

    pub fn counters(&self) -> FeedbackCounters {
        self.counters
    }

    pub fn status(&self) -> ActuatorStatus {
        self.status
    }

    /// Take the feedback frames of one tick (any number, any order; the bridge's own command
    /// ids are skipped, ids the DBC does not declare are counted as unknown and ignored).
    pub fn receive<'a>(&mut self, frames: impl IntoIterator<Item = &'a Frame>) -> ActuatorStatus {
        for f in frames {
            let slot = match self.codec.decode_motor_feedback(f) {
                Some((i, ..)) => i,
                None if self.codec.is_steering_feedback(f.id) => 4,
                // the bridge's own command frames (SocketCAN loops them back) and the sensors'
                // (the sensor gateway's): not the actuators' feedback
                None if self.codec.command_kind(f.id).is_some() => continue,
                None if self.codec.is_sensor_frame(f.id) => continue,
                None => {
                    self.counters.unknown_ids += 1;
                    continue;
                }
            };
            match self.senders.check(slot, f.id, &f.data) {
                Err(E2eError::Crc) => self.counters.crc_errors += 1,
                Err(E2eError::Counter { .. }) => self.counters.counter_errors += 1,
                Ok(()) => {
                    self.counters.accepted += 1;
                    self.take(slot, f);
                }
            }
        }
        self.counters.timeouts += self.senders.end_tick();
        let s = &mut self.status;
        s.steering_silent = self.senders.timed_out(4);
        for i in 0..4 {
            s.motor_silent[i] = self.senders.timed_out(i);
            s.available[i] = !s.motor_fault[i] && !s.motor_silent[i];
        }
        self.status
    }

    fn take(&mut self, slot: usize, f: &Frame) {
        if slot == 4 {
            if let Some((angle, fault)) = self.codec.decode_steering_feedback(f) {
                self.status.steering_fault |= fault;
                self.status.steering_angle_rad = angle.is_finite().then_some(angle);
            }
            return;
        }
        if let Some((i, torque, speed, fault)) = self.codec.decode_motor_feedback(f) {
            self.status.torque_actual_nm[i] = torque;
            if speed.is_finite() {
                self.status.wheel_speed_radps[i] = speed; // SNA: the last one stays
            }
            if fault && !self.status.motor_fault[i] {
                self.status.motor_fault[i] = true;
                self.counters.motor_faults += 1;
            }
        }
    }
}
