//! Both ends of the vehicle bus: the bridge's transmit side (safety rules, then DBC encoding
//! with alive counter and CRC) and the vehicle's receive side — the hub-motor inverters and
//! the steering ECU as real ones behave (E2E check, own timeout → zero torque, steering held).
//! `ddev sim` and the multi-process run both send every command through these, so both see
//! the same quantisation and the same safety reactions.

use crate::bridge::{Bridge, BridgeCommand, BridgeConfig, BridgeOutput};
use crate::codec::{CommandKind, Frame, VehicleCodec};
use crate::e2e::WatchedSenders;
use ddev_vehicle::SteeringFailure;

/// Frames of one tick: four torque commands, then the steering command.
pub type TickFrames = [Frame; 5];

/// How many ticks a (re)started bridge that reads the ECUs' feedback holds its first command
/// (safe state: zero torque, steering disabled, which the steering ECU holds) until the
/// steering ECU has reported the wheel's angle; then the limiter starts there. A silent ECU
/// does not hold the bridge longer than this.
pub const WAIT_FOR_WHEEL_TICKS: u32 = 5;

/// The bridge's transmit side.
#[derive(Debug, Clone)]
pub struct BridgeTx {
    bridge: Bridge,
    codec: VehicleCodec,
    counter: u8,
    /// [`BridgeTx::follow_feedback`] is in use: the first command waits for the wheel's angle.
    reads_feedback: bool,
    wheel_known: bool,
    waited: u32,
}

impl BridgeTx {
    pub fn new(cfg: BridgeConfig, codec: VehicleCodec) -> Self {
        Self {
            bridge: Bridge::new(cfg, 0.0),
            codec,
            counter: 0,
            reads_feedback: false,
            wheel_known: false,
            waited: 0,
        }
    }

    pub fn bridge(&self) -> &Bridge {
        &self.bridge
    }

    /// Take this tick's view of the actuators before sending: until the first command the
    /// steering is held where the ECU reports the wheel ([`Bridge::start_steering_from`]), so
    /// a restarted bridge never steps it back to 0 rad.
    /// Until then the first command waits (at most [`WAIT_FOR_WHEEL_TICKS`]) for the angle.
    pub fn follow_feedback(&mut self, found: &crate::ActuatorStatus) {
        self.reads_feedback = true;
        if let (false, Some(angle)) = (self.bridge.started(), found.steering_angle_rad) {
            self.bridge.start_steering_from(angle);
            self.wheel_known = true;
        }
    }

    /// Apply the safety rules to this tick's command (if one arrived) and encode the frames;
    /// a wheel not `available` gets zero torque with its enable bit cleared.
    /// A value the DBC cannot carry is impossible after the bridge's limits; should it happen,
    /// that frame goes out as zero torque (or held steering) with the enable bit cleared.
    pub fn send(
        &mut self,
        cmd: Option<&BridgeCommand>,
        available: [bool; 4],
    ) -> (BridgeOutput, TickFrames) {
        // a bridge that reads feedback takes no first command before it knows the wheel
        let hold = self.reads_feedback
            && !self.bridge.started()
            && !self.wheel_known
            && self.waited < WAIT_FOR_WHEEL_TICKS;
        if hold {
            self.waited += 1;
        }
        let out = self.bridge.tick_on(cmd.filter(|_| !hold), available);
        let c = self.counter;
        self.counter = (self.counter + 1) & 0x0F;
        let enable = !out.safe_state;
        let torque = |i: usize| {
            self.codec
                .torque_cmd(i, out.torque_nm[i], enable && available[i], c)
                .or_else(|_| self.codec.torque_cmd(i, 0.0, false, c))
        };
        let steer = self
            .codec
            .steering_cmd(out.delta_rad, enable, c)
            .or_else(|_| self.codec.steering_cmd(0.0, false, c));
        let blank = Frame {
            id: 0,
            extended: false,
            data: [0; 8],
        };
        let frames = [
            torque(0).unwrap_or(blank),
            torque(1).unwrap_or(blank),
            torque(2).unwrap_or(blank),
            torque(3).unwrap_or(blank),
            steer.unwrap_or(blank),
        ];
        (out, frames)
    }
}

/// Feedback frames of one tick: four inverters, then the steering ECU; `None` = silent.
pub type FeedbackFrames = [Option<Frame>; 5];

/// Faults of the emulated vehicle side (a scenario's `[[faults]]`).
pub type EcuFaults = ddev_vehicle::ActuatorFaults;

/// Counters of the vehicle side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EcuCounters {
    pub accepted: u64,
    pub e2e_errors: u64,
    pub unknown_ids: u64,
    pub timeouts: u64,
}

/// The emulated inverters and steering ECU.
#[derive(Debug, Clone)]
pub struct Ecus {
    codec: VehicleCodec,
    senders: WatchedSenders<5>,
    torque_nm: [f64; 4],
    delta_rad: f64,
    counters: EcuCounters,
    faults: EcuFaults,
    fb_counter: u8,
    /// The actual road-wheel angle of the last [`Ecus::feedback`] (a jammed actuator holds it).
    delta_actual_rad: f64,
}

impl Ecus {
    /// ECUs that zero their torque after `timeout_ticks` ticks without a valid frame.
    pub fn new(codec: VehicleCodec, timeout_ticks: u32) -> Self {
        Self {
            codec,
            senders: WatchedSenders::new(timeout_ticks),
            torque_nm: [0.0; 4],
            delta_rad: 0.0,
            counters: EcuCounters::default(),
            faults: EcuFaults::default(),
            fb_counter: 0,
            delta_actual_rad: 0.0,
        }
    }

    /// Apply the faults of this moment (from the scenario's schedule).
    pub fn set_faults(&mut self, faults: EcuFaults) {
        self.faults = faults;
    }

    /// The steering actuator has lost its torque: the front wheels castor, the caller sets
    /// the angle they take ([`Ecus::receive`] returns the held one).
    pub fn steering_is_free(&self) -> bool {
        self.faults.steering == Some(SteeringFailure::Free)
    }

    /// The feedback frames the ECUs send this tick: actual torque, wheel speed and fault of
    /// each inverter, the actual steering angle. A value the DBC cannot carry leaves its
    /// frame out (the bridge then sees that ECU silent).
    pub fn feedback(
        &mut self,
        torque_actual_nm: [f64; 4],
        wheel_speed_radps: [f64; 4],
        delta_actual_rad: f64,
    ) -> FeedbackFrames {
        let c = self.fb_counter;
        self.fb_counter = (c + 1) & 0x0F;
        self.delta_actual_rad = delta_actual_rad;
        let (codec, faults) = (&self.codec, self.faults);
        let motor = |i: usize| {
            (!faults.silent_inverter[i])
                .then(|| {
                    codec
                        .motor_feedback(
                            i,
                            torque_actual_nm[i],
                            wheel_speed_radps[i],
                            faults.motor[i],
                            c,
                        )
                        .ok()
                })
                .flatten()
        };
        [
            motor(0),
            motor(1),
            motor(2),
            motor(3),
            match faults.steering {
                Some(SteeringFailure::Silent) => None,
                failed => codec
                    .steering_feedback(delta_actual_rad, failed.is_some(), c)
                    .ok(),
            },
        ]
    }

    pub fn counters(&self) -> EcuCounters {
        self.counters
    }

    /// Take this tick's frames (any number, any order); returns the torques and the steering
    /// angle the actuators now follow.
    pub fn receive(&mut self, frames: &[Frame]) -> ([f64; 4], f64) {
        for f in frames {
            let Some((kind, value, enable)) = self.codec.decode_cmd(f) else {
                self.counters.unknown_ids += 1;
                continue;
            };
            let slot = match kind {
                CommandKind::Torque(i) => i,
                CommandKind::Steering => 4,
            };
            let mut data = f.data;
            if slot < 4 && self.faults.bad_crc[slot] {
                data[7] ^= 0x5A; // the fault: the frame is damaged on its way
            }
            if self.senders.check(slot, f.id, &data).is_err() {
                self.counters.e2e_errors += 1;
                continue;
            }
            self.counters.accepted += 1;
            match kind {
                CommandKind::Torque(i) => self.torque_nm[i] = if enable { value } else { 0.0 },
                CommandKind::Steering => {
                    if enable && self.faults.steering.is_none() {
                        self.delta_rad = value;
                    }
                }
            }
        }
        self.counters.timeouts += self.senders.end_tick();
        for (i, t) in self.torque_nm.iter_mut().enumerate() {
            if self.senders.timed_out(i) {
                *t = 0.0; // inverter timeout; the steering ECU holds
            }
        }
        for (t, failed) in self.torque_nm.iter_mut().zip(self.faults.motor) {
            if failed {
                *t = 0.0; // a failed inverter drives nothing
            }
        }
        if self.faults.steering.is_some() {
            // a failed actuator follows no command: it holds where the wheel is
            self.delta_rad = self.delta_actual_rad;
        }
        (self.torque_nm, self.delta_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::BridgeConfig;

    fn cfg() -> BridgeConfig {
        BridgeConfig {
            t_max_nm: 500.0,
            torque_rate_max_nmps: 50_000.0,
            delta_max_rad: 0.5,
            delta_rate_max_radps: 1.0,
            stale_ticks: 3,
            period_s: 0.01,
        }
    }

    #[test]
    fn commands_cross_the_bus_quantised_and_checked() {
        let codec = VehicleCodec::ddev().unwrap();
        let mut tx = BridgeTx::new(cfg(), codec.clone());
        let mut ecus = Ecus::new(codec, 3);
        let mut last = ([0.0; 4], 0.0);
        for seq in 1..=5 {
            let cmd = BridgeCommand {
                seq,
                torque_nm: [123.44, -50.0, 0.0, 499.97],
                delta_rad: 0.001 * seq as f64,
            };
            let (_, frames) = tx.send(Some(&cmd), [true; 4]);
            last = ecus.receive(&frames);
        }
        assert_eq!(
            last.0,
            [123.4, -50.0, 0.0, 500.0],
            "0.1 N m steps of the DBC"
        );
        assert!((last.1 - 0.005).abs() < 1e-12);
        assert_eq!(ecus.counters().e2e_errors, 0);
        // a corrupted frame is dropped; four missing ticks in a row zero the inverter
        let (_, mut frames) = tx.send(
            Some(&BridgeCommand {
                seq: 6,
                torque_nm: [200.0; 4],
                delta_rad: 0.0,
            }),
            [true; 4],
        );
        frames[0].data[0] ^= 1;
        let (t, _) = ecus.receive(&frames);
        assert_eq!(t[0], 123.4, "kept the last good value");
        assert_eq!(ecus.counters().e2e_errors, 1);
        for _ in 0..3 {
            ecus.receive(&[]);
        }
        let (t, d) = ecus.receive(&[]);
        assert_eq!(t, [0.0; 4]);
        assert!(d.abs() < 1e-12 || (d - 0.0).abs() < 1e-12);
        assert!(ecus.counters().timeouts >= 4);
    }
}
