//! Wire ↔ core, in one place.

use ddev_ampc::MpcParams;
use ddev_ampc::{AmpcOutput, Fallback};
use ddev_types::{AmpcDebug, Header, SolverStatus, SteeringCmd};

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

/// The step laid open for `ddev/ampc/debug`: the horizons of the last step (steps 1..=N_p),
/// the weights, the solver's effort; `step_ns` as the node timed it.
pub fn debug(header: Header, o: &AmpcOutput, ampc: &ddev_ampc::Ampc, step_ns: u64) -> AmpcDebug {
    let mut d = AmpcDebug::zeroed(header);
    d.np = o.params.np as u32;
    d.q_y = o.params.q_y;
    d.r_delta = o.params.r_delta;
    d.slack = o.slack;
    d.iterations = o.iterations;
    d.active_constraints = ampc.active_constraints() as u32;
    d.step_ns = step_ns;
    d.status = o.status as u8;
    d.fallback = o.fallback as u8;
    // a rejected input leaves the last step's horizons: only a solved step's are shown
    if o.status == SolverStatus::Solved {
        let horizon = ampc.predicted_outputs().zip(ampc.reference_outputs());
        for (i, ([theta, y], [theta_ref, y_ref])) in horizon.take(AmpcDebug::HORIZON).enumerate() {
            d.predicted_heading_rad[i] = theta;
            d.predicted_y_m[i] = y;
            d.reference_heading_rad[i] = theta_ref;
            d.reference_y_m[i] = y_ref;
        }
        let du = ampc.steering_increments();
        let n = du.len().min(AmpcDebug::CONTROL);
        d.steering_increments_rad[..n].copy_from_slice(&du[..n]);
        d.nc = n as u32;
    }
    d
}
