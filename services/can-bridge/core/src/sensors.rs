//! The vehicle's sensors on the bus: the IMU's and the steering-angle sensor's frames and the
//! inverters' wheel speeds (their feedback frames' `WheelSpeed`, from the motors' resolvers),
//! as the sensor ECUs send them ([`SensorEcus`]: the HIL emulator, `ddev sim`) and as the
//! bridge's sensor gateway checks and decodes them for the estimator ([`SensorGateway`]).
//! Both read the DBC; a lockstep run and `ddev sim` go through the same two, so both see the
//! same quantisation, ranges and status handling.
//!
//! A frame the gateway refuses — bad CRC or alive counter, a wrong length, late (of an earlier
//! tick), a value beyond the DBC's range, a status other than Valid, a wheel speed sent as
//! SNA — is counted for its message and its readings are not published.

use ddev_vehicle::sensors::{ImuReading, SensorFrame, SteeringReading, WheelSpeedReading};

use crate::codec::{Frame, Measured, VehicleCodec};
use crate::dbc::{DbcLoadError, Layout, MessageLayout, SignalLayout};
use crate::e2e::{self, E2eError, WatchedSenders};

/// The messages the gateway reads, in its slot order: the four inverters' feedback (their
/// wheel speeds), the IMU, the steering-angle sensor.
pub const SENSOR_MESSAGES: [&str; 6] = [
    "HubMotorFb_FL",
    "HubMotorFb_FR",
    "HubMotorFb_RL",
    "HubMotorFb_RR",
    "Imu",
    "SteeringAngleSensor",
];
const IMU: usize = 4;
const SAS: usize = 5;

/// A sensor message's `Status` values, by their `VAL_` names.
#[derive(Debug, Clone, Copy)]
struct StatusValues {
    valid: i64,
    fault: i64,
    invalid: i64,
}

#[derive(Debug, Clone)]
struct SensorMessage {
    id: u32,
    /// The measured signals, in the order of the readings.
    values: Vec<SignalLayout>,
    status: SignalLayout,
    states: StatusValues,
}

impl SensorMessage {
    fn new(m: &MessageLayout, names: &[&str]) -> Result<Self, DbcLoadError> {
        let missing = |signal: &str| DbcLoadError::MissingSignal {
            message: m.name.clone(),
            signal: signal.to_string(),
        };
        let signal = |n: &str| m.signal(n).cloned().ok_or_else(|| missing(n));
        let status = signal("Status")?;
        let state = |n: &str| {
            status
                .raw_named(n)
                .ok_or_else(|| missing(&format!("Status value {n}")))
        };
        let states = StatusValues {
            valid: state("Valid")?,
            fault: state("Fault")?,
            invalid: state("Invalid")?,
        };
        Ok(Self {
            id: m.id,
            values: names.iter().map(|n| signal(n)).collect::<Result<_, _>>()?,
            status,
            states,
        })
    }

    /// The frame: the values with status Valid; Fault when one cannot be carried (not finite,
    /// beyond the range: a real sensor saturates and says so); Invalid without a measurement.
    fn encode(&self, values: Option<&[f64]>, counter: u8) -> Frame {
        let mut data = [0u8; 8];
        let status = match values {
            None => self.states.invalid,
            Some(v) => {
                let ok = (self.values.iter().zip(v))
                    .all(|(s, x)| s.encode(&mut data, *x, "value").is_ok());
                if ok {
                    self.states.valid
                } else {
                    data = [0u8; 8];
                    self.states.fault
                }
            }
        };
        self.status.encode_raw(&mut data, status);
        e2e::protect(self.id, &mut data, counter);
        Frame {
            id: self.id,
            extended: false,
            data,
        }
    }

    fn decode(&self, data: &[u8; 8]) -> Result<[f64; 3], Refused> {
        if self.status.decode_raw(data) != self.states.valid {
            return Err(Refused::NotValid);
        }
        let mut v = [0.0; 3];
        for (x, s) in v.iter_mut().zip(&self.values) {
            *x = s.decode_in_range(data).ok_or(Refused::OutOfRange)?;
        }
        Ok(v)
    }
}

/// The IMU's and the steering-angle sensor's layouts, resolved from the DBC at start-up.
#[derive(Debug, Clone)]
pub struct SensorCodec {
    imu: SensorMessage,
    sas: SensorMessage,
}

impl SensorCodec {
    pub fn new(layout: &Layout) -> Result<Self, DbcLoadError> {
        Ok(Self {
            imu: SensorMessage::new(layout.message("Imu")?, &["AccelX", "AccelY", "YawRate"])?,
            sas: SensorMessage::new(
                layout.message("SteeringAngleSensor")?,
                &["Angle", "AngleRate"],
            )?,
        })
    }

    /// The codec of the compiled-in DBC.
    pub fn ddev() -> Result<Self, DbcLoadError> {
        Self::new(&Layout::parse(crate::DDEV_DBC)?)
    }
}

/// The wheel speeds the inverters send this tick (their `WheelSpeed`): with the sensors on
/// the bus (`reading` given) the wheel-speed sensors' reading, NaN (sent as SNA) when it has
/// none; otherwise the wheels' true speeds.
pub fn wheel_speeds_sent(reading: Option<&SensorFrame>, truth: [f64; 4]) -> [f64; 4] {
    match reading {
        Some(f) => f.wheels.map_or([f64::NAN; 4], |w| w.omega_radps),
        None => truth,
    }
}

/// The vehicle's sensor ECUs: what the IMU and the steering-angle sensor send of a tick's
/// readings, each with its own alive counter.
#[derive(Debug, Clone)]
pub struct SensorEcus {
    codec: SensorCodec,
    counters: [u8; 2],
    last_angle_rad: Option<f64>,
    period_s: f64,
}

impl SensorEcus {
    pub fn new(codec: SensorCodec, period_s: f64) -> Self {
        Self {
            codec,
            counters: [0; 2],
            last_angle_rad: None,
            period_s,
        }
    }

    fn count(&mut self, i: usize) -> u8 {
        let c = self.counters[i];
        self.counters[i] = (c + 1) & 0x0F;
        c
    }

    /// The frames of a tick: the steering-angle sensor's (when it measured), then the IMU's,
    /// last: the gateway closes a tick on it. A stopped IMU sends nothing in real time; in
    /// lockstep it sends status Invalid, so the run goes on tick by tick.
    pub fn frames(&mut self, f: &SensorFrame, lockstep: bool) -> [Option<Frame>; 2] {
        let sas = f.steering.map(|s| {
            // the rate saturates at its range, as a rate signal does
            let r = &self.codec.sas.values[1];
            let rate = self
                .last_angle_rad
                .map_or(0.0, |a| (s.delta_rad - a) / self.period_s);
            let rate = if rate.is_finite() {
                rate.clamp(r.min, r.max)
            } else {
                0.0
            };
            self.last_angle_rad = Some(s.delta_rad).filter(|a| a.is_finite());
            let c = self.count(1);
            self.codec.sas.encode(Some(&[s.delta_rad, rate]), c)
        });
        let imu = (f.imu.is_some() || lockstep).then(|| {
            let v = f.imu.map(|i| [i.ax_mps2, i.ay_mps2, i.yaw_rate_radps]);
            let c = self.count(0);
            self.codec.imu.encode(v.as_ref().map(|v| &v[..]), c)
        });
        [sas, imu]
    }
}

/// Why the gateway refused a frame's readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refused {
    NotValid,
    OutOfRange,
}

/// What the gateway counted of one message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MessageCounters {
    pub accepted: u64,
    pub crc_errors: u64,
    pub counter_errors: u64,
    pub wrong_length: u64,
    /// Frames of an earlier tick, arrived after their tick was closed.
    pub late: u64,
    pub out_of_range: u64,
    /// Status other than Valid, or a wheel speed sent as SNA.
    pub not_valid: u64,
    /// Times the message fell silent for more than the timeout (one per episode).
    pub timeouts: u64,
}

/// The bridge's sensor gateway: E2E check, range and status check, decoding.
#[derive(Debug, Clone)]
pub struct SensorGateway {
    vehicle: VehicleCodec,
    codec: SensorCodec,
    senders: WatchedSenders<6>,
    counters: [MessageCounters; 6],
}

impl SensorGateway {
    /// A message silent for more than `timeout_ticks` closed ticks counts a timeout.
    pub fn new(vehicle: VehicleCodec, codec: SensorCodec, timeout_ticks: u32) -> Self {
        Self {
            vehicle,
            codec,
            senders: WatchedSenders::new(timeout_ticks),
            counters: [MessageCounters::default(); 6],
        }
    }

    fn slot(&self, id: u32) -> Option<usize> {
        if id == self.codec.imu.id {
            return Some(IMU);
        }
        if id == self.codec.sas.id {
            return Some(SAS);
        }
        self.vehicle
            .decode_wheel_speed(&Frame {
                id,
                extended: false,
                data: [0; 8],
            })
            .map(|(i, _)| i)
    }

    /// Whether `id` is the IMU's frame (the last of a tick).
    pub fn is_imu(&self, id: u32) -> bool {
        id == self.codec.imu.id
    }

    /// Whether the gateway reads frames of this id.
    pub fn reads(&self, id: u32) -> bool {
        self.slot(id).is_some()
    }

    /// Whether a frame of one of its ids is worth keeping for the tick: its CRC holds. One
    /// whose CRC fails is counted now (and never kept, so that a flood of garbage cannot
    /// crowd the tick's real frames out); frames of other ids pass.
    pub fn screen(&mut self, f: &Frame) -> bool {
        let Some(i) = self.slot(f.id) else {
            return true;
        };
        let ok = crate::e2e::frame_crc(f.id, &f.data) == f.data[7];
        self.counters[i].crc_errors += u64::from(!ok);
        ok
    }

    /// A frame of an earlier tick than the one being read: counted, not used.
    pub fn late(&mut self, id: u32) {
        if let Some(i) = self.slot(id) {
            self.counters[i].late += 1;
        }
    }

    /// A frame of one of its ids that is not 8 bytes long: counted, not used.
    pub fn wrong_length(&mut self, id: u32) {
        if let Some(i) = self.slot(id) {
            self.counters[i].wrong_length += 1;
        }
    }

    pub fn counters(&self) -> [MessageCounters; 6] {
        self.counters
    }

    /// Read the frames of one tick (any order; ids it does not read are skipped) and close
    /// the tick. The readings are those of valid frames; the wheel speeds only when all four
    /// are. The frame's `t_s` and `gnss` are the caller's.
    pub fn receive<'a>(&mut self, frames: impl IntoIterator<Item = &'a Frame>) -> SensorFrame {
        let mut out = SensorFrame::default();
        let mut wheels = [None; 4];
        for f in frames {
            let Some(i) = self.slot(f.id) else { continue };
            let v = match self.senders.check(i, f.id, &f.data) {
                Err(E2eError::Crc) => {
                    self.counters[i].crc_errors += 1;
                    continue;
                }
                Err(E2eError::Counter { .. }) => {
                    self.counters[i].counter_errors += 1;
                    continue;
                }
                Ok(()) => match self.values(i, f) {
                    Ok(v) => v,
                    Err(r) => {
                        self.refused(i, r);
                        continue;
                    }
                },
            };
            self.counters[i].accepted += 1;
            match i {
                IMU => {
                    out.imu = Some(ImuReading {
                        ax_mps2: v[0],
                        ay_mps2: v[1],
                        yaw_rate_radps: v[2],
                    })
                }
                SAS => out.steering = Some(SteeringReading { delta_rad: v[0] }),
                w => wheels[w] = Some(v[0]),
            }
        }
        if let [Some(a), Some(b), Some(c), Some(d)] = wheels {
            out.wheels = Some(WheelSpeedReading {
                omega_radps: [a, b, c, d],
            });
        }
        let before: [bool; 6] = std::array::from_fn(|i| self.senders.timed_out(i));
        self.senders.end_tick();
        for (i, was) in before.into_iter().enumerate() {
            self.counters[i].timeouts += u64::from(!was && self.senders.timed_out(i));
        }
        out
    }

    fn refused(&mut self, i: usize, r: Refused) {
        match r {
            Refused::NotValid => self.counters[i].not_valid += 1,
            Refused::OutOfRange => self.counters[i].out_of_range += 1,
        }
    }

    fn values(&self, i: usize, f: &Frame) -> Result<[f64; 3], Refused> {
        match i {
            IMU => self.codec.imu.decode(&f.data),
            SAS => self.codec.sas.decode(&f.data),
            _ => match self.vehicle.decode_wheel_speed(f).map(|(_, m)| m) {
                Some(Measured::Value(v)) => Ok([v; 3]),
                Some(Measured::OutOfRange) => Err(Refused::OutOfRange),
                _ => Err(Refused::NotValid),
            },
        }
    }
}

/// The instant of a tick as the bus side knows it: the tick's header time, ns.
pub fn tick_time_s(sim_time_ns: u64) -> f64 {
    sim_time_ns as f64 * 1e-9
}

/// The header time of an instant, ns (as the plant stamps its tick).
pub fn header_time_ns(t_s: f64) -> u64 {
    (t_s * 1e9).round() as u64
}

/// One tick's readings `f` as the gateway reads them back from the bus: the inverters'
/// `feedback` (sent with [`wheel_speeds_sent`]) and the sensor ECUs' frames `sent` of the
/// same readings ([`SensorEcus::frames`]). What the estimator gets over the bus in `ddev sim`;
/// the multi-process run does the same across its processes. The GNSS fix is not on the bus;
/// it passes as it is.
pub fn over_the_bus(
    gateway: &mut SensorGateway,
    f: &SensorFrame,
    feedback: &[Option<Frame>],
    sent: &[Option<Frame>],
) -> SensorFrame {
    let frames = feedback.iter().chain(sent).flatten();
    SensorFrame {
        t_s: tick_time_s(header_time_ns(f.t_s)),
        gnss: f.gnss,
        ..gateway.receive(frames)
    }
}
