//! The AMPC's [`Stage`].

use ddev_ampc::{Ampc, Fallback, MpcConfig};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, Stage};
use ddev_stack::RunSpec;
use ddev_types::{
    AMPC_DEBUG, AmpcDebug, NodeId, STEERING_CMD, Stamp, SteeringCmd, Topic, VehicleState,
};
use ddev_vehicle::Mission;
use ddev_vehicle::config::load_toml;

/// The AMPC stage: its core and the command out.
pub struct AmpcStage {
    ampc: Ampc,
    out: Pub<SteeringCmd>,
    debug: Pub<AmpcDebug>,
}

// the debug message holds every horizon the AMPC can have
const _: () = assert!(ddev_ampc::table::NP_MAX <= AmpcDebug::HORIZON);
const _: () = assert!(30 <= AmpcDebug::CONTROL); // MpcConfig: nc ≤ 30

impl Stage for AmpcStage {
    const NODE: NodeId = NodeId::Ampc;
    const RECEIVED: Stamp = Stamp::AmpcReceived;
    type Trigger = VehicleState;
    type Spec = RunSpec;

    fn trigger(spec: &RunSpec) -> Topic<Self::Trigger> {
        spec.state_topic()
    }

    fn open(spec: &RunSpec, node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        let mission = Mission::load(&spec.scenario)?;
        let mut cfg: MpcConfig = load_toml(&spec.mpc)?;
        if spec.lockstep() {
            cfg.time_limit_fraction = 0.0; // deterministic: no wall-clock limit
        }
        let path = mission.build_path();
        let mut ampc = Ampc::new(&spec.vehicle_params()?, cfg, path, spec.period_s())
            .map_err(RuntimeError::build("AMPC"))?;
        ampc.inject_solver_fault_every(spec.solver_fault_every);
        let out = Pub::open(node, &STEERING_CMD)?;
        let debug = Pub::open(node, &AMPC_DEBUG)?;
        Ok(Self { ampc, out, debug })
    }

    fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        let n = spec.subscribers_of(&STEERING_CMD);
        self.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)
    }

    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        input: Input<VehicleState>,
    ) -> Result<Flow, RuntimeError> {
        // without a fresh state there is nothing to steer by: the DYC and the bridge see
        // the missing command and count it
        let Input::Sample(s) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = s.header;
        let state = s.state;
        let started = monotonic_ns();
        let o = self.ampc.step_on(&state, state.validity.steering_ok());
        let ended = monotonic_ns();
        header.trace.stamp(Stamp::AmpcPublished, ended);
        let mut cmd = crate::convert::to_wire(header, &o);
        mon.set_status(cmd.status, o.fallback != Fallback::None);
        if let Some((from, to)) = spec.ampc_garbage_ticks
            && (from..to).contains(&header.seq)
        {
            cmd = crate::garbage::garbage(cmd);
        }
        self.out.send(cmd)?;
        self.debug.send(crate::convert::debug(
            header,
            &o,
            &self.ampc,
            ended - started,
        ))?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    }
}
