//! The whole AMPC step (linearise, condense, update, solve) at N_p = 16, 48 and 75, against
//! the naive baseline in the same run: the same problem built into a fresh clarabel solver
//! with default settings every step. States are replayed from a closed-loop run of the
//! 62 km/h double lane change. Also counts heap allocations per step after warm-up.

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

fn cfg_sched(np: usize) -> Schedule { Schedule::Fixed { np, q_y: 4.0, r_delta: 2700.0 } }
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
        estimator: match ddev_estimator::EstimatorConfig::load(
            &root.join("controllers/estimator.toml"),
        ) {
            Ok(e) => e,
            Err(e) => return eprintln!("{e}"),
        },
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
            let p = measure(4000, |i| {
                black_box(ampc.step(black_box(&states[i % states.len()])));
            });
            let (_, allocs) = allocations_during(|| {
                for s in &states[..100] {
                    black_box(ampc.step(s));
                }
            });
            runs.push((solver, p, allocs, ampc.active_set_giveups()));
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
        let prep_only = measure(4000, |i| {
            black_box(prep.prepare_qp(black_box(&states[i % states.len()])).is_some());
        });
        report(&format!("Np = {np:2}: prepare only"), prep_only, "fresh default clarabel", baseline);
        {
            let mut c = mpc.clone();
            c.schedule = cfg_sched(np);
            let mut a = Ampc::new(&params, c, scenario.build_path(), 0.01).unwrap();
            let mut hist = std::collections::BTreeMap::new();
            for s in &states { *hist.entry(a.step(s).iterations).or_insert(0) += 1; }
            println!("    iterations histogram: {hist:?}");
        }
        for (solver, p, allocs, giveups) in runs {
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
        }
    }
}
