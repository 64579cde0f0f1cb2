//! The AMPC process: vehicle state k in, steering command k out (either clock).

use ddev_ampc::{Ampc, AmpcInput, AmpcOutput, Fallback, MpcConfig, MpcStatus};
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

    pub fn input(s: &VehicleState) -> AmpcInput {
        AmpcInput {
            x_m: s.x_m,
            y_m: s.y_m,
            yaw_rad: s.yaw_rad,
            vx_mps: s.vx_mps,
            vy_mps: s.vy_mps,
            yaw_rate_radps: s.yaw_rate_radps,
            mu: s.mu,
        }
    }

    const STATUS: [(MpcStatus, SolverStatus); 9] = [
        (MpcStatus::Solved, SolverStatus::Solved),
        (MpcStatus::AlmostSolved, SolverStatus::AlmostSolved),
        (MpcStatus::MaxIterations, SolverStatus::MaxIterations),
        (MpcStatus::MaxTime, SolverStatus::MaxTime),
        (MpcStatus::PrimalInfeasible, SolverStatus::PrimalInfeasible),
        (MpcStatus::DualInfeasible, SolverStatus::DualInfeasible),
        (MpcStatus::NumericalError, SolverStatus::NumericalError),
        (MpcStatus::InvalidInput, SolverStatus::InvalidInput),
        (MpcStatus::LowSpeed, SolverStatus::LowSpeed),
    ];
    const FALLBACK: [Fallback; 3] = [Fallback::None, Fallback::PreviousPlan, Fallback::Hold];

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
            status: STATUS
                .iter()
                .find(|(m, _)| *m == o.status)
                .map_or(SolverStatus::InvalidInput, |(_, w)| *w) as u8,
            fallback: FALLBACK.iter().position(|f| *f == o.fallback).unwrap_or(2) as u8,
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
            status: STATUS
                .iter()
                .find(|(_, w)| *w as u8 == c.status)
                .map_or(MpcStatus::InvalidInput, |(m, _)| *m),
            iterations: c.iterations,
            slack: c.slack,
            fallback: FALLBACK
                .get(usize::from(c.fallback))
                .copied()
                .unwrap_or(Fallback::Hold),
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
        let o = ampc.step_on(&convert::input(&s), usable);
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
