//! The DYC's [`Stage`].

use ddev_dyc::{Dyc, DycConfig, DycInput, PathErrors};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, Stage, Sub};
use ddev_stack::RunSpec;
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CHASSIS_DEMAND, ChassisDemand, NodeId, STEERING_CMD, Stamp,
    SteeringCmd, Topic, VehicleState,
};
use ddev_vehicle::Mission;
use ddev_vehicle::config::load_toml;

/// The DYC stage: its core, the state and the actuators' status beside the trigger, the
/// demand out.
pub struct DycStage {
    dyc: Dyc,
    mission: Mission,
    state: Sub<VehicleState>,
    actuators: Sub<ActuatorStatus>,
    out: Pub<ChassisDemand>,
    /// The steering ECU's flags as of the bridge's last status (0 = healthy).
    steering_flags: u8,
}

impl Stage for DycStage {
    const NODE: NodeId = NodeId::Dyc;
    const RECEIVED: Stamp = Stamp::DycReceived;
    type Trigger = SteeringCmd;
    type Spec = RunSpec;

    fn trigger(_spec: &RunSpec) -> Topic<Self::Trigger> {
        STEERING_CMD
    }

    fn open(spec: &RunSpec, node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        let cfg: DycConfig = load_toml(&spec.dyc)?;
        Ok(Self {
            dyc: Dyc::new(&spec.vehicle_params()?, cfg, spec.period_s())
                .map_err(RuntimeError::build("DYC"))?,
            mission: Mission::load(&spec.scenario)?,
            state: Sub::open(node, &spec.state_topic())?,
            actuators: Sub::open(node, &ACTUATOR_STATUS)?,
            out: Pub::open(node, &CHASSIS_DEMAND)?,
            steering_flags: 0,
        })
    }

    fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        let n = spec.subscribers_of(&CHASSIS_DEMAND);
        self.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)
    }

    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        input: Input<SteeringCmd>,
    ) -> Result<Flow, RuntimeError> {
        let Input::Sample(c) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = c.header;
        let Some(s) = mon.side(&self.state, header.seq)? else {
            return Ok(Flow::Continue);
        };
        let s = s.state;
        // the bridge's status after its tick k − 1 (lockstep: exactly that one)
        if header.seq > 0
            && let Some(a) = mon.side_latest(&self.actuators, header.seq - 1)?
        {
            self.steering_flags = a.steering_flags;
        }
        let speed = &self.mission.speed;
        let input = DycInput::from_state(&s, speed, spec.period_s(), spec.dyc_enabled)
            .with_steering(
                self.steering_flags != 0,
                PathErrors::new(c.lateral_error_m, c.heading_error_rad),
            );
        let o = self.dyc.step_on(&input, s.validity.speed_ok());
        header.trace.stamp(Stamp::DycPublished, monotonic_ns());
        self.out
            .send(crate::convert::to_wire(header, &o, c.delta_rad))?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    }
}
