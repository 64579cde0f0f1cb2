//! Allocation QP: golden vectors, clarabel equivalence, properties, faults and bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_allocator::problem::Qp;
use ddev_allocator::{
    AllocationInput, AllocationStatus, Allocator, AllocatorConfig, InputError, SolverChoice,
    active_set, reference,
};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;
use proptest::prelude::*;

fn allocator(solver: SolverChoice) -> Allocator {
    let cfg = AllocatorConfig {
        solver,
        ..AllocatorConfig::default()
    };
    Allocator::new(&VehicleParams::paper().unwrap(), cfg)
}

fn input(fx: f64, mz: f64, fz: [f64; 4], mu: f64) -> AllocationInput {
    AllocationInput {
        fx_n: fx,
        mz_nm: mz,
        wheel_load_n: fz,
        mu: [mu; 4],
        available: [true; 4],
    }
}

#[test]
fn the_config_file_loads() {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../configs/controllers/allocator.toml"
    );
    let cfg = AllocatorConfig::load(std::path::Path::new(p)).unwrap();
    assert_eq!(cfg, AllocatorConfig::default());
}

#[test]
fn matches_the_golden_vectors() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/alloc_golden.json"
    ))
    .unwrap();
    let g: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mu = g["mu"].as_f64().unwrap();
    let arr = |v: &serde_json::Value| -> [f64; 4] {
        let a: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        [a[0], a[1], a[2], a[3]]
    };
    let mut params = VehicleParams::paper().unwrap();
    assert_eq!(params.tire.wheel_radius_m, g["r"].as_f64().unwrap());
    assert_eq!(params.chassis.track_width_m, g["d"].as_f64().unwrap());
    for case in g["cases"].as_array().unwrap() {
        params.motor.peak_torque_nm = case["umax"].as_f64().unwrap();
        for solver in [SolverChoice::ActiveSet, SolverChoice::Clarabel] {
            let alloc = Allocator::new(
                &params,
                AllocatorConfig {
                    solver,
                    ..Default::default()
                },
            );
            let inp = input(
                case["Fx"].as_f64().unwrap(),
                case["Mz"].as_f64().unwrap(),
                arr(&case["Fz"]),
                mu,
            );
            let out = alloc.allocate(&inp);
            let want = arr(&case["u_exact"]);
            assert_eq!(out.status, AllocationStatus::Exact);
            for i in 0..4 {
                assert!(
                    (out.torque_nm[i] - want[i]).abs() < 1e-6,
                    "{solver:?} {}: wheel {i}",
                    case["name"]
                );
            }
            // the cost in the golden file is Σ u²/(μ F_z)² (torque over force); ours divides
            // by the torque μ F_z r, so it is smaller by r²
            let j = case["J_exact"].as_f64().unwrap();
            let r = params.tire.wheel_radius_m;
            assert!((out.adhesion_cost * r * r - j).abs() < 1e-9 * j.max(1.0));
        }
    }
}

#[test]
fn a_faulty_motor_gets_zero_and_the_other_three_reallocate() {
    let a = allocator(SolverChoice::ActiveSet);
    let mut inp = input(1500.0, 800.0, [4960.0, 4960.0, 4163.0, 4163.0], 0.6);
    inp.available = [true, true, false, true];
    let out = a.allocate(&inp);
    assert_eq!(out.status, AllocationStatus::Exact);
    assert_eq!(out.torque_nm[2], 0.0);
    assert!((out.achieved[0] - 1500.0).abs() < 1e-6 && (out.achieved[1] - 800.0).abs() < 1e-6);
    let c = allocator(SolverChoice::Clarabel).allocate(&inp);
    for i in 0..4 {
        assert!((c.torque_nm[i] - out.torque_nm[i]).abs() < 1e-6);
    }
}

#[test]
fn bad_input_gives_an_explicit_status_and_zero_torque() {
    let a = allocator(SolverChoice::ActiveSet);
    let ok = input(1000.0, 500.0, [4960.0, 4960.0, 4163.0, 4163.0], 0.6);
    let cases = [
        (
            AllocationInput {
                fx_n: f64::NAN,
                ..ok
            },
            InputError::DemandNotFinite,
        ),
        (
            AllocationInput {
                mz_nm: f64::INFINITY,
                ..ok
            },
            InputError::DemandNotFinite,
        ),
        (
            AllocationInput {
                wheel_load_n: [4960.0, f64::NAN, 4163.0, 4163.0],
                ..ok
            },
            InputError::BadWheelLoad,
        ),
        (
            AllocationInput {
                wheel_load_n: [4960.0, 4960.0, 0.0, 4163.0],
                ..ok
            },
            InputError::BadWheelLoad,
        ),
        (
            AllocationInput {
                wheel_load_n: [4960.0, 4960.0, 4163.0, -10.0],
                ..ok
            },
            InputError::BadWheelLoad,
        ),
        (
            AllocationInput {
                mu: [0.6, 0.6, 0.0, 0.6],
                ..ok
            },
            InputError::BadFriction,
        ),
        (
            AllocationInput {
                mu: [0.6, -0.1, 0.6, 0.6],
                ..ok
            },
            InputError::BadFriction,
        ),
        (
            AllocationInput {
                mu: [f64::NAN; 4],
                ..ok
            },
            InputError::BadFriction,
        ),
    ];
    for (inp, err) in cases {
        let out = a.allocate(&inp);
        assert_eq!(out.status, AllocationStatus::InvalidInput(err));
        assert_eq!(out.torque_nm, [0.0; 4]);
    }
    assert_eq!(a.allocate(&ok).status, AllocationStatus::Exact);
}

#[test]
fn load_transfer_estimate_unloads_the_inner_wheels() {
    let a = allocator(SolverChoice::ActiveSet);
    let fz = a.wheel_loads_from_accel(0.0, 5.0);
    assert!(fz[1] > fz[0] && fz[3] > fz[2]);
    let lifted = a.wheel_loads_from_accel(0.0, 60.0);
    assert!(lifted.iter().all(|f| *f > 0.0), "never zero: {lifted:?}");
}

/// Random loads, friction and a torque bound.
fn qp_strategy() -> impl Strategy<Value = ([f64; 4], f64, f64)> {
    (
        prop::array::uniform4(1500.0..8000.0f64),
        0.15..1.1f64,
        200.0..900.0f64,
    )
}

fn allocator_with(t_max: f64) -> (Allocator, Allocator) {
    let mut p = VehicleParams::paper().unwrap();
    p.motor.peak_torque_nm = t_max;
    let mk = |solver| {
        Allocator::new(
            &p,
            AllocatorConfig {
                solver,
                ..Default::default()
            },
        )
    };
    (mk(SolverChoice::ActiveSet), mk(SolverChoice::Clarabel))
}

proptest! {
    // a fixed seed: CI runs the same 300 cases every time (a new seed is a code change)
    #![proptest_config(ProptestConfig {
        cases: 300,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261213),
        failure_persistence: None,
        .. ProptestConfig::default()
    })]

    #[test]
    fn feasible_demands_are_met_exactly_within_bounds_at_no_more_than_clarabels_cost(
        (fz, mu, t_max) in qp_strategy(),
        frac in prop::array::uniform4(-0.98..0.98f64),
    ) {
        let (a, c) = allocator_with(t_max);
        // a demand produced by torques inside the box is feasible by construction
        let probe = a.problem(&input(0.0, 0.0, fz, mu));
        let u_true = [0, 1, 2, 3].map(|i| frac[i] * probe.ub[i]);
        let [fx, mz] = probe.apply(&u_true);
        let inp = input(fx, mz, fz, mu);
        let out = a.allocate(&inp);
        prop_assert_eq!(out.status, AllocationStatus::Exact);
        prop_assert!((out.achieved[0] - fx).abs() < 1e-6 && (out.achieved[1] - mz).abs() < 1e-6);
        for i in 0..4 {
            prop_assert!(out.torque_nm[i].abs() <= out.bound_nm[i] + 1e-9);
        }
        let qp = a.problem(&inp);
        let clar = reference::solve_exact(&qp).unwrap();
        prop_assert!(out.adhesion_cost <= qp.cost(&clar.u) * (1.0 + 1e-7) + 1e-12);
        let co = c.allocate(&inp);
        for i in 0..4 {
            prop_assert!((co.torque_nm[i] - out.torque_nm[i]).abs() < 1e-6, "wheel {}: {} vs {}", i, co.torque_nm[i], out.torque_nm[i]);
        }
    }

    #[test]
    fn infeasible_demands_respect_bounds_and_meet_mz_before_fx(
        (fz, mu, t_max) in qp_strategy(),
        mz_frac in -0.9..0.9f64,
        fx_excess in 1.05..3.0f64,
    ) {
        let (a, c) = allocator_with(t_max);
        let probe = a.problem(&input(0.0, 0.0, fz, mu));
        let mz_cap: f64 = (0..4).map(|i| probe.b[1][i].abs() * probe.ub[i]).sum();
        let fx_cap: f64 = (0..4).map(|i| probe.b[0][i] * probe.ub[i]).sum();
        let (fx, mz) = (fx_excess * fx_cap, mz_frac * mz_cap);
        let inp = input(fx, mz, fz, mu);
        let out = a.allocate(&inp);
        prop_assert_eq!(out.status, AllocationStatus::Saturated);
        for i in 0..4 {
            prop_assert!(out.torque_nm[i].abs() <= out.bound_nm[i] + 1e-9);
        }
        // Mz is reachable on its own, so it is met (to the soft weights' 1e-3 trade-off);
        // the shortfall goes to Fx
        let mz_err = (out.achieved[1] - mz).abs();
        let fx_err = (out.achieved[0] - fx).abs();
        prop_assert!(mz_err < 1e-2 * mz_cap.max(1.0) && mz_err < 0.05 * fx_err + 1.0, "mz_err {} fx_err {}", mz_err, fx_err);
        // clarabel solves the same soft problem to the same point
        let co = c.allocate(&inp);
        prop_assert_eq!(co.status, AllocationStatus::Saturated);
        let qp = a.problem(&inp);
        let soft = AllocatorConfig::default().soft;
        prop_assert!(qp.soft_cost(&out.torque_nm, &soft) <= qp.soft_cost(&co.torque_nm, &soft) * (1.0 + 1e-6) + 1e-9);
        // clarabel's soft solution, polished on its own active bounds (reference::polish_soft),
        // equals the exact enumeration to 1e-4 of the motor torque (1e-6 N m in most cases;
        // the rest are nearly flat directions only the tiny tire-usage weights decide); the
        // enumeration is never worse in objective (above)
        for i in 0..4 {
            prop_assert!((co.torque_nm[i] - out.torque_nm[i]).abs() < 1e-4 * t_max, "wheel {}: {} vs {}", i, co.torque_nm[i], out.torque_nm[i]);
        }
        prop_assert!((co.achieved[1] - out.achieved[1]).abs() < 1e-3 && (co.achieved[0] - out.achieved[0]).abs() < 1e-2);
    }
}

#[test]
fn exact_and_soft_agree_where_the_demand_is_just_reachable() {
    // on the boundary the soft optimum approaches the exact one
    let (a, _) = allocator_with(500.0);
    let fz = [4960.0, 4960.0, 4163.0, 4163.0];
    let probe: Qp = a.problem(&input(0.0, 0.0, fz, 0.6));
    let fx_cap: f64 = (0..4).map(|i| probe.b[0][i] * probe.ub[i]).sum();
    let exact = active_set::solve_exact(&a.problem(&input(0.999 * fx_cap, 0.0, fz, 0.6))).unwrap();
    let soft = active_set::solve_soft(
        &a.problem(&input(1.001 * fx_cap, 0.0, fz, 0.6)),
        &Default::default(),
    );
    for i in 0..4 {
        assert!((exact[i] - soft[i]).abs() < 0.01 * probe.ub[i]);
    }
}
