//! The AMPC's linear algebra on its own problems: the embedded `ampc.toml` with N_p fixed at
//! 16, 48 and 75 (Q_y 4, R_Δδ 2700, as the AMPC bench), stepped through the replayed states
//! of the 62 km/h double lane change with the active-set solver, every tenth step's
//! workspace recorded. Compared per N_p:
//!
//! - the prediction recursions z_i = Ã z_{i−1} + d̃, v_i = Ã v_{i−1} and their outputs C̃ z_i,
//!   C̃ v_i (Θ's blocks), on the 8×8 augmented model;
//! - the condensed cost H = ΘᵀQΘ + R, g = ΘᵀQ(η_free − η_ref): the core's running sums along
//!   H's diagonals against the dense products;
//! - the prediction η_free + Θ ΔU after the solve, on the workspace's own row-major Θ (the
//!   core's loop, nalgebra's and faer's products on views of it) and on Θ copied column-major
//!   into each library's matrix;
//! - the Cholesky factor of the QP's H (N_c + 1 = 11), the working rows entering the Schur
//!   complement (w = L⁻¹a and S = [w_i · w_j]), and one step on the working set (S refactored,
//!   the multipliers and the step solved);
//! - the dense KKT solve [H A_Wᵀ; A_W 0] by full-pivot LU that the exactness test uses as
//!   its reference, and the same system by partial-pivot LU.
//!
//! The working set of a step is read off its solution: the rows whose slack is within the
//! solver's feasibility tolerance, kept only when their number is the one the solver reports.

use ddev_ampc::{Ampc, DenseQpData, Fallback, QpSolver, Schedule};
use ddev_benches::closed_loop_setup;
use ddev_sim::Simulation;
use ddev_vehicle::single_track::augment;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::cholesky::llt::solve::solve_in_place;
use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, Col, ColMut, ColRef, Mat, MatRef, Par};
use nalgebra::{
    Cholesky, DMatrix, DMatrixView, DVector, DVectorView, DVectorViewMut, SMatrix, SVector,
};

use crate::compare::{Impl, Row, check, compare};

type Aug = SVector<f64, 8>;
type AugMat = SMatrix<f64, 8, 8>;
type AugOut = SMatrix<f64, 2, 8>;

/// The horizons compared.
const HORIZONS: [usize; 3] = [16, 48, 75];
/// Every this many replayed steps one is recorded.
const STRIDE: usize = 10;

/// One recorded step's problem: the dense QP, its working set, and the condensing inputs.
struct Problem {
    nc: usize,
    np: usize,
    /// Variables (N_c + 1: ΔU and the slack).
    n: usize,
    /// The dense QP, row-major: H (n × n), g, A (m × n), b.
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    working: Vec<usize>,
    /// Θ ((2 N_p) × N_c, row-major), η_free, η_ref, the solution's ΔU and η_pred.
    theta: Vec<f64>,
    eta_free: Vec<f64>,
    eta_ref: Vec<f64>,
    delta_u: Vec<f64>,
    eta_pred: Vec<f64>,
    /// Output weights [Q_θ, Q_y] and R_Δδ.
    q_w: [f64; 2],
    r_delta: f64,
    /// The core's H (N_c × N_c) and g before its scaling.
    h_cost: Vec<f64>,
    g_cost: Vec<f64>,
    /// The augmented model and the start of the free response.
    a_aug: AugMat,
    b_aug: Aug,
    c_aug: AugOut,
    d_aug: Aug,
    z0: Aug,
}

impl Problem {
    fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }

    /// Θ's blocks C̃ Ã^k B̃, k = 0..N_p−1 (its first column).
    fn c_v(&self) -> Vec<[f64; 2]> {
        (0..self.np)
            .map(|k| {
                [
                    self.theta[2 * k * self.nc],
                    self.theta[(2 * k + 1) * self.nc],
                ]
            })
            .collect()
    }
}

/// The recorded problems at each horizon.
fn recorded() -> Result<Vec<Vec<Problem>>, String> {
    let setup = closed_loop_setup("dlc_62kmh.toml").map_err(|e| e.to_string())?;
    let (params, mpc, path) = (
        setup.params.clone(),
        setup.mpc.clone(),
        setup.scenario.build_path(),
    );
    let mut sim = Simulation::new(setup).map_err(|e| e.to_string())?;
    let mut states = Vec::new();
    sim.run(|r| states.push(r.plant.ground_truth(0.6)));
    let states: Vec<_> = states.into_iter().skip(100).take(500).collect();
    let mut all = Vec::new();
    for np in HORIZONS {
        let mut cfg = mpc.clone();
        cfg.qp_solver = QpSolver::ActiveSet;
        cfg.time_limit_fraction = 0.0;
        let (q_y, r_delta) = (4.0, 2700.0);
        cfg.schedule = Schedule::Fixed { np, q_y, r_delta };
        let q_theta = cfg.q_theta;
        let mut ampc = Ampc::new(&params, cfg, path.clone(), 0.01).map_err(|e| e.to_string())?;
        let shape = ampc.shape();
        let mut problems = Vec::new();
        for (k, s) in states.iter().enumerate() {
            let out = ampc.step(s);
            if k % STRIDE != 0 || out.fallback != Fallback::None {
                continue;
            }
            let ws = ampc.workspace();
            let DenseQpData { h, g, a, b } = DenseQpData::of(&shape, &ws.qp);
            let (nc, n) = (shape.nc, shape.nc + 1);
            let z: Vec<f64> = ws.delta_u.iter().copied().chain([out.slack]).collect();
            let tol = 1e-9 * b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            let working: Vec<usize> = (0..b.len())
                .filter(|&i| {
                    let ax: f64 = (0..n).map(|c| a[i * n + c] * z[c]).sum();
                    (b[i] - ax).abs() <= tol
                })
                .collect();
            if working.is_empty() || working.len() > n || working.len() != ampc.active_constraints()
            {
                continue;
            }
            let unscale = 1.0 / (2.0 * ws.cost_scale);
            let mut z0 = Aug::zeros();
            z0.fixed_rows_mut::<7>(0).copy_from(&ws.state);
            z0[7] = ws.qp.u_prev;
            let mut d_aug = Aug::zeros();
            d_aug.fixed_rows_mut::<7>(0).copy_from(&ws.d);
            let np_ws = ws.np;
            problems.push(Problem {
                nc,
                np: np_ws,
                n,
                h,
                g,
                a,
                b,
                working,
                theta: ws.theta[..2 * np_ws * nc].to_vec(),
                eta_free: ws.eta_free[..2 * np_ws].to_vec(),
                eta_ref: ws.eta_ref[..2 * np_ws].to_vec(),
                delta_u: ws.delta_u.clone(),
                eta_pred: ws.eta_pred[..2 * np_ws].to_vec(),
                q_w: [q_theta, q_y],
                r_delta,
                h_cost: ws.qp.h.iter().map(|v| v * unscale).collect(),
                g_cost: ws.qp.g.iter().map(|v| v * unscale).collect(),
                a_aug: ws.a_aug,
                b_aug: ws.b_aug,
                c_aug: augment(&ws.a_d, &ws.b_d).2,
                d_aug,
                z0,
            });
        }
        if problems.iter().any(|p| p.np != np) {
            return Err(format!("N_p = {np}: the workspace has another horizon"));
        }
        all.push(problems);
    }
    Ok(all)
}

pub fn bench(crit: &mut criterion::Criterion, rows: &mut Vec<Row>) -> Result<(), String> {
    let all = recorded()?;
    for problems in &all {
        let Some(first) = problems.first() else {
            return Err("no recorded AMPC problem".into());
        };
        let size = format!("np{}", first.np);
        let cases = problems.len();
        let p = problems.as_slice();
        workspace_agrees(p)?;
        compare(
            crit,
            rows,
            "ampc_recursions",
            &size,
            cases,
            &mut [
                ("nalgebra", &mut RecursionNalgebra::new(p)),
                ("faer", &mut RecursionFaer::new(p)),
            ],
        )?;
        compare(
            crit,
            rows,
            "ampc_cost_h_g",
            &size,
            cases,
            &mut [
                ("handwritten", &mut CostCurrent::new(p)),
                ("nalgebra", &mut CostNalgebra::new(p)),
                ("faer", &mut CostFaer::new(p)),
            ],
        )?;
        compare(
            crit,
            rows,
            "ampc_theta_du",
            &size,
            cases,
            &mut [
                ("handwritten", &mut PredCurrent::new(p)),
                ("nalgebra", &mut PredNalgebraRowMajor::new(p)),
                ("faer", &mut PredFaer::new(p)),
            ],
        )?;
        compare(
            crit,
            rows,
            "ampc_theta_du_colmajor",
            &size,
            cases,
            &mut [
                ("nalgebra", &mut PredNalgebra::new(p)),
                ("faer", &mut PredFaerColMajor::new(p)),
            ],
        )?;
        compare(
            crit,
            rows,
            "ampc_cholesky_h",
            &size,
            cases,
            &mut [
                ("handwritten", &mut CholCurrent::new(p)),
                ("nalgebra", &mut CholNalgebra::new(p)),
                ("faer", &mut CholFaer::new(p)),
            ],
        )?;
        let factors = Factors::of(p)?;
        compare(
            crit,
            rows,
            "ampc_schur_rows",
            &size,
            cases,
            &mut [
                ("handwritten", &mut SchurCurrent::new(p, &factors)),
                ("nalgebra", &mut SchurNalgebra::new(p, &factors)),
                ("faer", &mut SchurFaer::new(p, &factors)),
            ],
        )?;
        compare(
            crit,
            rows,
            "ampc_working_set_step",
            &size,
            cases,
            &mut [
                ("handwritten", &mut StepCurrent::new(p, &factors)),
                ("nalgebra", &mut StepNalgebra::new(p, &factors)),
                ("faer", &mut StepFaer::new(p, &factors)),
            ],
        )?;
        compare(
            crit,
            rows,
            "kkt_full_piv_lu",
            &size,
            cases,
            &mut [
                ("nalgebra", &mut KktNalgebra::new(p, true)),
                ("faer", &mut KktFaer::new(p, true)),
            ],
        )?;
        compare(
            crit,
            rows,
            "kkt_partial_piv_lu",
            &size,
            cases,
            &mut [
                ("nalgebra", &mut KktNalgebra::new(p, false)),
                ("faer", &mut KktFaer::new(p, false)),
            ],
        )?;
    }
    Ok(())
}

/// The hand-written kernels and nalgebra's recursions reproduce what the core computed (so
/// that the recorded inputs are the core's): η_free and Θ's blocks, H and g, η_pred; and the
/// KKT solution is the solver's.
fn workspace_agrees(p: &[Problem]) -> Result<(), String> {
    let mut rec = RecursionNalgebra::new(p);
    let mut cost = CostCurrent::new(p);
    let mut pred = PredCurrent::new(p);
    let mut kkt = KktNalgebra::new(p, true);
    for (i, q) in p.iter().enumerate() {
        rec.run(i);
        let np = q.np;
        let want: Vec<f64> = q
            .eta_free
            .iter()
            .copied()
            .chain(q.c_v().into_iter().flatten())
            .collect();
        check(
            &format!("recursions {i} against the workspace"),
            &want,
            &rec.result(),
        )?;
        cost.run(i);
        let want: Vec<f64> = q.h_cost.iter().chain(&q.g_cost).copied().collect();
        check(
            &format!("H, g {i} against the workspace"),
            &want,
            &cost.result(),
        )?;
        pred.run(i);
        check(
            &format!("η_pred {i} against the workspace"),
            &q.eta_pred,
            &pred.result(),
        )?;
        kkt.run(i);
        let z: Vec<f64> = kkt.result()[..q.nc].to_vec();
        // the solver's own tolerance is far looser than the bench's: its solution agrees
        // with the KKT system's to the exactness test's 1e-8
        let diff = z
            .iter()
            .zip(&q.delta_u)
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        if diff > 1e-8 {
            return Err(format!(
                "N_p = {np}, problem {i}: the working set read off the solution does not give it back ({diff:e})"
            ));
        }
    }
    Ok(())
}

// ---- the prediction recursions ----

/// The core's recursions on its fixed-size nalgebra types, in the core's arithmetic.
struct RecursionNalgebra<'a> {
    p: &'a [Problem],
    out: Vec<f64>,
    np: usize,
}

impl<'a> RecursionNalgebra<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            out: vec![0.0; 4 * np],
            np,
        }
    }
}

impl Impl for RecursionNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let (mut z, mut v) = (q.z0, q.b_aug);
        let (eta, cv) = self.out.split_at_mut(2 * self.np);
        for k in 0..self.np {
            let e = q.c_aug * v;
            cv[2 * k] = e[0];
            cv[2 * k + 1] = e[1];
            z = q.a_aug * z + q.d_aug;
            let y = q.c_aug * z;
            eta[2 * k] = y[0];
            eta[2 * k + 1] = y[1];
            v = q.a_aug * v;
        }
    }

    fn result(&self) -> Vec<f64> {
        self.out.clone()
    }
}

/// The same recursions on faer's (dynamically sized) matrices, products into preallocated
/// columns.
struct RecursionFaer {
    models: Vec<[Mat<f64>; 5]>,
    z: Col<f64>,
    z_next: Col<f64>,
    v: Col<f64>,
    v_next: Col<f64>,
    y: Col<f64>,
    out: Vec<f64>,
    np: usize,
}

impl RecursionFaer {
    fn new(p: &[Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        let models = p
            .iter()
            .map(|q| {
                [
                    Mat::from_fn(8, 8, |r, c| q.a_aug[(r, c)]),
                    Mat::from_fn(8, 1, |r, _| q.b_aug[r]),
                    Mat::from_fn(2, 8, |r, c| q.c_aug[(r, c)]),
                    Mat::from_fn(8, 1, |r, _| q.d_aug[r]),
                    Mat::from_fn(8, 1, |r, _| q.z0[r]),
                ]
            })
            .collect();
        Self {
            models,
            z: Col::zeros(8),
            z_next: Col::zeros(8),
            v: Col::zeros(8),
            v_next: Col::zeros(8),
            y: Col::zeros(2),
            out: vec![0.0; 4 * np],
            np,
        }
    }
}

impl Impl for RecursionFaer {
    fn run(&mut self, i: usize) {
        let [a, b, c, d, z0] = &self.models[i];
        self.z.as_mat_mut().copy_from(z0);
        self.v.as_mat_mut().copy_from(b);
        let (eta, cv) = self.out.split_at_mut(2 * self.np);
        for k in 0..self.np {
            matmul(
                self.y.as_mat_mut(),
                Accum::Replace,
                c,
                self.v.as_mat(),
                1.0,
                Par::Seq,
            );
            cv[2 * k] = self.y[0];
            cv[2 * k + 1] = self.y[1];
            self.z_next.as_mat_mut().copy_from(d);
            matmul(
                self.z_next.as_mat_mut(),
                Accum::Add,
                a,
                self.z.as_mat(),
                1.0,
                Par::Seq,
            );
            std::mem::swap(&mut self.z, &mut self.z_next);
            matmul(
                self.y.as_mat_mut(),
                Accum::Replace,
                c,
                self.z.as_mat(),
                1.0,
                Par::Seq,
            );
            eta[2 * k] = self.y[0];
            eta[2 * k + 1] = self.y[1];
            matmul(
                self.v_next.as_mat_mut(),
                Accum::Replace,
                a,
                self.v.as_mat(),
                1.0,
                Par::Seq,
            );
            std::mem::swap(&mut self.v, &mut self.v_next);
        }
    }

    fn result(&self) -> Vec<f64> {
        self.out.clone()
    }
}

// ---- the condensed cost ----

/// The core's cost: running sums along H's diagonals over Θ's blocks (as `Ampc::cost`
/// computes them, before its scaling).
struct CostCurrent<'a> {
    p: &'a [Problem],
    c_v: Vec<Vec<[f64; 2]>>,
    h: Vec<f64>,
    g: Vec<f64>,
    diagonals: Vec<f64>,
}

impl<'a> CostCurrent<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let nc = p.first().map_or(0, |q| q.nc);
        Self {
            p,
            c_v: p.iter().map(Problem::c_v).collect(),
            h: vec![0.0; nc * nc],
            g: vec![0.0; nc],
            diagonals: vec![0.0; nc],
        }
    }
}

impl Impl for CostCurrent<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let (np, nc) = (q.np, q.nc);
        let c_v = &self.c_v[i];
        let q_w = q.q_w;
        let weighted = |u: &[f64; 2], v: &[f64; 2]| q_w[0] * u[0] * v[0] + q_w[1] * u[1] * v[1];
        self.g.iter_mut().for_each(|v| *v = 0.0);
        for t in 1..=np {
            let e = [
                q.eta_free[2 * (t - 1)] - q.eta_ref[2 * (t - 1)],
                q.eta_free[2 * (t - 1) + 1] - q.eta_ref[2 * (t - 1) + 1],
            ];
            for a in 0..nc.min(t) {
                self.g[a] += weighted(&c_v[t - 1 - a], &e);
            }
        }
        let diagonals = &mut self.diagonals[..nc];
        diagonals.iter_mut().for_each(|v| *v = 0.0);
        for t in 0..np {
            for d in 0..nc.min(t + 1) {
                diagonals[d] += weighted(&c_v[t], &c_v[t - d]);
                if t + nc >= np + d {
                    let a = np - 1 - t;
                    self.h[a * nc + a + d] = diagonals[d];
                    self.h[(a + d) * nc + a] = diagonals[d];
                }
            }
        }
        for j in 0..nc {
            self.h[j * nc + j] += q.r_delta;
        }
    }

    fn result(&self) -> Vec<f64> {
        self.h.iter().chain(&self.g).copied().collect()
    }
}

/// H = Θᵀ(QΘ) + R and g = Θᵀ Q e as nalgebra's dense products, into preallocated buffers.
struct CostNalgebra<'a> {
    p: &'a [Problem],
    theta: Vec<DMatrix<f64>>,
    q_theta: DMatrix<f64>,
    q_e: DVector<f64>,
    h: DMatrix<f64>,
    g: DVector<f64>,
}

impl<'a> CostNalgebra<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let (np, nc) = p.first().map_or((0, 0), |q| (q.np, q.nc));
        Self {
            p,
            theta: p
                .iter()
                .map(|q| DMatrix::from_row_slice(2 * q.np, q.nc, &q.theta))
                .collect(),
            q_theta: DMatrix::zeros(2 * np, nc),
            q_e: DVector::zeros(2 * np),
            h: DMatrix::zeros(nc, nc),
            g: DVector::zeros(nc),
        }
    }
}

impl Impl for CostNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let theta = &self.theta[i];
        for c in 0..q.nc {
            for r in 0..2 * q.np {
                self.q_theta[(r, c)] = q.q_w[r % 2] * theta[(r, c)];
            }
        }
        for r in 0..2 * q.np {
            self.q_e[r] = q.q_w[r % 2] * (q.eta_free[r] - q.eta_ref[r]);
        }
        self.h.gemm_tr(1.0, theta, &self.q_theta, 0.0);
        for j in 0..q.nc {
            self.h[(j, j)] += q.r_delta;
        }
        self.g.gemv_tr(1.0, theta, &self.q_e, 0.0);
    }

    fn result(&self) -> Vec<f64> {
        // H is symmetric: its column-major storage reads as row-major
        self.h.iter().chain(self.g.iter()).copied().collect()
    }
}

/// The same dense products with faer's matmul.
struct CostFaer<'a> {
    p: &'a [Problem],
    theta: Vec<Mat<f64>>,
    q_theta: Mat<f64>,
    q_e: Col<f64>,
    h: Mat<f64>,
    g: Col<f64>,
}

impl<'a> CostFaer<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let (np, nc) = p.first().map_or((0, 0), |q| (q.np, q.nc));
        Self {
            p,
            theta: p
                .iter()
                .map(|q| Mat::from_fn(2 * q.np, q.nc, |r, c| q.theta[r * q.nc + c]))
                .collect(),
            q_theta: Mat::zeros(2 * np, nc),
            q_e: Col::zeros(2 * np),
            h: Mat::zeros(nc, nc),
            g: Col::zeros(nc),
        }
    }
}

impl Impl for CostFaer<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let theta = &self.theta[i];
        for c in 0..q.nc {
            for r in 0..2 * q.np {
                self.q_theta[(r, c)] = q.q_w[r % 2] * theta[(r, c)];
            }
        }
        for r in 0..2 * q.np {
            self.q_e[r] = q.q_w[r % 2] * (q.eta_free[r] - q.eta_ref[r]);
        }
        matmul(
            self.h.as_mut(),
            Accum::Replace,
            theta.transpose(),
            self.q_theta.as_ref(),
            1.0,
            Par::Seq,
        );
        for j in 0..q.nc {
            self.h[(j, j)] += q.r_delta;
        }
        matmul(
            self.g.as_mat_mut(),
            Accum::Replace,
            theta.transpose(),
            self.q_e.as_mat(),
            1.0,
            Par::Seq,
        );
    }

    fn result(&self) -> Vec<f64> {
        let nc = self.h.nrows();
        (0..nc)
            .flat_map(|r| (0..nc).map(move |c| (r, c)))
            .map(|(r, c)| self.h[(r, c)])
            .chain((0..nc).map(|r| self.g[r]))
            .collect()
    }
}

// ---- the prediction after the solve ----

/// η = η_free + Θ ΔU as the core's step computes it: one dot product per row of Θ.
struct PredCurrent<'a> {
    p: &'a [Problem],
    eta: Vec<f64>,
}

impl<'a> PredCurrent<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            eta: vec![0.0; 2 * np],
        }
    }
}

impl Impl for PredCurrent<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let nc = q.nc;
        for row in 0..2 * q.np {
            let th = &q.theta[row * nc..(row + 1) * nc];
            let corr: f64 = th.iter().zip(&q.delta_u).map(|(a, b)| a * b).sum();
            self.eta[row] = q.eta_free[row] + corr;
        }
    }

    fn result(&self) -> Vec<f64> {
        self.eta.clone()
    }
}

/// nalgebra's matrix-vector product on the workspace's own Θ: its row-major buffer read as
/// the contiguous column-major Θᵀ, so that η_free + Θ ΔU is a transposed product (one dot
/// product per column of Θᵀ). A strided row-major view would not do: nalgebra 0.35's `gemv`
/// on a view with a row stride above 1 loops over the view's whole span instead of its rows
/// and writes past the end of its output.
struct PredNalgebraRowMajor<'a> {
    p: &'a [Problem],
    eta: Vec<f64>,
}

impl<'a> PredNalgebraRowMajor<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            eta: vec![0.0; 2 * np],
        }
    }
}

impl Impl for PredNalgebraRowMajor<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let rows = 2 * q.np;
        let theta_t = DMatrixView::from_slice(&q.theta[..rows * q.nc], q.nc, rows);
        let du = DVectorView::from_slice(&q.delta_u, q.nc);
        let mut eta = DVectorViewMut::from_slice(&mut self.eta[..rows], rows);
        eta.copy_from_slice(&q.eta_free[..rows]);
        eta.gemv_tr(1.0, &theta_t, &du, 1.0);
    }

    fn result(&self) -> Vec<f64> {
        self.eta.clone()
    }
}

/// nalgebra's product on Θ copied column-major into its own matrix.
struct PredNalgebra<'a> {
    p: &'a [Problem],
    theta: Vec<DMatrix<f64>>,
    du: Vec<DVector<f64>>,
    eta: DVector<f64>,
}

impl<'a> PredNalgebra<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            theta: p
                .iter()
                .map(|q| DMatrix::from_row_slice(2 * q.np, q.nc, &q.theta))
                .collect(),
            du: p
                .iter()
                .map(|q| DVector::from_column_slice(&q.delta_u))
                .collect(),
            eta: DVector::zeros(2 * np),
        }
    }
}

impl Impl for PredNalgebra<'_> {
    fn run(&mut self, i: usize) {
        self.eta.copy_from_slice(&self.p[i].eta_free);
        self.eta.gemv(1.0, &self.theta[i], &self.du[i], 1.0);
    }

    fn result(&self) -> Vec<f64> {
        self.eta.iter().copied().collect()
    }
}

/// The same product with faer's matmul on views of the core's own buffers: Θ row-major as
/// the workspace keeps it, ΔU and η as slices (no copy into faer's types, no allocation).
struct PredFaer<'a> {
    p: &'a [Problem],
    eta: Vec<f64>,
}

impl<'a> PredFaer<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            eta: vec![0.0; 2 * np],
        }
    }
}

impl Impl for PredFaer<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let rows = 2 * q.np;
        let theta = MatRef::from_row_major_slice(&q.theta[..rows * q.nc], rows, q.nc);
        let mut eta = ColMut::from_slice_mut(&mut self.eta[..rows]);
        eta.copy_from(ColRef::from_slice(&q.eta_free[..rows]));
        matmul(
            eta.as_mat_mut(),
            Accum::Add,
            theta,
            ColRef::from_slice(&q.delta_u).as_mat(),
            1.0,
            Par::Seq,
        );
    }

    fn result(&self) -> Vec<f64> {
        self.eta.clone()
    }
}

/// faer's product on Θ copied column-major into its own matrix.
struct PredFaerColMajor<'a> {
    p: &'a [Problem],
    theta: Vec<Mat<f64>>,
    du: Vec<Col<f64>>,
    eta: Col<f64>,
}

impl<'a> PredFaerColMajor<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let np = p.first().map_or(0, |q| q.np);
        Self {
            p,
            theta: p
                .iter()
                .map(|q| Mat::from_fn(2 * q.np, q.nc, |r, c| q.theta[r * q.nc + c]))
                .collect(),
            du: p
                .iter()
                .map(|q| Col::from_fn(q.nc, |r| q.delta_u[r]))
                .collect(),
            eta: Col::zeros(2 * np),
        }
    }
}

impl Impl for PredFaerColMajor<'_> {
    fn run(&mut self, i: usize) {
        self.eta
            .as_mat_mut()
            .copy_from(ColRef::from_slice(&self.p[i].eta_free).as_mat());
        matmul(
            self.eta.as_mat_mut(),
            Accum::Add,
            self.theta[i].as_ref(),
            self.du[i].as_mat(),
            1.0,
            Par::Seq,
        );
    }

    fn result(&self) -> Vec<f64> {
        (0..self.eta.nrows()).map(|r| self.eta[r]).collect()
    }
}

// ---- the active-set solver's factorisations ----

/// The core's dense kernels (`services/ampc/core/src/active_set.rs`), row-major with a
/// stride, as the solver keeps them private.
mod kernels {
    pub fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>()
    }

    /// In-place Cholesky of the k×k leading block (lower triangle), false on a pivot not
    /// above 1e-13 of the largest diagonal entry.
    pub fn cholesky(a: &mut [f64], k: usize, stride: usize) -> bool {
        let scale = (0..k)
            .map(|i| a[i * stride + i])
            .fold(0.0_f64, f64::max)
            .max(f64::MIN_POSITIVE);
        for j in 0..k {
            let mut d = a[j * stride + j];
            for c in 0..j {
                d -= a[j * stride + c] * a[j * stride + c];
            }
            if d <= 1e-13 * scale {
                return false;
            }
            let d = d.sqrt();
            a[j * stride + j] = d;
            for r in j + 1..k {
                let mut v = a[r * stride + j];
                for c in 0..j {
                    v -= a[r * stride + c] * a[j * stride + c];
                }
                a[r * stride + j] = v / d;
            }
        }
        true
    }

    /// L y = v in place.
    pub fn forward(l: &[f64], stride: usize, v: &mut [f64]) {
        for r in 0..v.len() {
            let mut s = v[r];
            for c in 0..r {
                s -= l[r * stride + c] * v[c];
            }
            v[r] = s / l[r * stride + r];
        }
    }

    /// Lᵀ x = v in place.
    pub fn backward(l: &[f64], stride: usize, v: &mut [f64]) {
        for r in (0..v.len()).rev() {
            let mut s = v[r];
            for c in r + 1..v.len() {
                s -= l[c * stride + r] * v[c];
            }
            v[r] = s / l[r * stride + r];
        }
    }
}

/// The lower triangle of an n×n row-major factor, row by row.
fn lower_of(n: usize, at: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    (0..n)
        .flat_map(|r| (0..=r).map(move |c| (r, c)))
        .map(|(r, c)| at(r, c))
        .collect()
}

struct CholCurrent<'a> {
    p: &'a [Problem],
    l: Vec<f64>,
}

impl<'a> CholCurrent<'a> {
    fn new(p: &'a [Problem]) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            p,
            l: vec![0.0; n * n],
        }
    }
}

impl Impl for CholCurrent<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        self.l.copy_from_slice(&q.h);
        if !kernels::cholesky(&mut self.l, q.n, q.n) {
            self.l.iter_mut().for_each(|v| *v = f64::NAN);
        }
    }

    fn result(&self) -> Vec<f64> {
        let n = self.p.first().map_or(0, |q| q.n);
        lower_of(n, |r, c| self.l[r * n + c])
    }
}

/// nalgebra's Cholesky, its buffer handed back after each factorisation (no allocation).
struct CholNalgebra {
    h: Vec<DMatrix<f64>>,
    l: DMatrix<f64>,
}

impl CholNalgebra {
    fn new(p: &[Problem]) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            h: p.iter()
                .map(|q| DMatrix::from_row_slice(q.n, q.n, &q.h))
                .collect(),
            l: DMatrix::zeros(n, n),
        }
    }
}

impl Impl for CholNalgebra {
    fn run(&mut self, i: usize) {
        let mut m = std::mem::replace(&mut self.l, DMatrix::zeros(0, 0));
        m.copy_from(&self.h[i]);
        self.l = match Cholesky::new(m) {
            Some(c) => c.unpack_dirty(),
            None => DMatrix::from_element(self.h[i].nrows(), self.h[i].nrows(), f64::NAN),
        };
    }

    fn result(&self) -> Vec<f64> {
        lower_of(self.l.nrows(), |r, c| self.l[(r, c)])
    }
}

/// faer's in-place LLᵀ with a preallocated scratch buffer (no allocation).
struct CholFaer {
    h: Vec<Mat<f64>>,
    l: Mat<f64>,
    mem: MemBuffer,
    ok: bool,
}

impl CholFaer {
    fn new(p: &[Problem]) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            h: p.iter()
                .map(|q| Mat::from_fn(q.n, q.n, |r, c| q.h[r * q.n + c]))
                .collect(),
            l: Mat::zeros(n, n),
            mem: MemBuffer::new(cholesky_in_place_scratch::<f64>(
                n,
                Par::Seq,
                Default::default(),
            )),
            ok: false,
        }
    }
}

impl Impl for CholFaer {
    fn run(&mut self, i: usize) {
        self.l.as_mut().copy_from(self.h[i].as_ref());
        self.ok = cholesky_in_place(
            self.l.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .is_ok();
    }

    fn result(&self) -> Vec<f64> {
        if !self.ok {
            return vec![f64::NAN];
        }
        lower_of(self.l.nrows(), |r, c| self.l[(r, c)])
    }
}

/// Per problem: H's factor L, the working rows' w = L⁻¹ a (rows of `w`) and S = [w_i · w_j],
/// from the core's kernels (the inputs of the Schur-row and step comparisons).
struct Factors {
    l: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
    s: Vec<Vec<f64>>,
}

impl Factors {
    fn of(p: &[Problem]) -> Result<Self, String> {
        let mut me = Self {
            l: Vec::new(),
            w: Vec::new(),
            s: Vec::new(),
        };
        let mut schur = SchurCurrent::new(p, &me);
        for (i, q) in p.iter().enumerate() {
            let mut l = q.h.clone();
            if !kernels::cholesky(&mut l, q.n, q.n) {
                return Err(format!("problem {i}: H is not positive definite"));
            }
            for r in 0..q.n {
                for c in r + 1..q.n {
                    l[r * q.n + c] = 0.0;
                }
            }
            schur.l = vec![l.clone()];
            schur.run_on(q, 0);
            let k = q.working.len();
            let mut ls = schur.s.clone();
            if !kernels::cholesky(&mut ls, k, q.n) {
                return Err(format!("problem {i}: the working set is dependent"));
            }
            me.w.push(schur.w[..k * q.n].to_vec());
            me.s.push(
                (0..k)
                    .flat_map(|r| (0..k).map(move |c| (r, c)))
                    .map(|(r, c)| schur.s[r * q.n + c])
                    .collect(),
            );
            me.l.push(l);
        }
        Ok(me)
    }
}

// ---- the working rows entering the Schur complement ----

struct SchurCurrent<'a> {
    p: &'a [Problem],
    l: Vec<Vec<f64>>,
    w: Vec<f64>,
    s: Vec<f64>,
    last: usize,
}

impl<'a> SchurCurrent<'a> {
    fn new(p: &'a [Problem], f: &Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            p,
            l: f.l.clone(),
            w: vec![0.0; n * n],
            s: vec![0.0; n * n],
            last: 0,
        }
    }

    /// Every working row of `q` enters in turn, as the core's `add_row` does it, with the
    /// factor `self.l[li]`.
    fn run_on(&mut self, q: &Problem, li: usize) {
        let (n, l) = (q.n, &self.l[li]);
        for (j, &c) in q.working.iter().enumerate() {
            let wj = &mut self.w[j * n..(j + 1) * n];
            wj.copy_from_slice(q.row(c));
            kernels::forward(l, n, wj);
            for i in 0..=j {
                let v = kernels::dot(&self.w[i * n..(i + 1) * n], &self.w[j * n..(j + 1) * n]);
                self.s[i * n + j] = v;
                self.s[j * n + i] = v;
            }
        }
    }
}

impl Impl for SchurCurrent<'_> {
    fn run(&mut self, i: usize) {
        let p = self.p;
        self.run_on(&p[i], i);
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        let q = &self.p[self.last];
        let (n, k) = (q.n, q.working.len());
        let upper = (0..k).flat_map(|i| (i..k).map(move |j| (i, j)));
        self.w[..k * n]
            .iter()
            .copied()
            .chain(upper.map(|(i, j)| self.s[i * n + j]))
            .collect()
    }
}

struct SchurNalgebra<'a> {
    p: &'a [Problem],
    l: Vec<DMatrix<f64>>,
    /// w_j as column j.
    w: DMatrix<f64>,
    s: DMatrix<f64>,
    last: usize,
}

impl<'a> SchurNalgebra<'a> {
    fn new(p: &'a [Problem], f: &Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            p,
            l: f.l
                .iter()
                .map(|l| DMatrix::from_row_slice(n, n, l))
                .collect(),
            w: DMatrix::zeros(n, n),
            s: DMatrix::zeros(n, n),
            last: 0,
        }
    }
}

impl Impl for SchurNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let l = &self.l[i];
        for (j, &c) in q.working.iter().enumerate() {
            let mut wj = self.w.column_mut(j);
            wj.copy_from_slice(q.row(c));
            l.solve_lower_triangular_mut(&mut wj);
            for r in 0..=j {
                let v = self.w.column(r).dot(&self.w.column(j));
                self.s[(r, j)] = v;
                self.s[(j, r)] = v;
            }
        }
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        let q = &self.p[self.last];
        let (n, k) = (q.n, q.working.len());
        let upper = (0..k).flat_map(|i| (i..k).map(move |j| (i, j)));
        (0..k)
            .flat_map(|j| (0..n).map(move |r| (r, j)))
            .map(|(r, j)| self.w[(r, j)])
            .chain(upper.map(|(i, j)| self.s[(i, j)]))
            .collect()
    }
}

struct SchurFaer<'a> {
    p: &'a [Problem],
    l: Vec<Mat<f64>>,
    w: Mat<f64>,
    s: Mat<f64>,
    last: usize,
}

impl<'a> SchurFaer<'a> {
    fn new(p: &'a [Problem], f: &Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            p,
            l: f.l
                .iter()
                .map(|l| Mat::from_fn(n, n, |r, c| l[r * n + c]))
                .collect(),
            w: Mat::zeros(n, n),
            s: Mat::zeros(n, n),
            last: 0,
        }
    }
}

impl Impl for SchurFaer<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let l = self.l[i].as_ref();
        for (j, &c) in q.working.iter().enumerate() {
            self.w.col_mut(j).copy_from(ColRef::from_slice(q.row(c)));
            solve_lower_triangular_in_place(l, self.w.col_mut(j).as_mat_mut(), Par::Seq);
            for r in 0..=j {
                let v = self.w.col(r).transpose() * self.w.col(j);
                self.s[(r, j)] = v;
                self.s[(j, r)] = v;
            }
        }
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        let q = &self.p[self.last];
        let (n, k) = (q.n, q.working.len());
        let upper = (0..k).flat_map(|i| (i..k).map(move |j| (i, j)));
        (0..k)
            .flat_map(|j| (0..n).map(move |r| (r, j)))
            .map(|(r, j)| self.w[(r, j)])
            .chain(upper.map(|(i, j)| self.s[(i, j)]))
            .collect()
    }
}

// ---- one step on the working set ----

/// The core's `step` at x = 0: y = L⁻¹(g + H x), S λ = −(W y + b_W − A_W x) with S
/// refactored, p = −L⁻ᵀ(y + Wᵀλ).
struct StepCurrent<'a> {
    p: &'a [Problem],
    f: &'a Factors,
    x: Vec<f64>,
    y: Vec<f64>,
    lambda: Vec<f64>,
    ls: Vec<f64>,
    t: Vec<f64>,
    ok: bool,
    last: usize,
}

impl<'a> StepCurrent<'a> {
    fn new(p: &'a [Problem], f: &'a Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        Self {
            p,
            f,
            x: vec![0.0; n],
            y: vec![0.0; n],
            lambda: vec![0.0; n],
            ls: vec![0.0; n * n],
            t: vec![0.0; n],
            ok: false,
            last: 0,
        }
    }
}

impl Impl for StepCurrent<'_> {
    fn run(&mut self, i: usize) {
        let q = &self.p[i];
        let (n, k) = (q.n, q.working.len());
        let (l, w, s) = (&self.f.l[i], &self.f.w[i], &self.f.s[i]);
        for r in 0..n {
            self.y[r] = q.g[r] + kernels::dot(&q.h[r * n..(r + 1) * n], &self.x);
        }
        kernels::forward(l, n, &mut self.y);
        for j in 0..k {
            let e = q.b[q.working[j]] - kernels::dot(q.row(q.working[j]), &self.x);
            self.lambda[j] = -(kernels::dot(&w[j * n..(j + 1) * n], &self.y) + e);
        }
        for r in 0..k {
            for c in 0..=r {
                self.ls[r * n + c] = s[r * k + c];
            }
        }
        self.ok = kernels::cholesky(&mut self.ls, k, n);
        kernels::forward(&self.ls, n, &mut self.lambda[..k]);
        kernels::backward(&self.ls, n, &mut self.lambda[..k]);
        self.t.copy_from_slice(&self.y);
        for j in 0..k {
            let lj = self.lambda[j];
            for (ti, wi) in self.t.iter_mut().zip(&w[j * n..(j + 1) * n]) {
                *ti += lj * wi;
            }
        }
        kernels::backward(l, n, &mut self.t);
        self.t.iter_mut().for_each(|v| *v = -*v);
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        if !self.ok {
            return vec![f64::NAN];
        }
        let k = self.p[self.last].working.len();
        self.t.iter().chain(&self.lambda[..k]).copied().collect()
    }
}

/// One problem's inputs and buffers in nalgebra's types (S is k × k).
struct StepNalgebraCase {
    l: DMatrix<f64>,
    h: DMatrix<f64>,
    g: DVector<f64>,
    /// w_j as column j (n × k), A_W (k × n), b_W.
    w: DMatrix<f64>,
    a_w: DMatrix<f64>,
    b_w: DVector<f64>,
    s: DMatrix<f64>,
    ls: DMatrix<f64>,
    lambda: DVector<f64>,
    e: DVector<f64>,
}

struct StepNalgebra {
    cases: Vec<StepNalgebraCase>,
    x: DVector<f64>,
    y: DVector<f64>,
    t: DVector<f64>,
    ok: bool,
    last: usize,
}

impl StepNalgebra {
    fn new(p: &[Problem], f: &Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        let cases = p
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let k = q.working.len();
                let a_w: Vec<f64> = q.working.iter().flat_map(|&c| q.row(c).to_vec()).collect();
                StepNalgebraCase {
                    l: DMatrix::from_row_slice(n, n, &f.l[i]),
                    h: DMatrix::from_row_slice(n, n, &q.h),
                    g: DVector::from_column_slice(&q.g),
                    w: DMatrix::from_column_slice(n, k, &f.w[i]),
                    a_w: DMatrix::from_row_slice(k, n, &a_w),
                    b_w: DVector::from_iterator(k, q.working.iter().map(|&c| q.b[c])),
                    s: DMatrix::from_row_slice(k, k, &f.s[i]),
                    ls: DMatrix::zeros(k, k),
                    lambda: DVector::zeros(k),
                    e: DVector::zeros(k),
                }
            })
            .collect();
        Self {
            cases,
            x: DVector::zeros(n),
            y: DVector::zeros(n),
            t: DVector::zeros(n),
            ok: false,
            last: 0,
        }
    }
}

impl Impl for StepNalgebra {
    fn run(&mut self, i: usize) {
        let c = &mut self.cases[i];
        self.y.copy_from(&c.g);
        self.y.gemv(1.0, &c.h, &self.x, 1.0);
        c.l.solve_lower_triangular_mut(&mut self.y);
        c.e.copy_from(&c.b_w);
        c.e.gemv(-1.0, &c.a_w, &self.x, 1.0);
        c.lambda.copy_from(&c.e);
        c.lambda.gemv_tr(-1.0, &c.w, &self.y, -1.0);
        let mut ls = std::mem::replace(&mut c.ls, DMatrix::zeros(0, 0));
        ls.copy_from(&c.s);
        match Cholesky::new(ls) {
            Some(chol) => {
                chol.solve_mut(&mut c.lambda);
                c.ls = chol.unpack_dirty();
                self.ok = true;
            }
            None => {
                c.ls = DMatrix::zeros(c.s.nrows(), c.s.nrows());
                self.ok = false;
            }
        }
        self.t.copy_from(&self.y);
        self.t.gemv(1.0, &c.w, &c.lambda, 1.0);
        c.l.tr_solve_lower_triangular_mut(&mut self.t);
        self.t.neg_mut();
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        if !self.ok {
            return vec![f64::NAN];
        }
        self.t
            .iter()
            .chain(self.cases[self.last].lambda.iter())
            .copied()
            .collect()
    }
}

struct StepFaerCase {
    l: Mat<f64>,
    h: Mat<f64>,
    g: Col<f64>,
    w: Mat<f64>,
    a_w: Mat<f64>,
    b_w: Col<f64>,
    s: Mat<f64>,
    ls: Mat<f64>,
    lambda: Col<f64>,
}

struct StepFaer {
    cases: Vec<StepFaerCase>,
    x: Col<f64>,
    y: Col<f64>,
    t: Col<f64>,
    mem: MemBuffer,
    ok: bool,
    last: usize,
}

impl StepFaer {
    fn new(p: &[Problem], f: &Factors) -> Self {
        let n = p.first().map_or(0, |q| q.n);
        let cases = p
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let k = q.working.len();
                StepFaerCase {
                    l: Mat::from_fn(n, n, |r, c| f.l[i][r * n + c]),
                    h: Mat::from_fn(n, n, |r, c| q.h[r * n + c]),
                    g: Col::from_fn(n, |r| q.g[r]),
                    w: Mat::from_fn(n, k, |r, j| f.w[i][j * n + r]),
                    a_w: Mat::from_fn(k, n, |j, c| q.row(q.working[j])[c]),
                    b_w: Col::from_fn(k, |j| q.b[q.working[j]]),
                    s: Mat::from_fn(k, k, |r, c| f.s[i][r * k + c]),
                    ls: Mat::zeros(k, k),
                    lambda: Col::zeros(k),
                }
            })
            .collect();
        Self {
            cases,
            x: Col::zeros(n),
            y: Col::zeros(n),
            t: Col::zeros(n),
            mem: MemBuffer::new(cholesky_in_place_scratch::<f64>(
                n,
                Par::Seq,
                Default::default(),
            )),
            ok: false,
            last: 0,
        }
    }
}

impl Impl for StepFaer {
    fn run(&mut self, i: usize) {
        let c = &mut self.cases[i];
        self.y.as_mat_mut().copy_from(c.g.as_mat());
        matmul(
            self.y.as_mat_mut(),
            Accum::Add,
            c.h.as_ref(),
            self.x.as_mat(),
            1.0,
            Par::Seq,
        );
        solve_lower_triangular_in_place(c.l.as_ref(), self.y.as_mat_mut(), Par::Seq);
        // λ = −(W y + b_W − A_W x)
        c.lambda.as_mat_mut().copy_from(c.b_w.as_mat());
        matmul(
            c.lambda.as_mat_mut(),
            Accum::Add,
            c.a_w.as_ref(),
            self.x.as_mat(),
            -1.0,
            Par::Seq,
        );
        matmul(
            c.lambda.as_mat_mut(),
            Accum::Add,
            c.w.transpose(),
            self.y.as_mat(),
            1.0,
            Par::Seq,
        );
        for j in 0..c.lambda.nrows() {
            c.lambda[j] = -c.lambda[j];
        }
        c.ls.as_mut().copy_from(c.s.as_ref());
        self.ok = cholesky_in_place(
            c.ls.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .is_ok();
        solve_in_place(
            c.ls.as_ref(),
            c.lambda.as_mat_mut(),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
        self.t.as_mat_mut().copy_from(self.y.as_mat());
        matmul(
            self.t.as_mat_mut(),
            Accum::Add,
            c.w.as_ref(),
            c.lambda.as_mat(),
            1.0,
            Par::Seq,
        );
        solve_upper_triangular_in_place(c.l.transpose(), self.t.as_mat_mut(), Par::Seq);
        for r in 0..self.t.nrows() {
            self.t[r] = -self.t[r];
        }
        self.last = i;
    }

    fn result(&self) -> Vec<f64> {
        if !self.ok {
            return vec![f64::NAN];
        }
        let lambda = &self.cases[self.last].lambda;
        (0..self.t.nrows())
            .map(|r| self.t[r])
            .chain((0..lambda.nrows()).map(|j| lambda[j]))
            .collect()
    }
}

// ---- the dense KKT system ----

/// [H A_Wᵀ; A_W 0] [z; λ] = [−g; b_W] as the exactness test builds it (row-major).
fn kkt_system(q: &Problem) -> (usize, Vec<f64>, Vec<f64>) {
    let (n, k) = (q.n, q.working.len());
    let dim = n + k;
    let mut m = vec![0.0; dim * dim];
    let mut rhs = vec![0.0; dim];
    for r in 0..n {
        for c in 0..n {
            m[r * dim + c] = q.h[r * n + c];
        }
        rhs[r] = -q.g[r];
    }
    for (j, &row) in q.working.iter().enumerate() {
        for c in 0..n {
            m[(n + j) * dim + c] = q.a[row * n + c];
            m[c * dim + n + j] = q.a[row * n + c];
        }
        rhs[n + j] = q.b[row];
    }
    (dim, m, rhs)
}

/// nalgebra's LU of the KKT matrix and its solve (allocating, as the test's does).
struct KktNalgebra {
    systems: Vec<(DMatrix<f64>, DVector<f64>)>,
    full: bool,
    sol: Option<DVector<f64>>,
}

impl KktNalgebra {
    fn new(p: &[Problem], full: bool) -> Self {
        Self {
            systems: p
                .iter()
                .map(|q| {
                    let (dim, m, rhs) = kkt_system(q);
                    (
                        DMatrix::from_row_slice(dim, dim, &m),
                        DVector::from_column_slice(&rhs),
                    )
                })
                .collect(),
            full,
            sol: None,
        }
    }
}

impl Impl for KktNalgebra {
    fn run(&mut self, i: usize) {
        let (m, rhs) = &self.systems[i];
        self.sol = if self.full {
            m.clone().full_piv_lu().solve(rhs)
        } else {
            m.clone().lu().solve(rhs)
        };
    }

    fn result(&self) -> Vec<f64> {
        self.sol
            .as_ref()
            .map_or(vec![f64::NAN], |s| s.iter().copied().collect())
    }
}

/// faer's LU of the same system and its solve (allocating, as its high-level API does).
struct KktFaer {
    systems: Vec<(Mat<f64>, Col<f64>)>,
    full: bool,
    sol: Col<f64>,
}

impl KktFaer {
    fn new(p: &[Problem], full: bool) -> Self {
        Self {
            systems: p
                .iter()
                .map(|q| {
                    let (dim, m, rhs) = kkt_system(q);
                    (
                        Mat::from_fn(dim, dim, |r, c| m[r * dim + c]),
                        Col::from_fn(dim, |r| rhs[r]),
                    )
                })
                .collect(),
            full,
            sol: Col::zeros(0),
        }
    }
}

impl Impl for KktFaer {
    fn run(&mut self, i: usize) {
        let (m, rhs) = &self.systems[i];
        self.sol = if self.full {
            m.full_piv_lu().solve(rhs)
        } else {
            m.partial_piv_lu().solve(rhs)
        };
    }

    fn result(&self) -> Vec<f64> {
        (0..self.sol.nrows()).map(|r| self.sol[r]).collect()
    }
}
