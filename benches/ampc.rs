//! The whole AMPC step (linearise, condense, update, solve) at N_p = 16, 48 and 75, against
//! the naive baseline in the same run: the same problem built into a fresh clarabel solver
//! with default settings every step. States are replayed from a closed-loop run of the
//! 62 km/h double lane change. Also counts heap allocations per step after warm-up, prints
//! the prepare phase alone (the solve is the remainder) and the solver's iterations per step.

use ddev_vehicle::config::Load;
use std::hint::black_box;

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
use ddev_ampc::{Ampc, MpcConfig, MpcQp, QpSolver, Schedule};
use ddev_benches::{measure, report};
use ddev_plant::Scenario;
use ddev_sim::{SimSetup, Simulation};
use ddev_system_tests::{CountingAlloc, allocations_during};
use ddev_vehicle::VehicleParams;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let (Ok(params), Ok(scenario), Ok(mpc)) = (
        VehicleParams::paper(),
        Scenario::load(&root.join("scenarios/dlc_62kmh.toml")),
        MpcConfig::load(&root.join("controllers/ampc.toml")),
    ) else {
        eprintln!("configs not found");
        return;
    };
    // states of a closed-loop run
    let setup = SimSetup {
        params: params.clone(),
        scenario: scenario.clone(),
        mpc: mpc.clone(),
        dyc: match ddev_dyc::DycConfig::load(&root.join("controllers/dyc.toml")) {
            Ok(d) => d,
            Err(e) => return eprintln!("{e}"),
        },
        allocator: Default::default(),
        bridge: match ddev_vehicle::config::load_toml(&root.join("can/bridge.toml")) {
            Ok(b) => b,
            Err(e) => return eprintln!("{e}"),
        },
        dyc_enabled: true,
        control_period_s: 0.01,
        solver_fault_every: 0,
        state_source: ddev_vehicle::StateSource::Plant,
        sensor_link: ddev_vehicle::SensorLink::Bus,
        estimator: match ddev_estimator::EstimatorConfig::load(
            &root.join("controllers/estimator.toml"),
        ) {
            Ok(e) => e,
            Err(e) => return eprintln!("{e}"),
        },
        mismatch: ddev_sim::Mismatch::default(),
    };
    let Ok(mut sim) = Simulation::new(setup) else {
        return;
    };
    let mut states = Vec::new();
    sim.run(|r| {
        states.push(r.plant.ground_truth(0.6));
    });
    let states: Vec<_> = states.into_iter().skip(100).take(500).collect();
    println!(
        "== AMPC step, {} replayed states of the 62 km/h double lane change (mu = 0.6)",
        states.len()
    );
    for np in [16usize, 48, 75] {
        let mut cfg = mpc.clone();
        cfg.schedule = Schedule::Fixed {
            np,
            q_y: 4.0,
            r_delta: 2700.0,
        };
        let path = scenario.build_path();
        let mut runs = Vec::new();
        for solver in [QpSolver::ActiveSet, QpSolver::Clarabel] {
            let mut c = cfg.clone();
            c.qp_solver = solver;
            let Ok(mut ampc) = Ampc::new(&params, c, path.clone(), 0.01) else {
                return;
            };
            // iterations per step in one pass in order, from a fresh controller (the warm
            // start's hit rate: 1 = the previous working set was optimal)
            let mut iterations = std::collections::BTreeMap::new();
            for s in &states {
                *iterations.entry(ampc.step(s).iterations).or_insert(0) += 1;
            }
            let p = measure(4000, |i| {
                black_box(ampc.step(black_box(&states[i % states.len()])));
            });
            let (_, allocs) = allocations_during(|| {
                for s in &states[..100] {
                    black_box(ampc.step(s));
                }
            });
            runs.push((solver, p, allocs, ampc.active_set_giveups(), iterations));
        }
        let Ok(mut prep) = Ampc::new(&params, cfg.clone(), path, 0.01) else {
            return;
        };
        let shape = prep.shape();
        let baseline = measure(1000, |i| {
            if let Some(data) = prep.prepare_qp(&states[i % states.len()]) {
                let a = MpcQp::assemble(&shape, data);
                let settings = DefaultSettings {
                    verbose: false,
                    ..DefaultSettings::default()
                };
                let cones = [NonnegativeConeT(a.b.len())];
                if let Ok(mut s) = DefaultSolver::new(&a.p, &a.q, &a.a, &a.b, &cones, settings) {
                    s.solve();
                    black_box(s.solution.x.first().copied());
                }
            }
        });
        // the phases: prepare (linearise, condense, cost, stability rows) alone; the solve is
        // the step's remainder
        let prepare = measure(4000, |i| {
            black_box(
                prep.prepare_qp(black_box(&states[i % states.len()]))
                    .is_some(),
            );
        });
        report(
            &format!("Np = {np:2}: prepare only"),
            prepare,
            "fresh default clarabel",
            baseline,
        );
        for (solver, p, allocs, giveups, iterations) in runs {
            report(
                &format!("Np = {np:2}, Nc = {}: {solver:?}", mpc.nc),
                p,
                "fresh default clarabel",
                baseline,
            );
            println!(
                "    heap allocations per step after warm-up: {:.1}; active-set hand-overs to clarabel: {giveups}",
                allocs as f64 / 100.0
            );
            println!(
                "    solve (step - prepare) median {:.2} µs; iterations per step (count: steps) {iterations:?}",
                (p.median_ns - prepare.median_ns) / 1000.0
            );
        }
    }
}
