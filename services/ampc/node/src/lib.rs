//! The AMPC process: vehicle state k in, steering command k out (lockstep).

use ddev_ampc::{Ampc, AmpcInput, Fallback, MpcConfig, MpcStatus};
use ddev_plant::Scenario;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, create_node};
use ddev_types::{Header, STEERING_CMD, SolverStatus, SteeringCmd, VEHICLE_STATE, VehicleState};

/// Wire ↔ core, in one place.
mod convert {
    use super::*;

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

    pub fn status(s: MpcStatus) -> SolverStatus {
        match s {
            MpcStatus::Solved => SolverStatus::Solved,
            MpcStatus::AlmostSolved => SolverStatus::AlmostSolved,
            MpcStatus::MaxIterations => SolverStatus::MaxIterations,
            MpcStatus::MaxTime => SolverStatus::MaxTime,
            MpcStatus::PrimalInfeasible => SolverStatus::PrimalInfeasible,
            MpcStatus::DualInfeasible => SolverStatus::DualInfeasible,
            MpcStatus::NumericalError => SolverStatus::NumericalError,
            MpcStatus::InvalidInput | MpcStatus::LowSpeed => SolverStatus::InvalidInput,
        }
    }
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let mut cfg: MpcConfig = load(&spec.mpc)?;
    cfg.time_limit_fraction = 0.0; // lockstep: deterministic, no wall-clock limit
    let mut ampc = Ampc::new(&params, cfg, scenario.build_path(), spec.period_s())?;
    let node = create_node("ampc", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
    let out = Pub::<SteeringCmd>::open(&node, &STEERING_CMD)?;
    ddev_runtime::ready("ampc");
    out.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?;
    for k in 0..spec.ticks {
        let s = state.wait_for(LOCKSTEP_TIMEOUT, |s| s.header.seq == k)?;
        let o = ampc.step(&convert::input(&s));
        out.send(SteeringCmd {
            header: Header {
                seq: k,
                sim_time_ns: s.header.sim_time_ns,
                trace: s.header.trace,
            },
            delta_rad: o.delta_rad,
            np: o.params.np as u32,
            iterations: o.iterations,
            q_y: o.params.q_y,
            r_delta: o.params.r_delta,
            slack: o.slack,
            status: convert::status(o.status) as u8,
            fallback: u8::from(o.fallback != Fallback::None),
            _pad: [0; 6],
        })?;
    }
    Ok(())
}
