//! The AMPC process: vehicle state k in, steering command k out (either clock).

use ddev_ampc::{Ampc, AmpcOutput, Fallback, MpcConfig};
use ddev_plant::Scenario;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{Header, STEERING_CMD, SolverStatus, Stage, SteeringCmd, VehicleState};

/// Fault injection (`--fault garbage:ampc@T..T2`): the command of tick k made garbage of
/// one of five kinds in turn — every one the DYC must reject and count.
fn garbage(mut c: SteeringCmd) -> SteeringCmd {
    match c.header.seq % 5 {
        0 => c.delta_rad = f64::NAN,
        1 => c.delta_rad = f64::INFINITY,
        2 => c.delta_rad = 1e300,
        3 => c.status = 200,
        _ => c.header.seq = c.header.seq.saturating_sub(1), // a repeated seq
    }
    c
}

/// Wire ↔ core, in one place.
pub mod convert {
    use super::*;
    use ddev_ampc::MpcParams;

    /// The step's output as it goes on the wire, for tick `header.seq`.
    pub fn to_wire(header: Header, o: &AmpcOutput) -> SteeringCmd {
        SteeringCmd {
            header,
            delta_rad: o.delta_rad,
            np: o.params.np as u32,
            iterations: o.iterations,
            q_y: o.params.q_y,
            r_delta: o.params.r_delta,
            slack: o.slack,
            s_m: o.s_m,
            lateral_error_m: o.lateral_error_m,
            heading_error_rad: o.heading_error_rad,
            status: o.status as u8,
            fallback: o.fallback as u8,
            path_end: u8::from(o.path_end),
            _pad: [0; 5],
        }
    }

    /// The output back from the wire (for recording a run).
    pub fn from_wire(c: &SteeringCmd) -> AmpcOutput {
        AmpcOutput {
            delta_rad: c.delta_rad,
            params: MpcParams {
                np: c.np as usize,
                q_y: c.q_y,
                r_delta: c.r_delta,
            },
            status: SolverStatus::from_u8(c.status).unwrap_or(SolverStatus::InvalidInput),
            iterations: c.iterations,
            slack: c.slack,
            fallback: Fallback::from_u8(c.fallback).unwrap_or(Fallback::Hold),
            s_m: c.s_m,
            lateral_error_m: c.lateral_error_m,
            heading_error_rad: c.heading_error_rad,
            path_end: c.path_end == 1,
        }
    }
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let mut cfg: MpcConfig = load(&spec.mpc)?;
    if spec.lockstep() {
        cfg.time_limit_fraction = 0.0; // deterministic: no wall-clock limit
    }
    let mut ampc = Ampc::new(&params, cfg, scenario.build_path(), spec.period_s())?;
    ampc.inject_solver_fault_every(spec.solver_fault_every);
    let node = create_node("ampc", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &spec.state_topic())?;
    let out = Pub::<SteeringCmd>::open(&node, &STEERING_CMD)?;
    let mut mon = Monitor::open(&node, "ampc", spec)?;
    ddev_runtime::ready("ampc");
    out.wait_for_subscribers(spec.subscribers(1), LOCKSTEP_TIMEOUT)?;
    mon.run(&state, Stage::AmpcReceived, |mon, input| {
        // without a fresh state there is nothing to steer by: the DYC and the bridge see
        // the missing command and count it
        let Input::Sample(s) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = s.header;
        let usable = ddev_vehicle::Validity(s.validity).steering_ok();
        let o = ampc.step_on(&s.state(), usable);
        header.trace.stamp(Stage::AmpcPublished, monotonic_ns());
        let mut cmd = convert::to_wire(header, &o);
        mon.set_status(cmd.status, o.fallback != Fallback::None);
        if let Some((from, to)) = spec.ampc_garbage_ticks
            && (from..to).contains(&header.seq)
        {
            cmd = garbage(cmd);
        }
        out.send(cmd)?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    })?;
    mon.report(&[]);
    Ok(())
}
