//! The vehicle computer's stack in one process, fed from a bus log: the bridge's sensor
//! gateway and actuator feedback, the estimator, AMPC, DYC and allocator, and the bridge's
//! safety rules and encoding — the cores the processes run, composed as `ddev sim` composes
//! them on the bus link, so a log of a lockstep HIL run replays to its very frames.

use ddev_can::sensors::tick_time_s;
use ddev_can::{
    ActuatorStatus, BridgeCommand, BridgeConfig, BridgeSide, Frame, SensorCodec, SensorGateway,
    TickFrames, VehicleCodec,
};
use ddev_estimator::Estimator;
use ddev_plant::Friction;
use ddev_sim::{ActuatorView, ControlStack, SimSetup};
use ddev_vehicle::State;
use ddev_vehicle::sensors::GnssReading;

/// What the stack made of one tick.
pub struct Step {
    pub estimate: State,
    /// The frames it would have sent.
    pub frames: TickFrames,
}

pub struct VehicleComputer {
    gateway: SensorGateway,
    actuators: ActuatorStatus,
    estimator: Estimator,
    controllers: ControlStack,
    bridge: BridgeSide,
    road: Friction,
    tick: u64,
}

impl VehicleComputer {
    pub fn new(setup: &SimSetup) -> anyhow::Result<Self> {
        let codec = VehicleCodec::ddev()?;
        let p = setup.control_period_s;
        let timeout = setup.bridge.feedback_timeout_ticks;
        Ok(Self {
            gateway: SensorGateway::new(codec.clone(), SensorCodec::ddev()?, timeout),
            actuators: ActuatorStatus::default(),
            estimator: Estimator::new(&setup.params, setup.estimator, p),
            controllers: ControlStack::for_setup(setup, setup.scenario.build_path())?,
            bridge: BridgeSide::new(
                BridgeConfig::new(&setup.params, &setup.bridge, p),
                codec,
                timeout,
            ),
            road: setup.scenario.friction.clone(),
            tick: 0,
        })
    }

    pub fn gateway(&self) -> &SensorGateway {
        &self.gateway
    }

    /// One tick: the frames the bridge received (`t_ns` after the first tick) and the GNSS
    /// fix delivered with it, if any.
    pub fn step(&mut self, received: &[Frame], t_ns: u64, gnss: Option<GnssReading>) -> Step {
        let mut frame = self.gateway.receive(received);
        frame.t_s = tick_time_s(t_ns);
        frame.gnss = gnss;
        // the inverters' torque feedback of tick k − 1 (none before the first)
        frame.torque_nm = (self.tick > 0).then_some(self.actuators.torque_actual_nm);
        let mu = self.road.nominal_mu(self.estimator.distance_m());
        let estimate = self.estimator.step(&frame, mu);
        // the bridge's status after tick k − 1
        let view = ActuatorView {
            available: self.actuators.available,
            steering_failed: self.actuators.steering_failed(),
        };
        let out = self.controllers.step(&estimate, estimate.mu, view);
        let cmd = BridgeCommand {
            seq: self.tick + 1,
            torque_nm: out.allocation.torque_nm,
            delta_rad: out.ampc.delta_rad,
        };
        let bridge = self.bridge.tick(received, Some(&cmd));
        self.actuators = bridge.status;
        self.tick += 1;
        Step {
            estimate,
            frames: bridge.frames,
        }
    }
}
