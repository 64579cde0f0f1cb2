//! The whole AMPC step (linearise, condense, update, solve) at N_p = 16, 48 and 75, against
//! the naive baseline in the same run: the same problem built into a fresh clarabel solver
//! with default settings every step. States are replayed from a closed-loop run of the
//! 62 km/h double lane change. Also counts heap allocations per step after warm-up, prints
//! the prepare phase alone (the solve is the remainder) and the solver's iterations per step.

use std::collections::BTreeMap;
use std::hint::black_box;

use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
use ddev_alloc_count::{CountingAlloc, allocations_during};
use ddev_ampc::{Ampc, MpcConfig, MpcQp, QpSolver, Schedule};
use ddev_benches::{Percentiles, closed_loop_setup, measure, report};
use ddev_sim::{SimSetup, Simulation};
use ddev_vehicle::{Path, State, VehicleParams};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// One solver's figures at one N_p: its step's latency, heap allocations in 100 steps after
/// warm-up, hand-overs to clarabel, and iterations per step (count of steps by iterations).
struct SolverRun {
    solver: QpSolver,
    step: Percentiles,
    allocs: u64,
    giveups: u64,
    iterations: BTreeMap<u32, u32>,
}

fn main() {
    let setup = match closed_loop_setup("dlc_62kmh.toml") {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    let (params, scenario, mpc) = (
        setup.params.clone(),
        setup.scenario.clone(),
        setup.mpc.clone(),
    );
    let Some(states) = replayed_states(setup) else {
        return;
    };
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
        let Some(runs) = solver_runs(&params, &cfg, &path, &states) else {
            return;
        };
        let Ok(mut prep) = Ampc::new(&params, cfg.clone(), path, 0.01) else {
            return;
        };
        let baseline = fresh_clarabel(&mut prep, &states);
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
        for run in runs {
            print_run(np, mpc.nc, run, prepare, baseline);
        }
    }
}

/// The plant's states of a closed-loop run (with μ = 0.6), 500 of them after the first 100.
fn replayed_states(setup: SimSetup) -> Option<Vec<State>> {
    let mut sim = Simulation::new(setup).ok()?;
    let mut states = Vec::new();
    sim.run(|r| {
        states.push(r.plant.ground_truth(0.6));
    });
    Some(states.into_iter().skip(100).take(500).collect())
}

/// The step of each QP solver on `states`, each from a fresh controller.
fn solver_runs(
    params: &VehicleParams,
    cfg: &MpcConfig,
    path: &Path,
    states: &[State],
) -> Option<Vec<SolverRun>> {
    let mut runs = Vec::new();
    for solver in [QpSolver::ActiveSet, QpSolver::Clarabel] {
        let mut c = cfg.clone();
        c.qp_solver = solver;
        let mut ampc = Ampc::new(params, c, path.clone(), 0.01).ok()?;
        // iterations per step in one pass in order, from a fresh controller (the warm
        // start's hit rate: 1 = the previous working set was optimal)
        let mut iterations = BTreeMap::new();
        for s in states {
            *iterations.entry(ampc.step(s).iterations).or_insert(0) += 1;
        }
        let step = measure(4000, |i| {
            black_box(ampc.step(black_box(&states[i % states.len()])));
        });
        let (_, allocs) = allocations_during(|| {
            for s in &states[..100] {
                black_box(ampc.step(s));
            }
        });
        runs.push(SolverRun {
            solver,
            step,
            allocs,
            giveups: ampc.active_set_giveups(),
            iterations,
        });
    }
    Some(runs)
}

/// The naive baseline: every step's QP built into a fresh clarabel solver with default
/// settings and solved.
fn fresh_clarabel(prep: &mut Ampc, states: &[State]) -> Percentiles {
    let shape = prep.shape();
    measure(1000, |i| {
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
    })
}

/// One solver's rows of the table.
fn print_run(np: usize, nc: usize, run: SolverRun, prepare: Percentiles, baseline: Percentiles) {
    let SolverRun {
        solver,
        step,
        allocs,
        giveups,
        iterations,
    } = run;
    report(
        &format!("Np = {np:2}, Nc = {nc}: {solver:?}"),
        step,
        "fresh default clarabel",
        baseline,
    );
    println!(
        "    heap allocations per step after warm-up: {:.1}; active-set hand-overs to clarabel: {giveups}",
        allocs as f64 / 100.0
    );
    println!(
        "    solve (step - prepare) median {:.2} µs; iterations per step (count: steps) {iterations:?}",
        (step.median_ns - prepare.median_ns) / 1000.0
    );
}
