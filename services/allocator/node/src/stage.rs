//! The allocator's [`Stage`].

use ddev_allocator::{AllocationInput, Allocator, AllocatorConfig};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, Stage, Sub};
use ddev_stack::RunSpec;
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CHASSIS_DEMAND, ChassisDemand, NodeId, SolverStatus, Stamp,
    Topic, VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};
use ddev_vehicle::config::load_toml;

/// The allocator stage: its core, the state and actuator status beside the trigger.
pub struct AllocatorStage {
    allocator: Allocator,
    state: Sub<VehicleState>,
    actuators: Sub<ActuatorStatus>,
    out: Pub<WheelTorqueCmd>,
    /// The wheels available (bit i = wheel i), as of the bridge's last status.
    mask: u8,
}

impl Stage for AllocatorStage {
    const NODE: NodeId = NodeId::Allocator;
    const RECEIVED: Stamp = Stamp::AllocatorReceived;
    type Trigger = ChassisDemand;
    type Spec = RunSpec;

    fn trigger(_spec: &RunSpec) -> Topic<Self::Trigger> {
        CHASSIS_DEMAND
    }

    fn open(spec: &RunSpec, node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        let cfg: AllocatorConfig = load_toml(&spec.allocator)?;
        Ok(Self {
            allocator: Allocator::new(&spec.vehicle_params()?, cfg),
            state: Sub::open(node, &spec.state_topic())?,
            actuators: Sub::open(node, &ACTUATOR_STATUS)?,
            out: Pub::open(node, &WHEEL_TORQUE_CMD)?,
            mask: 0x0F,
        })
    }

    fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        let n = spec.subscribers_of(&WHEEL_TORQUE_CMD);
        self.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)
    }

    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        input: Input<ChassisDemand>,
    ) -> Result<Flow, RuntimeError> {
        let Input::Sample(d) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = d.header;
        let Some(s) = mon.side(&self.state, header.seq)? else {
            return Ok(Flow::Continue);
        };
        // the bridge's status after its tick k − 1 (lockstep: exactly that one)
        if header.seq > 0
            && let Some(a) = mon.side_latest(&self.actuators, header.seq - 1)?
        {
            self.mask = a.available_mask;
        }
        let available = [0, 1, 2, 3].map(|i| self.mask & (1 << i) != 0);
        let demand = [d.fx_n, d.mz_nm];
        let input =
            AllocationInput::from_demand(&self.allocator, demand, &s.state, s.state.mu, available);
        let a = self.allocator.allocate(&input);
        let status = a.status.solver_status();
        mon.set_status(status as u8, status != SolverStatus::Solved);
        header
            .trace
            .stamp(Stamp::AllocatorPublished, monotonic_ns());
        self.out.send(crate::convert::to_wire(
            header,
            a.torque_nm,
            d.delta_rad,
            self.mask,
            status,
        ))?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    }
}
