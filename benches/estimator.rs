//! The state estimator's step (its target: p99 ≤ 20 µs, no allocation), replaying the
//! sensor frames of the 72 km/h double lane change (AMPC + DYC, default sensor noise) in
//! order. Baseline in the same run: one plant tick (10 RK4 steps of the two-track model), the
//! other model-heavy computation of a simulated tick.
//!
//! Prints median/p99/max from per-call timing, then runs criterion on the same step.

use std::hint::black_box;

use criterion::Criterion;
use ddev_benches::{Percentiles, closed_loop_setup, measure, report};
use ddev_estimator::Estimator;
use ddev_plant::{Commands, Plant};
use ddev_sim::{SimRow, SimSetup, Simulation};
use ddev_vehicle::SensorFrame;

fn main() {
    let setup = match closed_loop_setup("dlc_72kmh.toml") {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    // the run's plant states, as the sensors see them
    let Some((rows, frames)) = sensor_frames(&setup) else {
        return;
    };
    let fresh = Estimator::new(&setup.params, setup.estimator, 0.01);
    let mut est = fresh.clone();
    let n = 40_000;

    println!("== estimator step, per-call latency (same run)");
    let e = measure(n, |i| {
        let k = i % frames.len();
        if k == 0 {
            est = fresh.clone();
        }
        black_box(est.step(black_box(&frames[k]), 0.6));
    });
    let p = plant_tick_latency(&setup, &rows, n / 4);
    report("estimator step", e, "plant tick (10 RK4 steps)", p);
    criterion_runs(&fresh, &frames);
}

/// The rows of the closed-loop run, and the sensors' frame of each row's plant state with
/// the inverters' torques.
fn sensor_frames(setup: &SimSetup) -> Option<(Vec<SimRow>, Vec<SensorFrame>)> {
    let mut sim = Simulation::new(setup.clone()).ok()?;
    let mut rows = Vec::new();
    sim.run(|r| rows.push(*r));
    let mut sensors = setup.scenario.sensor_model(0.01);
    let frames = rows
        .iter()
        .map(|r| {
            let mut f = sensors.sample(&r.plant);
            f.torque_nm = Some(r.plant.wheels.motor_torque_nm);
            f
        })
        .collect();
    Some((rows, frames))
}

/// The baseline: one plant tick (outputs, then 10 RK4 steps) with the run's commands, `n`
/// calls, the plant back at its start whenever the rows start over.
fn plant_tick_latency(setup: &SimSetup, rows: &[SimRow], n: usize) -> Percentiles {
    let mut plant = Plant::for_scenario(&setup.params, &setup.scenario);
    let plant0 = plant.clone();
    measure(n, |i| {
        let k = i % rows.len();
        if k == 0 {
            plant = plant0.clone();
        }
        let u = Commands {
            torque_nm: rows[k].torque_nm,
            delta_rad: rows[k].ampc.delta_rad,
        };
        black_box(plant.outputs(&u));
        plant.advance(&u, 10);
    })
}

/// criterion on the same step.
fn criterion_runs(fresh: &Estimator, frames: &[SensorFrame]) {
    let mut crit = Criterion::default().configure_from_args();
    let mut g = crit.benchmark_group("estimator");
    let mut k = 0usize;
    let mut est = fresh.clone();
    g.bench_function("estimator_step", |b| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            if k == 0 {
                est = fresh.clone();
            }
            est.step(black_box(&frames[k]), 0.6)
        })
    });
    g.finish();
    crit.final_summary();
}
