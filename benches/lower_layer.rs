//! Lower layer: allocator solve and DYC step, each against its baseline in the same run.
//!
//! - allocator: the exact active-set solver vs clarabel on the same QPs (feasible and
//!   saturated demands, loads from load transfer);
//! - DYC step: the scheduled gains vs the same step solving its Riccati equation every tick.
//!
//! Prints median/p99/max from per-call timing, then runs criterion on the same functions.

use ddev_vehicle::config::Load;
use std::hint::black_box;

use criterion::Criterion;
use ddev_allocator::{AllocationInput, Allocator, AllocatorConfig, SolverChoice, reference};
use ddev_benches::{Lcg, measure, report};
use ddev_dyc::{Dyc, DycConfig, DycInput, LqrGains, PathErrors};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::two_dof::TwoDof;
use nalgebra::Matrix2;

fn inputs(alloc: &Allocator, n: usize) -> Vec<AllocationInput> {
    let mut rng = Lcg(7);
    (0..n)
        .map(|_| {
            let ax = 4.0 * rng.next_f64() - 2.0;
            let ay = 10.0 * rng.next_f64() - 5.0;
            AllocationInput {
                fx_n: 6000.0 * rng.next_f64() - 1000.0, // some beyond reach
                mz_nm: 8000.0 * rng.next_f64() - 4000.0,
                wheel_load_n: alloc.wheel_loads_from_accel(ax, ay),
                mu: [0.6; 4],
                available: [true; 4],
            }
        })
        .collect()
}

fn dyc_inputs(n: usize) -> Vec<DycInput> {
    let mut rng = Lcg(11);
    (0..n)
        .map(|_| DycInput {
            vx_mps: 5.0 + 20.0 * rng.next_f64(),
            yaw_rate_radps: 0.6 * rng.next_f64() - 0.3,
            beta_rad: 0.1 * rng.next_f64() - 0.05,
            beta_rate_radps: 0.4 * rng.next_f64() - 0.2,
            delta_rad: 0.1 * rng.next_f64() - 0.05,
            mu: 0.6,
            target_speed_mps: 20.0,
            target_accel_mps2: 0.0,
            coasting: false,
            yaw_control_enabled: true,
            lateral_state_ok: true,
            steering_failed: false,
            path: PathErrors {
                lateral_error_m: 0.0,
                course_error_rad: 0.0,
            },
        })
        .collect()
}

/// Per-call timings of this many calls (a quarter of them for the slower baselines).
const CALLS: usize = 20_000;

fn main() {
    let Ok(params) = VehicleParams::paper() else {
        return;
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/controllers");
    let (Ok(acfg), Ok(dcfg)) = (
        AllocatorConfig::load(&root.join("allocator.toml")),
        DycConfig::load(&root.join("dyc.toml")),
    ) else {
        return;
    };
    let active = Allocator::new(&params, acfg);
    let clar = Allocator::new(
        &params,
        AllocatorConfig {
            solver: SolverChoice::Clarabel,
            ..acfg
        },
    );
    let ins = inputs(&active, 1000);

    println!("== lower layer, per-call latency (same run, same inputs)");
    allocator_latency(&active, &clar, &ins);
    let Ok(mut dyc) = Dyc::new(&params, dcfg, 0.01) else {
        return;
    };
    let dins = dyc_inputs(1000);
    dyc_latency(&params, dcfg, &mut dyc, &dins);
    criterion_runs(&active, &clar, &ins, &mut dyc, &dins);
}

/// The allocator's active-set solver against clarabel, the whole allocation and the exact
/// QP alone.
fn allocator_latency(active: &Allocator, clar: &Allocator, ins: &[AllocationInput]) {
    let n = CALLS;
    let a = measure(n, |i| {
        black_box(active.allocate(black_box(&ins[i % ins.len()])));
    });
    let c = measure(n / 4, |i| {
        black_box(clar.allocate(black_box(&ins[i % ins.len()])));
    });
    report("allocator active-set", a, "allocator clarabel", c);
    let qps: Vec<_> = ins.iter().map(|x| active.problem(x)).collect();
    let ce = measure(n / 4, |i| {
        black_box(reference::solve_exact(black_box(&qps[i % qps.len()])));
    });
    let ae = measure(n, |i| {
        black_box(ddev_allocator::active_set::solve_exact(black_box(
            &qps[i % qps.len()],
        )));
    });
    report(
        "  exact QP only: active-set",
        ae,
        "  exact QP only: clarabel",
        ce,
    );
}

/// The DYC's step with scheduled gains against the same step designing its LQR every tick,
/// and against a step whose B1, B2 do not follow μ.
fn dyc_latency(params: &VehicleParams, dcfg: DycConfig, dyc: &mut Dyc, dins: &[DycInput]) {
    let n = CALLS;
    let d = measure(n, |i| {
        black_box(dyc.step(black_box(&dins[i % dins.len()])));
    });
    let q = Matrix2::new(dcfg.lqr.q_beta, 0.0, 0.0, dcfg.lqr.q_yaw_rate);
    let fresh = measure(n / 4, |i| {
        // the naive step: design the LQR at this speed, then the same step
        let m = TwoDof::linear(params, dins[i % dins.len()].vx_mps);
        black_box(LqrGains::design(&m.a, &m.b, &m.e, &q, dcfg.lqr.r_mz).ok());
        black_box(dyc.step(black_box(&dins[i % dins.len()])));
    });
    report(
        "DYC step (scheduled gains)",
        d,
        "DYC step + CARE every tick",
        fresh,
    );
    // what B1, B2 following μ (`design_mu`, the friction-aware DYC) costs: the same step
    // with them fixed
    let mut fixed_cfg = dcfg;
    fixed_cfg.intervention.design_mu = None;
    if let Ok(mut fixed) = Dyc::new(params, fixed_cfg, 0.01) {
        let f = measure(n, |i| {
            black_box(fixed.step(black_box(&dins[i % dins.len()])));
        });
        report(
            "DYC step (B1, B2 following mu)",
            d,
            "DYC step, B1, B2 fixed",
            f,
        );
    }
}

/// criterion on the same functions.
fn criterion_runs(
    active: &Allocator,
    clar: &Allocator,
    ins: &[AllocationInput],
    dyc: &mut Dyc,
    dins: &[DycInput],
) {
    let mut crit = Criterion::default().configure_from_args();
    let mut g = crit.benchmark_group("lower_layer");
    let mut k = 0usize;
    g.bench_function("allocator_active_set", |b| {
        b.iter(|| {
            k += 1;
            active.allocate(black_box(&ins[k % ins.len()]))
        })
    });
    g.bench_function("allocator_clarabel", |b| {
        b.iter(|| {
            k += 1;
            clar.allocate(black_box(&ins[k % ins.len()]))
        })
    });
    g.bench_function("dyc_step", |b| {
        b.iter(|| {
            k += 1;
            dyc.step(black_box(&dins[k % dins.len()]))
        })
    });
    g.finish();
    crit.final_summary();
}
