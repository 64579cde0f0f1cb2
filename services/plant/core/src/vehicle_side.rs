//! The vehicle's side of one control tick, composed once: the vehicle model's outputs with
//! the commands it holds; the scenario's actuator faults of that instant given to the ECUs;
//! the sensors' reading; the inverters' and steering ECU's feedback frames and, with the
//! sensors on the bus, the IMU's and steering-angle sensor's frames ([`VehicleSide::sense`]).
//! Then the tick's command frames decoded as the ECUs would, the steering's target set, and
//! the model integrated to the next tick ([`VehicleSide::actuate`]). The plant node and
//! `ddev sim` both step this one piece.
//!
//! Why the cut is here and not one piece for the whole vehicle-and-bus tick: the bridge
//! process runs the other end of the bus (`ddev_can::BridgeSide`) and must not link the
//! plant, while this half cannot do without it; the bus between them carries only frames.
//! The ECU emulation itself stays in `ddev_can` (it is the DBC's other end, and the bus tests
//! drive it without a plant); this piece only fixes the order in which the plant, the fault
//! schedule, the sensors and the ECUs act within a tick. Pure and deterministic: no clock,
//! I/O or logging, and neither call allocates (but an external model's error message).

use ddev_can::{Ecus, FeedbackFrames, Frame, SensorEcus, wheel_speeds_sent};
use ddev_vehicle::SensorFrame;

use crate::scenario::faults_at;
use crate::{Commands, FaultSpec, PlantOutputs, SensorModel, VehicleModel};

/// What the vehicle puts out at the start of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleTick {
    /// The model's outputs now, with the commands about to act.
    pub plant: PlantOutputs,
    /// The sensors' reading of `plant` (None: no sensors simulated, the controllers read the
    /// ground truth).
    pub reading: Option<SensorFrame>,
    /// The inverters' and the steering ECU's feedback frames (None: silent).
    pub feedback: FeedbackFrames,
    /// The steering-angle sensor's and the IMU's frames of `reading`, the IMU last (none
    /// unless the sensors are on the bus).
    pub sensor_frames: [Option<Frame>; 2],
}

/// The simulated sensors: their model, and their ECUs when they send on the bus.
#[derive(Debug)]
struct Sensors {
    model: SensorModel,
    on_bus: Option<SensorEcus>,
    /// A stopped IMU still sends (status Invalid) in lockstep, so the run goes on.
    lockstep: bool,
}

/// The vehicle model with its actuator ECUs and sensors, and the commands it holds.
#[derive(Debug)]
pub struct VehicleSide {
    model: VehicleModel,
    ecus: Ecus,
    faults: Vec<FaultSpec>,
    sensors: Option<Sensors>,
    commands: Commands,
    steps: usize,
    period_s: f64,
}

impl VehicleSide {
    /// `model` stepped every `period_s`, its actuators behind `ecus`, with the actuator fault
    /// schedule `faults` (a scenario's `[[faults]]`); no sensors, zero commands held.
    pub fn new(model: VehicleModel, ecus: Ecus, faults: &[FaultSpec], period_s: f64) -> Self {
        Self {
            steps: model.steps_per(period_s),
            model,
            ecus,
            faults: faults.to_vec(),
            sensors: None,
            commands: Commands::default(),
            period_s,
        }
    }

    /// With simulated sensors (the state is estimated); `on_bus`: their ECUs, when the IMU
    /// and the steering-angle sensor send on the bus and the inverters send the wheel-speed
    /// sensors' reading.
    pub fn with_sensors(
        mut self,
        model: SensorModel,
        on_bus: Option<SensorEcus>,
        lockstep: bool,
    ) -> Self {
        self.sensors = Some(Sensors {
            model,
            on_bus,
            lockstep,
        });
        self
    }

    /// Holding `commands` until the first tick's frames (a restarted plant's checkpoint).
    pub fn holding(mut self, commands: Commands) -> Self {
        self.commands = commands;
        self
    }

    /// The start of a tick: what the vehicle and its ECUs put out now.
    pub fn sense(&mut self) -> VehicleTick {
        let o = self.model.outputs(&self.commands);
        self.ecus.set_faults(faults_at(&self.faults, o.state.t_s));
        let reading = self.sensors.as_mut().map(|s| s.model.sample(&o));
        // over the bus the inverters send the wheel-speed sensors' reading (else the truth)
        let bus = self.sensors.as_ref().is_some_and(|s| s.on_bus.is_some());
        let omega = wheel_speeds_sent(reading.as_ref().filter(|_| bus), o.state.wheel_speed_radps);
        let feedback = self
            .ecus
            .feedback(o.wheels.motor_torque_nm, omega, o.state.delta_rad);
        let sensor_frames = match (&reading, &mut self.sensors) {
            (
                Some(f),
                Some(Sensors {
                    on_bus: Some(ecus),
                    lockstep,
                    ..
                }),
            ) => ecus.frames(f, *lockstep),
            _ => [None, None],
        };
        VehicleTick {
            plant: o,
            reading,
            feedback,
            sensor_frames,
        }
    }

    /// The end of a tick: the command frames that came for it (any number, any order)
    /// decoded as the ECUs would, then the model integrated to the next tick with the
    /// commands held. An external model's failure is its error (the run ends).
    pub fn actuate(&mut self, frames: &[Frame]) -> Result<(), String> {
        let (torque_nm, decoded_rad) = self.ecus.receive(frames);
        self.commands = Commands {
            torque_nm,
            delta_rad: self
                .model
                .steering_target_rad(decoded_rad, self.ecus.steering_is_free()),
        };
        self.model
            .advance(&self.commands, self.steps, self.period_s)
    }

    /// The commands held until the next tick: what the ECUs decoded at the last one, the
    /// steering's target.
    pub fn commands(&self) -> &Commands {
        &self.commands
    }

    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// The ECUs' counters and state.
    pub fn ecus(&self) -> &Ecus {
        &self.ecus
    }
}
