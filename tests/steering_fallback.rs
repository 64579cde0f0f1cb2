//! The steering-failure fallback in the closed loop: the steering fails at
//! t = 1 s on the 62 km/h double lane change (μ = 0.6, AMPC + DYC) — jammed, free-castoring or
//! with its ECU silent — and the DYC tracks the path by yaw moment alone:
//! - the vehicle stays stable (|β| and |φ̇| bounded, no spin) and is brought to the safe speed;
//! - its lateral error is smaller than the same run's without the fallback;
//! - the switch comes the tick after the bridge's status shows the failure;
//! - on a healthy steering (every scenario under `configs/scenarios`, every controller) the
//!   fallback never engages.
//!
//! `cargo test -p ddev-system-tests --test steering_fallback -- --nocapture` prints the table.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_plant::{FaultKind, FaultSpec};
use ddev_sim::{SimRow, SimSetup};
use support::{max_abs, run};

const FAULT_AT_S: f64 = 1.0;

fn failing(kind: FaultKind, fallback: bool) -> SimSetup {
    let mut s = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    s.dyc.fallback.enabled = fallback;
    s.scenario.faults.push(FaultSpec {
        kind,
        wheel: None,
        at_s: FAULT_AT_S,
        until_s: None,
    });
    s
}

fn first_engaged(rows: &[SimRow]) -> Option<u64> {
    rows.iter()
        .find(|r| r.dyc.steering_fallback)
        .map(|r| r.tick)
}

/// When the bridge's status first shows each failure (the DYC engages one tick later):
/// a jammed or free actuator's ECU reports Fault = 1 in its frame of the fault's first tick;
/// a silent ECU is flagged after the bridge's feedback timeout (`feedback_timeout_ticks`
/// ticks without a frame, configs/can/bridge.toml).
fn detected_at(kind: FaultKind, setup: &SimSetup) -> u64 {
    let fault_tick = (FAULT_AT_S / setup.control_period_s).round() as u64;
    match kind {
        FaultKind::SteeringSilent => fault_tick + u64::from(setup.bridge.feedback_timeout_ticks),
        _ => fault_tick,
    }
}

#[test]
fn a_failed_steering_is_taken_over_by_yaw_moment_and_the_vehicle_stays_stable() {
    println!(
        "| failure | fallback | lateral RMS (m) | max |ΔY| (m) | max |β| (deg) | max |φ̇| (deg/s) | final v (m/s) | engaged at tick |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for kind in [
        FaultKind::SteeringStuck,
        FaultKind::SteeringFree,
        FaultKind::SteeringSilent,
    ] {
        let (with, rows) = run(failing(kind, true));
        let (without, plain) = run(failing(kind, false));
        for (label, s, r) in [("on", &with, &rows), ("off", &without, &plain)] {
            println!(
                "| {kind:?} | {label} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} | {:?} |",
                s.rms_lateral_error_m,
                s.max_abs_lateral_error_m,
                s.max_abs_beta_deg,
                max_abs(r, |x| x.plant.state.yaw_rate_radps).to_degrees(),
                s.final_speed_mps,
                first_engaged(r)
            );
        }
        // stable: no spin, the sideslip stays in the tires' linear range
        assert!(with.max_abs_beta_deg < 5.0, "{kind:?}: {with:?}");
        let r_max = max_abs(&rows, |x| x.plant.state.yaw_rate_radps);
        assert!(r_max < 0.5, "{kind:?}: max |yaw rate| {r_max} rad/s");
        // better than leaving the car to the failed steering
        assert!(
            with.rms_lateral_error_m < 0.7 * without.rms_lateral_error_m,
            "{kind:?}: lateral RMS {} with the fallback, {} without",
            with.rms_lateral_error_m,
            without.rms_lateral_error_m
        );
        // brought to the safe speed (8.33 m/s, configs/controllers/dyc.toml) by the run's end
        let safe = failing(kind, true).dyc.fallback.safe_speed_mps;
        assert!(
            (with.final_speed_mps - safe).abs() < 0.5,
            "{kind:?}: final speed {}",
            with.final_speed_mps
        );
        assert!(without.final_speed_mps > 15.0, "{kind:?}: {without:?}");
        // the switch: the tick after the bridge's status shows the failure, and stays on
        let setup = failing(kind, true);
        assert_eq!(
            first_engaged(&rows),
            Some(detected_at(kind, &setup) + 1),
            "{kind:?}"
        );
        let from = first_engaged(&rows).unwrap() as usize;
        assert!(rows[from..].iter().all(|r| r.dyc.steering_fallback));
        assert_eq!(first_engaged(&plain), None, "{kind:?}: switched off");
    }
}

/// A silent ECU that comes back: the fallback hands back after the steering has been healthy
/// for `release_s`, and the AMPC steers again.
#[test]
fn the_fallback_hands_back_when_a_silent_ecu_returns() {
    let mut setup = failing(FaultKind::SteeringSilent, true);
    setup.scenario.faults[0].until_s = Some(2.0);
    let release_ticks = (setup.dyc.fallback.release_s / setup.control_period_s).round() as usize;
    let (_, rows) = run(setup);
    let on: Vec<u64> = rows
        .iter()
        .filter(|r| r.dyc.steering_fallback)
        .map(|r| r.tick)
        .collect();
    let (first, last) = (on[0] as usize, *on.last().unwrap() as usize);
    assert_eq!(on.len(), last - first + 1, "one engagement, no chatter");
    // the ECU sends again from tick 200: released one release time later, not before
    assert!(last >= 200 + release_ticks, "released at tick {last}");
    assert!(last <= 200 + release_ticks + 5, "released at tick {last}");
    // steering again: after the hand-back the wheel follows the AMPC's command within what a
    // healthy actuator lags — one full command increment (the MPC's rate bound per sample)
    // plus the first-order lag at the rate limit, τ · rate — as on a run that never failed
    let lag = |r: &SimRow| r.plant.state.delta_rad - r.ampc.delta_rad;
    let healthy_setup = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    let steering = &healthy_setup.params.steering;
    let bound = healthy_setup.mpc.delta_increment_max_rad
        + steering.time_constant_s * steering.max_rate_radps;
    let (_, healthy) = run(healthy_setup);
    let follow = max_abs(&rows[last + 100..], lag);
    let follow_healthy = max_abs(&healthy, lag);
    assert!(
        follow_healthy < bound,
        "healthy: wheel vs command {follow_healthy} rad, bound {bound} rad"
    );
    assert!(
        follow < bound,
        "after the hand-back: wheel vs command {follow} rad, bound {bound} rad \
         ({follow_healthy} rad on the healthy run)"
    );
}

/// Healthy steering: the fallback never engages, on every scenario and controller, inverter
/// faults included.
#[test]
fn the_fallback_never_engages_while_the_steering_is_healthy() {
    let dir = support::configs().join("scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if !name.ends_with(".toml") {
            continue;
        }
        for (mpc, dyc) in [
            ("ampc.toml", true),
            ("ampc.toml", false),
            ("ltv_mpc_60kmh.toml", true),
        ] {
            let setup = support::setup(&name, mpc, dyc);
            if setup
                .scenario
                .faults
                .iter()
                .any(|f| f.kind.steering().is_some())
            {
                continue;
            }
            let (s, rows) = run(setup);
            assert_eq!(first_engaged(&rows), None, "{name} {mpc} dyc {dyc}");
            assert_eq!(s.steering_fallback_from_s, None);
            n += 1;
        }
    }
    assert!(n >= 15, "{n} runs");
}
