//! One tick as the recorder sees it: the messages that came for it, and the row `ddev sim`
//! would have recorded from them (the same CSV and summary).

use ddev_types::{ChassisDemand, Health, NodeState, SteeringCmd, VehicleState, WheelTorqueCmd};

/// One tick's messages besides the plant's state (None: did not come in time).
pub struct TickMessages {
    pub steering: Option<SteeringCmd>,
    pub demand: Option<ChassisDemand>,
    pub torque: Option<WheelTorqueCmd>,
    /// The bridge's.
    pub health: Option<Health>,
    pub estimate: Option<VehicleState>,
}

/// Tick `k` as `ddev sim` would have recorded it, from the messages of the processes.
pub fn sim_row(
    k: u64,
    s: &VehicleState,
    m: &TickMessages,
    setup: &ddev_sim::SimSetup,
    path: &ddev_vehicle::path::Path,
    truth: &mut ddev_sim::TruePathError,
) -> ddev_sim::SimRow {
    let estimate = m.estimate.map(|e| e.state);
    let (c, d, t) = (
        m.steering.unwrap_or_default(),
        m.demand.unwrap_or_default(),
        m.torque.unwrap_or_default(),
    );
    let ampc = ddev_ampc_node::convert::from_wire(&c);
    let nearest = path.at(ampc.s_m);
    // the DYC's target, from the state it read
    let read = estimate.unwrap_or(s.state);
    let (target, _) = setup.scenario.speed.target_and_accel(
        read.distance_m,
        read.t_s,
        read.vx_mps,
        setup.control_period_s,
    );
    ddev_sim::SimRow {
        tick: k,
        plant: ddev_plant_node::convert::from_wire(s),
        ampc,
        dyc: ddev_dyc_node::convert::from_wire(&d),
        torque_nm: t.torque_nm,
        allocation: ddev_allocator::AllocationStatus::Exact,
        target_speed_mps: target,
        available_mask: t.wheel_available_mask,
        bridge_safe_state: m
            .health
            .is_some_and(|h| h.state == NodeState::SafeState as u8),
        x_ref_m: nearest.x,
        y_ref_m: nearest.y,
        lateral_error_m: match estimate {
            Some(_) => truth.lateral_error_m(s.state.x_m, s.state.y_m),
            None => ampc.lateral_error_m,
        },
        estimate,
        mu_used: read.mu,
        // the processes' stack has no friction filter (a simulation's `estimate_mu`)
        friction: None,
    }
}
