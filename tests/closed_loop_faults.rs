//! Faults in the closed loop, in lockstep through the same cores, bus and safety
//! rules as the multi-process run:
//! - a hub motor fails (Fault = 1 in its feedback) → the bridge takes the wheel out, the
//!   allocator re-allocates on three wheels, the vehicle stays stable on the 62 km/h double
//!   lane change;
//! - an inverter falls silent → the same, after the bridge's feedback timeout;
//! - the AMPC's QP hits its iteration limit every k-th tick → a fallback command each time,
//!   counted, and tracking continues.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_plant::{FaultKind, FaultSpec, Wheel};
use ddev_sim::{SimRow, SimSetup, Summary};
use support::{max_abs, run};

const FAULT_AT_S: f64 = 1.0;

fn with_fault(kind: FaultKind, wheel: Wheel) -> SimSetup {
    let mut s = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    s.scenario.faults.push(FaultSpec {
        kind,
        wheel: Some(wheel),
        at_s: FAULT_AT_S,
        until_s: None,
    });
    s
}

/// The vehicle stays stable and on the path: sideslip, lateral error and speed stay near the
/// no-fault run's.
fn assert_stable(label: &str, got: &Summary, rows: &[SimRow], base: &Summary) {
    let beta_max_deg = max_abs(rows, |r| r.plant.state.beta_rad).to_degrees();
    assert!(
        beta_max_deg < 3.0,
        "{label}: max |beta| {beta_max_deg:.2} deg"
    );
    assert!(
        got.rms_lateral_error_m < 1.2 * base.rms_lateral_error_m,
        "{label}: lateral RMS {} vs {} without the fault",
        got.rms_lateral_error_m,
        base.rms_lateral_error_m
    );
    assert!(
        got.rms_yaw_rate_error_degps < 1.2 * base.rms_yaw_rate_error_degps,
        "{label}: yaw-rate error RMS {} vs {}",
        got.rms_yaw_rate_error_degps,
        base.rms_yaw_rate_error_degps
    );
    assert!(
        (got.final_speed_mps - base.final_speed_mps).abs() < 0.5,
        "{label}: speed {} vs {}",
        got.final_speed_mps,
        base.final_speed_mps
    );
}

#[test]
fn a_failed_hub_motor_is_taken_out_and_the_other_three_keep_the_vehicle_stable() {
    let (base, _) = run(support::setup("dlc_62kmh.toml", "ampc.toml", true));
    let (got, rows) = run(with_fault(FaultKind::Motor, Wheel::RL));
    assert_stable("RL motor fault", &got, &rows, &base);
    let fault_tick = (FAULT_AT_S / 0.01).round() as usize;
    for r in &rows[..fault_tick] {
        assert_eq!(
            r.available_mask, 0x0F,
            "t = {}: all four before the fault",
            r.plant.state.t_s
        );
    }
    // the fault is in the feedback of tick k; the allocator sees it at k + 1
    for r in &rows[fault_tick + 1..] {
        assert_eq!(r.available_mask, 0b1011, "t = {}", r.plant.state.t_s);
        assert_eq!(
            r.torque_nm[2], 0.0,
            "t = {}: nothing allocated to RL",
            r.plant.state.t_s
        );
    }
    // the plant's RL motor torque decays to zero (its lag), the others carry the demand
    let late = &rows[fault_tick + 50..];
    assert!(max_abs(late, |r| r.plant.wheels.motor_torque_nm[2]) < 1e-3);
    assert!(late.iter().any(|r| r.torque_nm[0].abs() > 100.0));
}

#[test]
fn re_allocation_beats_allocating_on_four_wheels_when_one_is_lost() {
    let (with, _) = run(with_fault(FaultKind::Motor, Wheel::RL));
    let mut setup = with_fault(FaultKind::Motor, Wheel::RL);
    setup.allocator.reallocate_on_fault = false;
    let (without, _) = run(setup);
    assert!(
        with.rms_yaw_rate_error_degps < without.rms_yaw_rate_error_degps,
        "re-allocated {} vs not {}",
        with.rms_yaw_rate_error_degps,
        without.rms_yaw_rate_error_degps
    );
}

#[test]
fn a_silent_inverter_is_taken_out_after_the_feedback_timeout() {
    let (base, _) = run(support::setup("dlc_62kmh.toml", "ampc.toml", true));
    let setup = with_fault(FaultKind::SilentInverter, Wheel::RR);
    let timeout = setup.bridge.feedback_timeout_ticks as usize;
    let (got, rows) = run(setup);
    assert_stable("RR silent", &got, &rows, &base);
    let fault_tick = (FAULT_AT_S / 0.01).round() as usize;
    // silent from tick f on: the bridge counts f..=f+timeout-1 as within its timeout, takes
    // the wheel out at f+timeout, and the allocator sees that one tick later
    let out_from = fault_tick + timeout + 1;
    for r in &rows[..out_from] {
        assert_eq!(r.available_mask, 0x0F, "t = {}", r.plant.state.t_s);
    }
    for r in &rows[out_from..] {
        assert_eq!(r.available_mask, 0b0111, "t = {}", r.plant.state.t_s);
        assert_eq!(r.torque_nm[3], 0.0);
    }
}

#[test]
fn a_solver_that_hits_its_iteration_limit_every_kth_tick_falls_back_and_tracking_continues() {
    let (base, _) = run(support::setup("dlc_62kmh.toml", "ampc.toml", true));
    let mut setup = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    setup.solver_fault_every = 5;
    let ticks = (setup.scenario.duration_s / setup.control_period_s).round() as u64;
    let (got, rows) = run(setup);
    assert_eq!(got.solver_failures, ticks / 5, "every 5th of {ticks} ticks");
    assert_eq!(got.fallbacks, ticks / 5, "each one a fallback command");
    for r in rows.iter().filter(|r| (r.tick + 1) % 5 == 0) {
        assert_eq!(r.ampc.status, ddev_vehicle::SolverStatus::MaxIterations);
        assert_eq!(
            r.ampc.fallback,
            ddev_ampc::Fallback::PreviousPlan,
            "tick {}",
            r.tick
        );
        assert!(r.ampc.delta_rad.is_finite());
    }
    assert!(
        got.rms_lateral_error_m < 1.1 * base.rms_lateral_error_m,
        "lateral RMS {} vs {}",
        got.rms_lateral_error_m,
        base.rms_lateral_error_m
    );
}

#[test]
fn command_frames_with_a_bad_crc_are_dropped_and_the_inverter_times_out_to_zero_torque() {
    let (base, _) = run(support::setup("dlc_62kmh.toml", "ampc.toml", true));
    let mut setup = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    setup.scenario.faults.push(FaultSpec {
        kind: FaultKind::BadCrc,
        wheel: Some(Wheel::FL),
        at_s: FAULT_AT_S,
        until_s: Some(FAULT_AT_S + 0.5),
    });
    let (got, rows) = run(setup);
    // the allocator still asks FL for torque; the inverter, seeing only bad frames, drops them
    // and after its CAN timeout (5 ticks) drives nothing; after the fault it follows again
    let during = &rows[(FAULT_AT_S / 0.01) as usize + 20..((FAULT_AT_S + 0.5) / 0.01) as usize];
    assert!(
        during.iter().any(|r| r.torque_nm[0].abs() > 1.0),
        "FL is commanded"
    );
    assert!(
        max_abs(during, |r| r.plant.wheels.motor_torque_nm[0]) < 1.0,
        "FL drives nothing"
    );
    let after = &rows[((FAULT_AT_S + 0.6) / 0.01) as usize..];
    assert!(
        after
            .iter()
            .any(|r| r.plant.wheels.motor_torque_nm[0].abs() > 50.0),
        "FL drives again after the fault"
    );
    assert!(max_abs(&rows, |r| r.plant.state.beta_rad).to_degrees() < 3.0);
    assert!(got.rms_lateral_error_m < 1.2 * base.rms_lateral_error_m);
}
