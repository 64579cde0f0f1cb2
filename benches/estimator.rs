//! The state estimator's step (issue 9 target: p99 ≤ 20 µs, no allocation), replaying the
//! sensor frames of the 72 km/h double lane change (AMPC + DYC, default sensor noise) in
//! order. Baseline in the same run: one plant tick (10 RK4 steps of the two-track model), the
//! other model-heavy computation of a simulated tick.
//!
//! Prints median/p99/max from per-call timing, then runs criterion on the same step.

use ddev_vehicle::config::Load;
use std::hint::black_box;

use criterion::Criterion;
use ddev_benches::{measure, report};
use ddev_estimator::{Estimator, EstimatorConfig};
use ddev_plant::{Commands, Plant};
use ddev_sim::{SimSetup, Simulation};
use ddev_vehicle::SensorFrame;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let load = || -> Result<SimSetup, Box<dyn std::error::Error>> {
        Ok(SimSetup {
            params: ddev_vehicle::VehicleParams::paper()?,
            scenario: ddev_plant::Scenario::load(&root.join("scenarios/dlc_72kmh.toml"))?,
            mpc: ddev_ampc::MpcConfig::load(&root.join("controllers/ampc.toml"))?,
            dyc: ddev_dyc::DycConfig::load(&root.join("controllers/dyc.toml"))?,
            allocator: Default::default(),
            bridge: ddev_vehicle::config::load_toml(&root.join("can/bridge.toml"))?,
            dyc_enabled: true,
            control_period_s: 0.01,
            solver_fault_every: 0,
            state_source: ddev_vehicle::StateSource::Plant,
            sensor_link: ddev_vehicle::SensorLink::Bus,
            estimator: EstimatorConfig::load(&root.join("controllers/estimator.toml"))?,
            mismatch: ddev_sim::Mismatch::default(),
        })
    };
    let setup = match load() {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    // the run's plant states, as the sensors see them
    let Ok(mut sim) = Simulation::new(setup.clone()) else {
        return;
    };
    let mut rows = Vec::new();
    sim.run(|r| rows.push(*r));
    let mut sensors = setup.scenario.sensor_model(0.01);
    let frames: Vec<SensorFrame> = rows
        .iter()
        .map(|r| {
            let mut f = sensors.sample(&r.plant);
            f.torque_nm = Some(r.plant.wheels.motor_torque_nm);
            f
        })
        .collect();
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
    let mut plant = Plant::for_scenario(&setup.params, &setup.scenario);
    let plant0 = plant.clone();
    let p = measure(n / 4, |i| {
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
    });
    report("estimator step", e, "plant tick (10 RK4 steps)", p);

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
