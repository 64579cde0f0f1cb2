//! The AMPC's exact active-set solver (warm-started, as it runs) against clarabel on the
//! states of a recorded closed loop (the 62 km/h double lane change, μ = 0.6, as the AMPC
//! bench replays them), at N_p = 16, 48 and 75.
//!
//! An interior-point solution is only as close to the optimum as its tolerance allows
//! (|Δz| ~ √(gap / λ_min(H)), about 1e-4 here), so clarabel's answer is made exact the way
//! OSQP polishes its own: the rows clarabel finds active (dual above slack) define an
//! equality-constrained QP, solved here with nalgebra's SVD on the full KKT system — a
//! computation independent of the active-set code. The active-set solution must equal that
//! polished clarabel solution to 1e-8 on every step.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_ampc::{Ampc, DenseQpData, Fallback, MpcQp, Schedule};
use ddev_sim::Simulation;
use nalgebra::{DMatrix, DVector};

/// Clarabel's solution of `data`, polished on its active rows: the first of three guesses of
/// the active set (dual above slack; slack below 1e-8; below 1e-6), corrected a few times,
/// whose equality-constrained solution is a KKT point (feasible to 1e-9, multipliers ≥
/// −1e-9), hence the optimum (H is positive definite). `None` if clarabel did not solve it or
/// no guess gives a KKT point.
fn polished_clarabel(shape: &ddev_ampc::QpShape, data: &ddev_ampc::QpData) -> Option<Vec<f64>> {
    let shape = ddev_ampc::QpShape {
        tolerance: 1e-10,
        max_iter: 200,
        time_limit_s: f64::INFINITY,
        ..*shape
    };
    let mut qp = MpcQp::new(shape, data).ok()?;
    if qp.solve(data).status != clarabel::solver::SolverStatus::Solved {
        return None;
    }
    let (n, m) = (shape.nc + 1, MpcQp::n_rows(&shape));
    let DenseQpData { h, g, a, b } = DenseQpData::of(&shape, data);
    let (s, z) = qp.slacks_and_duals();
    let guesses: [&dyn Fn(usize) -> bool; 3] =
        [&|i| z[i] > s[i], &|i| s[i] < 1e-8, &|i| s[i] < 1e-6];
    guesses.iter().find_map(|active| {
        let mut rows: Vec<usize> = (0..m).filter(|&i| active(i)).collect();
        // a few corrections of a near-miss guess: add violated rows, drop negative multipliers
        for _ in 0..4 {
            let (x, lambda) = equality_solution(n, &h, &g, &a, &b, &rows)?;
            let violated: Vec<usize> = (0..m)
                .filter(|&i| (0..n).map(|c| a[i * n + c] * x[c]).sum::<f64>() > b[i] + 1e-9)
                .collect();
            let negative: Vec<usize> = (0..rows.len()).filter(|&j| lambda[j] < -1e-9).collect();
            if violated.is_empty() && negative.is_empty() {
                return Some(x);
            }
            for j in negative.into_iter().rev() {
                rows.remove(j);
            }
            rows.extend(violated);
        }
        None
    })
}

/// The minimum of ½ zᵀHz + gᵀz on A_rows z = b_rows and its multipliers (nalgebra's full-pivot
/// LU on the KKT system); `None` if that system is singular.
fn equality_solution(
    n: usize,
    h: &[f64],
    g: &[f64],
    a: &[f64],
    b: &[f64],
    rows: &[usize],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let k = n + rows.len();
    let mut kkt = DMatrix::zeros(k, k);
    let mut rhs = DVector::zeros(k);
    for r in 0..n {
        for c in 0..n {
            kkt[(r, c)] = h[r * n + c];
        }
        rhs[r] = -g[r];
    }
    for (j, &row) in rows.iter().enumerate() {
        for c in 0..n {
            kkt[(n + j, c)] = a[row * n + c];
            kkt[(c, n + j)] = a[row * n + c];
        }
        rhs[n + j] = b[row];
    }
    let sol = kkt.full_piv_lu().solve(&rhs)?;
    Some((
        sol.rows(0, n).iter().copied().collect(),
        sol.rows(n, rows.len()).iter().copied().collect(),
    ))
}

#[test]
fn the_active_set_solutions_equal_polished_clarabel_on_the_recorded_states() {
    let setup = support::setup("dlc_62kmh.toml", "ampc.toml", true);
    let (params, mpc, path) = (
        setup.params.clone(),
        setup.mpc.clone(),
        setup.scenario.build_path(),
    );
    let mut sim = Simulation::new(setup).unwrap();
    let mut states = Vec::new();
    sim.run(|r| states.push(r.plant.ground_truth(0.6)));
    let states: Vec<_> = states.into_iter().skip(100).take(500).collect();
    for np in [16, 48, 75] {
        let mut cfg = mpc.clone();
        // no wall-clock limit on a fallback solve: the test is deterministic under load
        cfg.time_limit_fraction = 0.0;
        cfg.schedule = Schedule::Fixed {
            np,
            q_y: 4.0,
            r_delta: 2700.0,
        };
        let mut ampc = Ampc::new(&params, cfg, path.clone(), 0.01).unwrap();
        let shape = ampc.shape();
        let (mut compared, mut worst, mut warm) = (0, 0.0_f64, 0);
        for (k, s) in states.iter().enumerate() {
            let out = ampc.step(s);
            assert_eq!(
                out.fallback,
                Fallback::None,
                "N_p = {np}, state {k}: solved"
            );
            warm += usize::from(out.iterations == 1);
            let ws = ampc.workspace();
            let Some(reference) = polished_clarabel(&shape, &ws.qp) else {
                continue;
            };
            let mine: Vec<f64> = ws.delta_u.iter().copied().chain([out.slack]).collect();
            let diff = mine
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                diff <= 1e-8,
                "N_p = {np}, state {k}: |z − z_clarabel| = {diff:e}\n{mine:?}\n{reference:?}"
            );
            worst = worst.max(diff);
            compared += 1;
        }
        println!("N_p = {np}: {compared} compared, worst {worst:e}, {warm} warm one-step solves");
        assert!(
            compared >= 495,
            "N_p = {np}: only {compared} of 500 compared"
        );
        assert!(ampc.active_set_giveups() == 0, "no hand-over to clarabel");
    }
}
