//! The state estimator in the closed loop: accuracy on the paper's double lane
//! changes, the paper's Table 5 on estimated state, and bad sensor input.
//!
//! Golden values: the estimator's accuracy targets (β ≤ 0.3° RMS, v_x ≤ 0.1 m/s RMS; within
//! 10 % of the ground-truth run), and the same run on the plant's ground truth computed here.

#![allow(clippy::unwrap_used)]

mod support;

use ddev_estimator::Sensor;
use ddev_plant::{SensorFault, SensorFaultKind, SensorKind};
use ddev_sim::{SimRow, SimSetup, Simulation, Summary};
use ddev_vehicle::{SensorLink, StateSource, Validity};

fn on_estimate(mut s: SimSetup) -> SimSetup {
    s.state_source = StateSource::Estimator;
    s
}

fn run(setup: SimSetup) -> (Summary, Vec<SimRow>, ddev_estimator::Counters) {
    let mut sim = Simulation::new(setup).unwrap();
    let mut rows = Vec::new();
    let summary = sim.run(|r| rows.push(*r));
    let counters = sim.estimator().map(|e| *e.counters()).unwrap_or_default();
    (summary, rows, counters)
}

#[test]
fn the_estimate_meets_its_targets_on_both_double_lane_changes() {
    for scenario in ["dlc_62kmh.toml", "dlc_72kmh.toml"] {
        let (s, rows, c) = run(on_estimate(support::setup(scenario, "ampc.toml", true)));
        let e = s.estimation.unwrap();
        println!("{scenario}: {e:?}");
        assert!(
            e.rms_beta_deg <= 0.3,
            "{scenario}: β RMS {} deg",
            e.rms_beta_deg
        );
        assert!(
            e.rms_vx_mps <= 0.1,
            "{scenario}: v_x RMS {} m/s",
            e.rms_vx_mps
        );
        assert!(e.rms_position_m <= 0.1, "{scenario}: {e:?}");
        // every part is valid once the first GNSS fix is in (50 ms latency)
        let late_invalid = rows
            .iter()
            .filter(|r| r.plant.state.t_s > 0.1)
            .filter(|r| r.estimate.unwrap().validity != Validity::ALL)
            .count();
        assert_eq!(late_invalid, 0, "{scenario}");
        assert_eq!(c.rejected, [0; 5], "{scenario}: nothing bad was sent");
    }
}

/// Paper Table 5 (72 km/h DLC, μ = 0.6) on estimated state: lateral and yaw-rate-error RMS
/// within 10 % of the ground-truth run, and the DYC intervenes at the same ticks.
#[test]
fn table_5_on_estimated_state_stays_within_ten_percent_of_ground_truth() {
    for (mpc, dyc) in [
        ("ltv_mpc_60kmh.toml", true),
        ("ampc.toml", false),
        ("ampc.toml", true),
    ] {
        let truth = support::setup("dlc_72kmh.toml", mpc, dyc);
        let (t, t_rows, _) = run(truth.clone());
        let (e, e_rows, _) = run(on_estimate(truth));
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        let label = format!("{mpc} dyc={dyc}");
        assert!(
            rel(e.rms_lateral_error_m, t.rms_lateral_error_m) <= 0.10,
            "{label}: lateral RMS {} vs {}",
            e.rms_lateral_error_m,
            t.rms_lateral_error_m
        );
        assert!(
            rel(e.rms_yaw_rate_error_degps, t.rms_yaw_rate_error_degps) <= 0.10,
            "{label}: yaw-rate error RMS {} vs {}",
            e.rms_yaw_rate_error_degps,
            t.rms_yaw_rate_error_degps
        );
        if dyc {
            let agree = t_rows
                .iter()
                .zip(&e_rows)
                .filter(|(a, b)| a.dyc.active == b.dyc.active)
                .count();
            let share = agree as f64 / t_rows.len() as f64;
            assert!(
                share >= 0.9,
                "{label}: DYC agrees on {share:.3} of the ticks"
            );
            assert!(
                rel(e.time_dyc_active_s, t.time_dyc_active_s) <= 0.15,
                "{label}: DYC active {} s vs {} s",
                e.time_dyc_active_s,
                t.time_dyc_active_s
            );
        }
    }
}

const FROM_S: f64 = 3.0;
const TO_S: f64 = 3.5;

fn with_sensor_fault(sensor: SensorKind, kind: SensorFaultKind) -> SimSetup {
    with_sensor_fault_on(sensor, kind, SensorLink::Bus)
}

fn with_sensor_fault_on(sensor: SensorKind, kind: SensorFaultKind, link: SensorLink) -> SimSetup {
    let mut s = on_estimate(support::setup("dlc_62kmh.toml", "ampc.toml", true));
    s.sensor_link = link;
    s.scenario.sensor_faults.push(SensorFault {
        sensor,
        kind,
        at_s: FROM_S,
        until_s: Some(TO_S),
        offset: 5.0,
    });
    s
}

/// Each sensor stops, sends NaN, or jumps for 0.5 s in the middle of the 62 km/h double lane
/// change, its readings direct or over the bus: the estimator counts it under the right
/// heading (over the bus, what the DBC cannot carry — NaN, a 5 rad steering angle — the
/// bridge's gateway refuses: the estimator has lost it), the flags say what is lost, the
/// DYC's yaw moment stays off while the lateral state is invalid, the car stays stable and on
/// the path, and every flag is back within 0.3 s of the sensor's recovery.
#[test]
fn bad_sensor_input_is_rejected_flagged_and_survived() {
    let (base, _, _) = run(on_estimate(support::setup(
        "dlc_62kmh.toml",
        "ampc.toml",
        true,
    )));
    let kinds = [
        SensorFaultKind::Stop,
        SensorFaultKind::Nan,
        SensorFaultKind::Jump,
    ];
    let cases = SensorKind::ALL
        .into_iter()
        .flat_map(|s| kinds.map(|k| (s, k)));
    for (link, (sensor, kind)) in [SensorLink::Direct, SensorLink::Bus]
        .into_iter()
        .flat_map(|l| cases.clone().map(move |c| (l, c)))
    {
        let label = format!("{} {kind:?} ({})", sensor.name(), link.name());
        let (s, rows, c) = run(with_sensor_fault_on(sensor, kind, link));
        // over the bus the gateway refuses what the DBC cannot carry, and a GNSS reading
        // that is not finite goes on the line as the receiver's no-solution sentences
        let refused_on_bus = link == SensorLink::Bus
            && (kind == SensorFaultKind::Nan
                || (kind == SensorFaultKind::Jump && sensor == SensorKind::Steering));
        let i = match sensor {
            SensorKind::Imu => Sensor::Imu,
            SensorKind::WheelSpeed => Sensor::WheelSpeed,
            SensorKind::Steering => Sensor::Steering,
            SensorKind::Gnss => Sensor::Gnss,
        } as usize;
        match kind {
            // a stop: the sensor is lost after its timeout; GNSS (timeout 0.5 s, the
            // whole window): the position's 1σ more than doubles while it is away
            SensorFaultKind::Stop if sensor == SensorKind::Gnss => {
                let std_at = |t: f64| {
                    rows.iter()
                        .find(|r| r.plant.state.t_s >= t)
                        .unwrap()
                        .estimate
                        .unwrap()
                        .position_std_m
                };
                assert!(std_at(TO_S) > 1.8 * std_at(FROM_S), "{label}")
            }
            SensorFaultKind::Stop => assert!(c.lost_ticks[i] > 0, "{label}: {c:?}"),
            _ if refused_on_bus => assert!(c.lost_ticks[i] >= 5, "{label}: {c:?}"),
            SensorFaultKind::Nan => assert!(c.rejected[i] >= 5, "{label}: {c:?}"),
            // a jump of 5: out of range for the steering (5 rad), gated for the others
            SensorFaultKind::Jump => {
                assert!(c.rejected[i] + c.gated[i] >= 5, "{label}: {c:?}")
            }
        }
        let during = rows
            .iter()
            .filter(|r| (FROM_S + 0.1..TO_S).contains(&r.plant.state.t_s));
        for r in during {
            let v = r.estimate.unwrap().validity;
            if !v.yaw_control_ok() {
                assert_eq!(r.dyc.mz_nm, 0.0, "{label} t {}", r.plant.state.t_s);
            }
            if matches!(sensor, SensorKind::Imu | SensorKind::Steering)
                && kind != SensorFaultKind::Jump
            {
                assert!(
                    !v.has(Validity::LATERAL),
                    "{label} t {}: {v:?}",
                    r.plant.state.t_s
                );
            }
        }
        let after = rows
            .iter()
            .filter(|r| r.plant.state.t_s > TO_S + 0.3)
            .filter(|r| r.estimate.unwrap().validity != Validity::ALL)
            .count();
        assert_eq!(after, 0, "{label}: flags still off after recovery");
        assert!(s.max_abs_beta_deg < 4.0, "{label}: {s:?}");
        assert!(
            s.max_abs_lateral_error_m < base.max_abs_lateral_error_m + 0.3,
            "{label}: {} m",
            s.max_abs_lateral_error_m
        );
    }
}

/// The controllers react to the flags: with a position limit the dead reckoning soon passes
/// (5 cm) and no GNSS for 2 s, AMPC holds δ (status invalid_input, fallback hold) exactly
/// while the position is invalid, and steers again after.
#[test]
fn the_ampc_holds_the_steering_while_the_position_is_invalid() {
    let mut setup = with_sensor_fault(SensorKind::Gnss, SensorFaultKind::Stop);
    setup.scenario.sensor_faults[0].until_s = Some(FROM_S + 2.0);
    setup.estimator.limits.position_std_m = 0.05;
    let (_, rows, _) = run(setup);
    let held: Vec<_> = rows
        .iter()
        .filter(|r| !r.estimate.unwrap().validity.has(Validity::POSITION))
        .collect();
    assert!(held.len() > 20, "position invalid on {} ticks", held.len());
    for r in &held {
        assert_eq!(r.ampc.status, ddev_vehicle::SolverStatus::InvalidInput);
        assert_eq!(r.ampc.fallback, ddev_ampc::Fallback::Hold);
    }
    for w in rows.windows(2) {
        if !w[1].estimate.unwrap().validity.has(Validity::POSITION) {
            assert_eq!(w[1].ampc.delta_rad, w[0].ampc.delta_rad, "δ held");
        }
    }
    let last = rows.last().unwrap();
    assert!(last.ampc.status.is_usable(), "steering again at the end");
}

/// Full drive torque on a slippery road (μ = 0.25, 450 N m on every wheel for 2 s, then
/// coasting): the wheels spin well ahead of the car, the estimator's v_x does not follow
/// them (each wheel's slip is corrected for its torque and weighted down by it, a spinning
/// wheel is gated and the IMU carries v_x).
#[test]
fn wheel_spin_under_drive_torque_does_not_fool_the_speed_estimate() {
    use ddev_estimator::Estimator;
    use ddev_plant::{Commands, Friction, Plant};
    let mut setup = support::setup("dlc_62kmh.toml", "ampc.toml", false);
    setup.scenario.friction = Friction::Uniform { mu: 0.25 };
    let mut plant = Plant::for_scenario(&setup.params, &setup.scenario);
    let mut sensors = setup.scenario.sensor_model(0.01);
    let mut est = Estimator::new(&setup.params, setup.estimator, 0.01);
    let r_w = setup.params.tire.wheel_radius_m;
    let (mut sq_est, mut sq_wheels, mut max_slip, mut n) = (0.0, 0.0, 0.0_f64, 0.0);
    for k in 0..400 {
        let u = Commands {
            torque_nm: [if k < 200 { 450.0 } else { 0.0 }; 4],
            delta_rad: 0.0,
        };
        let o = plant.outputs(&u);
        let mut f = sensors.sample(&o);
        f.torque_nm = Some(o.wheels.motor_torque_nm);
        let e = est.step(&f, 0.25);
        let wheels = o.state.wheel_speed_radps.iter().sum::<f64>() / 4.0 * r_w;
        if k > 10 {
            sq_est += (e.vx_mps - o.state.vx_mps).powi(2);
            sq_wheels += (wheels - o.state.vx_mps).powi(2);
            n += 1.0;
        }
        max_slip = max_slip.max(o.wheels.slip_ratio.iter().copied().fold(0.0, f64::max));
        plant.advance(&u, 10);
    }
    let (rms_est, rms_wheels) = ((sq_est / n).sqrt(), (sq_wheels / n).sqrt());
    println!(
        "max slip {max_slip:.3}, v_x RMS: estimate {rms_est:.4}, mean wheel speed {rms_wheels:.4} m/s"
    );
    assert!(max_slip > 0.05, "the wheels do spin ({max_slip})");
    assert!(
        rms_wheels > 0.5,
        "the wheel speeds alone are off by {rms_wheels} m/s"
    );
    assert!(rms_est <= 0.1, "the estimate is off by {rms_est} m/s");
}
