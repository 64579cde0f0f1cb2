//! The messages of ddev-control's vehicle bus, encoded and decoded through the DBC layout.

use crate::dbc::{DbcLoadError, EncodeError, Layout, MessageLayout, SignalLayout};
use crate::e2e;

/// The DBC compiled into the binary (`configs/can/ddev.dbc`).
pub const DDEV_DBC: &str = include_str!("../../../../configs/can/ddev.dbc");

const WHEELS: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// The `VAL_` name of a signal's "signal not available" raw value.
pub const SNA: &str = "SNA";

/// A classic CAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    pub id: u32,
    pub extended: bool,
    pub data: [u8; 8],
}

#[derive(Debug, Clone)]
struct Cmd {
    id: u32,
    value: SignalLayout,
    enable: SignalLayout,
}

#[derive(Debug, Clone)]
struct Fb {
    id: u32,
    value: SignalLayout,
    speed: Option<SignalLayout>,
    fault: SignalLayout,
}

/// Encoder/decoder for the bus, resolved from the DBC at start-up.
#[derive(Debug, Clone)]
pub struct VehicleCodec {
    torque_cmd: [Cmd; 4],
    steering_cmd: Cmd,
    motor_fb: [Fb; 4],
    steering_fb: Fb,
    /// The sensors' messages (the IMU's, the steering-angle sensor's): not the actuators'.
    sensor_ids: [u32; 2],
}

fn signal(m: &MessageLayout, name: &str) -> Result<SignalLayout, DbcLoadError> {
    m.signal(name)
        .cloned()
        .ok_or_else(|| DbcLoadError::MissingSignal {
            message: m.name.clone(),
            signal: name.to_string(),
        })
}

fn e2e_signals(m: &MessageLayout) -> Result<(), DbcLoadError> {
    let counter = signal(m, "AliveCounter")?;
    let crc = signal(m, "CRC")?;
    // the E2E code writes byte 6 (counter, low nibble) and byte 7 (CRC)
    if counter.start_bit != 48 || counter.size != 4 || crc.start_bit != 56 || crc.size != 8 {
        return Err(DbcLoadError::MissingSignal {
            message: m.name.clone(),
            signal: "AliveCounter@48|4, CRC@56|8".into(),
        });
    }
    Ok(())
}

impl VehicleCodec {
    /// Resolve every message and signal the stack uses; an error names what is missing.
    pub fn new(layout: &Layout) -> Result<Self, DbcLoadError> {
        let cmd = |name: &str, value: &str| -> Result<Cmd, DbcLoadError> {
            let m = layout.message(name)?;
            e2e_signals(m)?;
            Ok(Cmd {
                id: m.id,
                value: signal(m, value)?,
                enable: signal(m, "Enable")?,
            })
        };
        let fb = |name: &str, value: &str, speed: bool| -> Result<Fb, DbcLoadError> {
            let m = layout.message(name)?;
            e2e_signals(m)?;
            Ok(Fb {
                id: m.id,
                value: signal(m, value)?,
                speed: if speed {
                    Some(signal(m, "WheelSpeed")?)
                } else {
                    None
                },
                fault: signal(m, "Fault")?,
            })
        };
        let t = |i: usize| cmd(&format!("HubMotorCmd_{}", WHEELS[i]), "TorqueCmd");
        let f = |i: usize| fb(&format!("HubMotorFb_{}", WHEELS[i]), "TorqueActual", true);
        Ok(Self {
            torque_cmd: [t(0)?, t(1)?, t(2)?, t(3)?],
            steering_cmd: cmd("SteeringCmd", "AngleCmd")?,
            motor_fb: [f(0)?, f(1)?, f(2)?, f(3)?],
            steering_fb: fb("SteeringFb", "AngleActual", false)?,
            sensor_ids: [
                layout.message("Imu")?.id,
                layout.message("SteeringAngleSensor")?.id,
            ],
        })
    }

    /// The codec of the compiled-in DBC.
    pub fn ddev() -> Result<Self, DbcLoadError> {
        Self::new(&Layout::parse(DDEV_DBC)?)
    }

    fn encode_cmd(
        c: &Cmd,
        value: f64,
        enable: bool,
        counter: u8,
        name: &'static str,
    ) -> Result<Frame, EncodeError> {
        let mut data = [0u8; 8];
        c.value.encode(&mut data, value, name)?;
        c.enable
            .encode(&mut data, f64::from(u8::from(enable)), "Enable")?;
        e2e::protect(c.id, &mut data, counter);
        Ok(Frame {
            id: c.id,
            extended: false,
            data,
        })
    }

    /// Hub-motor torque command of wheel `i` (FL, FR, RL, RR), N m.
    pub fn torque_cmd(
        &self,
        i: usize,
        torque_nm: f64,
        enable: bool,
        counter: u8,
    ) -> Result<Frame, EncodeError> {
        Self::encode_cmd(&self.torque_cmd[i], torque_nm, enable, counter, "TorqueCmd")
    }

    /// Steering (road-wheel angle) command, rad.
    pub fn steering_cmd(
        &self,
        angle_rad: f64,
        enable: bool,
        counter: u8,
    ) -> Result<Frame, EncodeError> {
        Self::encode_cmd(&self.steering_cmd, angle_rad, enable, counter, "AngleCmd")
    }

    /// Which torque command (wheel index) or steering command an id is.
    pub fn command_kind(&self, id: u32) -> Option<CommandKind> {
        if let Some(i) = self.torque_cmd.iter().position(|c| c.id == id) {
            return Some(CommandKind::Torque(i));
        }
        (self.steering_cmd.id == id).then_some(CommandKind::Steering)
    }

    /// Decode a command frame: (value in N m or rad, enable).
    pub fn decode_cmd(&self, frame: &Frame) -> Option<(CommandKind, f64, bool)> {
        let kind = self.command_kind(frame.id)?;
        let c = match kind {
            CommandKind::Torque(i) => &self.torque_cmd[i],
            CommandKind::Steering => &self.steering_cmd,
        };
        Some((
            kind,
            c.value.decode(&frame.data),
            c.enable.decode(&frame.data) > 0.5,
        ))
    }

    fn encode_fb(
        f: &Fb,
        value: f64,
        speed: f64,
        fault: bool,
        counter: u8,
        name: &'static str,
    ) -> Result<Frame, EncodeError> {
        let mut data = [0u8; 8];
        f.value.encode(&mut data, value, name)?;
        if let Some(s) = &f.speed {
            // no valid measurement (not finite, beyond the range): the DBC's SNA, if it has one
            match (s.encode(&mut data, speed, "WheelSpeed"), s.raw_named(SNA)) {
                (Err(_), Some(sna)) => s.encode_raw(&mut data, sna),
                (result, _) => result?,
            }
        }
        f.fault
            .encode(&mut data, f64::from(u8::from(fault)), "Fault")?;
        e2e::protect(f.id, &mut data, counter);
        Ok(Frame {
            id: f.id,
            extended: false,
            data,
        })
    }

    /// Hub-motor feedback of wheel `i`: actual torque, wheel speed, fault flag.
    pub fn motor_feedback(
        &self,
        i: usize,
        torque_nm: f64,
        speed_radps: f64,
        fault: bool,
        counter: u8,
    ) -> Result<Frame, EncodeError> {
        Self::encode_fb(
            &self.motor_fb[i],
            torque_nm,
            speed_radps,
            fault,
            counter,
            "TorqueActual",
        )
    }

    /// The wheel speed of a hub-motor feedback frame: (wheel, what it says).
    pub fn decode_wheel_speed(&self, frame: &Frame) -> Option<(usize, Measured)> {
        let i = self.motor_fb.iter().position(|f| f.id == frame.id)?;
        let s = self.motor_fb[i].speed.as_ref()?;
        Some((i, Measured::of(s, &frame.data)))
    }

    /// Decode a hub-motor feedback frame: (wheel, torque, speed, fault); the speed is NaN
    /// when the inverter sent SNA or a value beyond the DBC's range.
    pub fn decode_motor_feedback(&self, frame: &Frame) -> Option<(usize, f64, f64, bool)> {
        let i = self.motor_fb.iter().position(|f| f.id == frame.id)?;
        let f = &self.motor_fb[i];
        let speed = f.speed.as_ref().map_or(0.0, |s| {
            Measured::of(s, &frame.data).value().unwrap_or(f64::NAN)
        });
        Some((
            i,
            f.value.decode(&frame.data),
            speed,
            f.fault.decode(&frame.data) > 0.5,
        ))
    }

    /// Whether `id` is one of the sensors' messages (the bridge's sensor gateway reads them).
    pub fn is_sensor_frame(&self, id: u32) -> bool {
        self.sensor_ids.contains(&id)
    }

    /// Whether `id` is the steering ECU's feedback frame.
    pub fn is_steering_feedback(&self, id: u32) -> bool {
        self.steering_fb.id == id
    }

    /// Decode the steering feedback frame: (actual angle, fault).
    pub fn decode_steering_feedback(&self, frame: &Frame) -> Option<(f64, bool)> {
        let f = &self.steering_fb;
        (f.id == frame.id).then(|| {
            (
                f.value.decode(&frame.data),
                f.fault.decode(&frame.data) > 0.5,
            )
        })
    }

    /// Steering feedback: actual angle and fault flag.
    pub fn steering_feedback(
        &self,
        angle_rad: f64,
        fault: bool,
        counter: u8,
    ) -> Result<Frame, EncodeError> {
        Self::encode_fb(
            &self.steering_fb,
            angle_rad,
            0.0,
            fault,
            counter,
            "AngleActual",
        )
    }
}

/// A measured signal as a receiver reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measured {
    Value(f64),
    /// The sender's "signal not available" (its `VAL_` SNA).
    NotAvailable,
    /// Beyond the DBC's [min, max].
    OutOfRange,
}

impl Measured {
    pub fn of(s: &SignalLayout, data: &[u8; 8]) -> Self {
        if s.raw_named(SNA) == Some(s.decode_raw(data)) {
            return Measured::NotAvailable;
        }
        s.decode_in_range(data)
            .map_or(Measured::OutOfRange, Measured::Value)
    }

    pub fn value(self) -> Option<f64> {
        match self {
            Measured::Value(v) => Some(v),
            _ => None,
        }
    }
}

/// What a command frame commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKind {
    Torque(usize),
    Steering,
}
