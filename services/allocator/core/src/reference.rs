//! clarabel as the reference solver of both allocation problems (checked against the exact
//! active-set solver in the tests; selectable with `solver = "clarabel"`).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};

use crate::problem::{Qp, SoftWeights};

/// What clarabel returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSolution {
    pub u: [f64; 4],
    pub status: SolverStatus,
}

fn settings(tol: f64) -> Option<DefaultSettings<f64>> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .max_iter(400)
        .build()
        .ok()
}

/// Box rows: [I; −I] u + s = [ū; ū], s ≥ 0.
fn box_rows() -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let mut colptr = vec![0];
    let (mut rows, mut vals) = (Vec::new(), Vec::new());
    for j in 0..4 {
        rows.extend([j, 4 + j]);
        vals.extend([1.0, -1.0]);
        colptr.push(rows.len());
    }
    (colptr, rows, vals)
}

/// Upper triangle of a dense symmetric 4×4 as CSC.
fn triu(h: &[[f64; 4]; 4], scale: f64) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let (mut rows, mut vals) = (Vec::new(), Vec::new());
    for j in 0..4 {
        for (i, row) in h.iter().enumerate().take(j + 1) {
            rows.push(i);
            vals.push(row[j] * scale);
        }
        colptr.push(rows.len());
    }
    CscMatrix::new(4, 4, colptr, rows, vals)
}

/// Exact problems are solved to 1e-12; the lifted soft problem, whose objective spans many
/// orders of magnitude, to 1e-10 (tighter, clarabel sometimes stops short of "solved").
fn solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    tol: f64,
) -> Option<ReferenceSolution> {
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings(tol)?).ok()?;
    solver.solve();
    let x = &solver.solution.x;
    Some(ReferenceSolution {
        u: [x[0], x[1], x[2], x[3]],
        status: solver.solution.status,
    })
}

/// The exact problem (equality + box) with clarabel; the cost is scaled to O(1).
pub fn solve_exact(qp: &Qp) -> Option<ReferenceSolution> {
    let scale = 4.0 / qp.w.iter().sum::<f64>();
    let mut h = [[0.0; 4]; 4];
    for i in 0..4 {
        h[i][i] = 2.0 * qp.w[i];
    }
    let p = triu(&h, scale);
    // A = [B; I; −I], cones: zero (2), nonnegative (8)
    let (bcol, brow, bval) = box_rows();
    let mut colptr = vec![0];
    let (mut rows, mut vals) = (Vec::new(), Vec::new());
    for j in 0..4 {
        rows.extend([0, 1]);
        vals.extend([qp.b[0][j], qp.b[1][j]]);
        for k in bcol[j]..bcol[j + 1] {
            rows.push(brow[k] + 2);
            vals.push(bval[k]);
        }
        colptr.push(rows.len());
    }
    let a = CscMatrix::new(10, 4, colptr, rows, vals);
    let mut b = vec![qp.demand[0], qp.demand[1]];
    b.extend(qp.ub);
    b.extend(qp.ub);
    solve(
        &p,
        &[0.0; 4],
        &a,
        &b,
        &[ZeroConeT(2), NonnegativeConeT(8)],
        1e-12,
    )
}

/// The soft problem with clarabel, in its well-conditioned lifted form: variables
/// [u, ê_F, ê_M] with the residuals normalised by their reference sizes,
/// min Σ w u² + ρ_F ê_F² + ρ_M ê_M²  s.t.  b_F·u/F_ref − ê_F = F_x/F_ref,
/// b_M·u/M_ref − ê_M = M_z/M_ref, |u| ≤ ū — the same optimum as the box QP of
/// [`Qp::soft_quadratic`], whose Hessian is nearly rank 2.
pub fn solve_soft(qp: &Qp, weights: &SoftWeights) -> Option<ReferenceSolution> {
    let scale = 4.0 / qp.w.iter().sum::<f64>();
    let diag = [
        qp.w[0],
        qp.w[1],
        qp.w[2],
        qp.w[3],
        weights.fx_weight,
        weights.mz_weight,
    ];
    let p = CscMatrix::new(
        6,
        6,
        (0..=6).collect(),
        (0..6).collect(),
        diag.iter().map(|d| 2.0 * d * scale).collect(),
    );
    let refs = [weights.fx_ref_n, weights.mz_ref_nm];
    // A = [[B/ref, −I]; [I, 0]; [−I, 0]]
    let mut colptr = vec![0];
    let (mut rows, mut vals) = (Vec::new(), Vec::new());
    for j in 0..4 {
        rows.extend([0, 1, 2 + j, 6 + j]);
        vals.extend([qp.b[0][j] / refs[0], qp.b[1][j] / refs[1], 1.0, -1.0]);
        colptr.push(rows.len());
    }
    for k in 0..2 {
        rows.push(k);
        vals.push(-1.0);
        colptr.push(rows.len());
    }
    let a = CscMatrix::new(10, 6, colptr, rows, vals);
    let mut b = vec![qp.demand[0] / refs[0], qp.demand[1] / refs[1]];
    b.extend(qp.ub);
    b.extend(qp.ub);
    let sol = solve(
        &p,
        &[0.0; 6],
        &a,
        &b,
        &[ZeroConeT(2), NonnegativeConeT(8)],
        1e-10,
    )?;
    Some(ReferenceSolution {
        u: polish_soft(qp, weights, sol.u),
        ..sol
    })
}

/// Polishing (as OSQP does): an interior point stops a little inside the bounds it will end
/// on. Take the bounds clarabel's solution is within 1e-3 of as active, solve the soft
/// problem's stationarity on the other wheels exactly (a wheel that leaves the box joins the
/// active set), and keep that point when it is not worse; else clarabel's own.
pub fn polish_soft(qp: &Qp, weights: &SoftWeights, u: [f64; 4]) -> [f64; 4] {
    let (h, g) = qp.soft_quadratic(weights);
    let mut active = [0.0_f64; 4]; // −1, 0, +1: at the lower bound, free, at the upper bound
    for i in 0..4 {
        if qp.ub[i] - u[i].abs() <= 1e-3 * qp.ub[i].max(1.0) {
            active[i] = u[i].signum();
        }
    }
    // a few refinements: a free wheel that leaves the box joins the active set
    for _ in 0..4 {
        let mut m = nalgebra::Matrix4::<f64>::zeros();
        let mut rhs = nalgebra::Vector4::<f64>::zeros();
        for i in 0..4 {
            if active[i] != 0.0 {
                m[(i, i)] = 1.0;
                rhs[i] = qp.ub[i] * active[i];
            } else {
                for j in 0..4 {
                    m[(i, j)] = h[i][j];
                }
                rhs[i] = -g[i];
            }
        }
        let Some(x) = m.lu().solve(&rhs) else {
            return u;
        };
        let p = [x[0], x[1], x[2], x[3]];
        match (0..4).find(|&i| p[i].abs() > qp.ub[i] * (1.0 + 1e-12)) {
            Some(i) => active[i] = p[i].signum(),
            None => {
                let (cp, cu) = (qp.soft_cost(&p, weights), qp.soft_cost(&u, weights));
                return if cp <= cu * (1.0 + 1e-12) + 1e-15 {
                    p
                } else {
                    u
                };
            }
        }
    }
    u
}
