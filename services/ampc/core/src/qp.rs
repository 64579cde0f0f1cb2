//! The condensed MPC QP on clarabel, with a sparsity pattern fixed by N_c alone so that one
//! solver is built at start-up and updated in place every cycle (presolve and zero-dropping
//! off, `update_P/q/A/b`).
//!
//! Variables z = [Δu₀ … Δu_{Nc−1}, ε]. Cost ½zᵀPz + qᵀz. Rows of A z + s = b, s ≥ 0:
//!   Δu_j ≤ Δu_max;  −Δu_j ≤ Δu_max                                  (eq. 18)
//!   Σ_{l≤j} Δu_l ≤ u_max − u(k−1);  −Σ_{l≤j} Δu_l ≤ u_max + u(k−1)   (eq. 18)
//!   ± (prediction of φ̇ or β at M horizon points) − ε ≤ limit ∓ free response   (soft)
//!   −ε ≤ 0

use clarabel::algebra::CscMatrix;

use crate::active_set::DenseQp;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};

/// Why the QP could not be built.
#[derive(Debug, Clone, thiserror::Error)]
pub enum QpBuildError {
    #[error("clarabel settings: {0}")]
    Settings(String),
    #[error("clarabel solver: {0}")]
    Solver(String),
}

/// Sizes and limits that fix the QP's structure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpShape {
    pub nc: usize,
    /// Horizon points with soft stability rows.
    pub m_stab: usize,
    pub max_iter: u32,
    pub time_limit_s: f64,
    pub tolerance: f64,
}

/// Numbers of one cycle, written by the prediction code.
#[derive(Debug, Clone, PartialEq)]
pub struct QpData {
    /// Dense Hessian of ΔU (nc × nc, row-major) and the slack weight.
    pub h: Vec<f64>,
    pub rho: f64,
    /// Gradient over ΔU.
    pub g: Vec<f64>,
    /// Stability rows: `m_stab × 2` quantities (φ̇ then β per point), each a row of nc
    /// sensitivities (row-major: point, quantity, column), with upper limits and free responses.
    pub stab_rows: Vec<f64>,
    pub stab_limit: Vec<f64>,
    pub stab_free: Vec<f64>,
    pub du_max: f64,
    pub u_max: f64,
    pub u_prev: f64,
}

impl QpData {
    pub fn zeros(shape: &QpShape) -> Self {
        let (nc, m) = (shape.nc, shape.m_stab);
        Self {
            h: vec![0.0; nc * nc],
            rho: 1.0,
            g: vec![0.0; nc],
            stab_rows: vec![0.0; 2 * m * nc],
            stab_limit: vec![1.0; 2 * m],
            stab_free: vec![0.0; 2 * m],
            du_max: 0.01,
            u_max: 0.5,
            u_prev: 0.0,
        }
    }
}

/// Outcome of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpResult {
    pub status: SolverStatus,
    pub iterations: u32,
}

/// The QP in clarabel's form: ½zᵀPz + qᵀz s.t. Az + s = b, s ≥ 0.
pub struct Assembled {
    pub p: CscMatrix<f64>,
    pub a: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub b: Vec<f64>,
    /// Start of the stability entries of each ΔU column in `a.nzval`.
    pub col_stab_start: Vec<usize>,
}

/// The QP and its solver.
pub struct MpcQp {
    shape: QpShape,
    solver: DefaultSolver<f64>,
    p_nz: Vec<f64>,
    a_nz: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    /// Start of the stability entries of each ΔU column in `a_nz`.
    col_stab_start: Vec<usize>,
}

impl std::fmt::Debug for MpcQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcQp")
            .field("shape", &self.shape)
            .finish_non_exhaustive()
    }
}

impl MpcQp {
    pub fn n_vars(shape: &QpShape) -> usize {
        shape.nc + 1
    }

    pub fn n_rows(shape: &QpShape) -> usize {
        4 * shape.nc + 4 * shape.m_stab + 1
    }

    /// Build the pattern and the solver from a representative `data`.
    pub fn new(shape: QpShape, data: &QpData) -> Result<Self, QpBuildError> {
        let Assembled {
            p,
            a,
            q,
            b,
            col_stab_start,
        } = Self::assemble(&shape, data);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            // The data arrive normalised (max diag of P = 1, stability rows divided by their
            // limits), and clarabel keeps the equilibration of the first problem for every
            // update; without it, an updated solver takes the same path as a fresh one.
            .equilibrate_enable(false)
            .max_iter(shape.max_iter)
            .time_limit(shape.time_limit_s)
            .tol_gap_abs(shape.tolerance)
            .tol_gap_rel(shape.tolerance)
            .tol_feas(shape.tolerance)
            .max_threads(1)
            .build()
            .map_err(|e| QpBuildError::Settings(e.to_string()))?;
        let cones = [NonnegativeConeT(Self::n_rows(&shape))];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| QpBuildError::Solver(format!("{e:?}")))?;
        Ok(Self {
            shape,
            solver,
            p_nz: p.nzval,
            a_nz: a.nzval,
            q,
            b,
            col_stab_start,
        })
    }

    /// A fresh clarabel problem for `data` (for tests and the naive benchmark baseline).
    pub fn assemble(shape: &QpShape, data: &QpData) -> Assembled {
        let nc = shape.nc;
        let m = shape.m_stab;
        let n = nc + 1;
        let rows = Self::n_rows(shape);
        // P: dense upper triangle over ΔU, diagonal for ε
        let mut p_col = vec![0];
        let (mut p_row, mut p_val) = (Vec::new(), Vec::new());
        for j in 0..nc {
            for i in 0..=j {
                p_row.push(i);
                p_val.push(data.h[i * nc + j]);
            }
            p_col.push(p_row.len());
        }
        p_row.push(nc);
        p_val.push(data.rho);
        p_col.push(p_row.len());
        let p = CscMatrix::new(n, n, p_col, p_row, p_val);
        // A column by column
        let stab0 = 4 * nc;
        let mut a_col = vec![0];
        let (mut a_row, mut a_val) = (Vec::new(), Vec::new());
        let mut col_stab_start = Vec::with_capacity(nc);
        for j in 0..nc {
            a_row.push(j);
            a_val.push(1.0);
            a_row.push(nc + j);
            a_val.push(-1.0);
            for i in j..nc {
                a_row.push(2 * nc + i);
                a_val.push(1.0);
            }
            for i in j..nc {
                a_row.push(3 * nc + i);
                a_val.push(-1.0);
            }
            col_stab_start.push(a_val.len());
            for k in 0..2 * m {
                let s = data.stab_rows[k * nc + j];
                a_row.push(stab0 + 2 * k);
                a_val.push(s);
                a_row.push(stab0 + 2 * k + 1);
                a_val.push(-s);
            }
            a_col.push(a_row.len());
        }
        for k in 0..4 * m {
            a_row.push(stab0 + k);
            a_val.push(-1.0);
        }
        a_row.push(rows - 1);
        a_val.push(-1.0);
        a_col.push(a_row.len());
        let a = CscMatrix::new(rows, n, a_col, a_row, a_val);
        let mut q = data.g.clone();
        q.push(0.0);
        let mut b = vec![0.0; rows];
        Self::fill_b(shape, data, &mut b);
        Assembled {
            p,
            a,
            q,
            b,
            col_stab_start,
        }
    }

    /// Right-hand side b of A z ≤ b (shared by clarabel and the dense solver).
    pub fn fill_b(shape: &QpShape, data: &QpData, b: &mut [f64]) {
        let (nc, m) = (shape.nc, shape.m_stab);
        for j in 0..nc {
            b[j] = data.du_max;
            b[nc + j] = data.du_max;
            b[2 * nc + j] = data.u_max - data.u_prev;
            b[3 * nc + j] = data.u_max + data.u_prev;
        }
        for k in 0..2 * m {
            b[4 * nc + 2 * k] = data.stab_limit[k] - data.stab_free[k];
            b[4 * nc + 2 * k + 1] = data.stab_limit[k] + data.stab_free[k];
        }
        b[4 * nc + 4 * m] = 0.0;
    }

    /// Write this cycle's numbers into the solver (no allocation) and solve.
    pub fn solve(&mut self, data: &QpData) -> QpResult {
        let nc = self.shape.nc;
        let m = self.shape.m_stab;
        let mut k = 0;
        for j in 0..nc {
            for i in 0..=j {
                self.p_nz[k] = data.h[i * nc + j];
                k += 1;
            }
        }
        self.p_nz[k] = data.rho;
        for j in 0..nc {
            let mut pos = self.col_stab_start[j];
            for r in 0..2 * m {
                let s = data.stab_rows[r * nc + j];
                self.a_nz[pos] = s;
                self.a_nz[pos + 1] = -s;
                pos += 2;
            }
        }
        self.q[..nc].copy_from_slice(&data.g);
        self.q[nc] = 0.0;
        Self::fill_b(&self.shape, data, &mut self.b);
        let updated = self
            .solver
            .update_P(&self.p_nz)
            .and_then(|_| self.solver.update_A(&self.a_nz))
            .and_then(|_| self.solver.update_q(&self.q))
            .and_then(|_| self.solver.update_b(&self.b));
        if updated.is_err() {
            return QpResult {
                status: SolverStatus::NumericalError,
                iterations: 0,
            };
        }
        self.solver.solve();
        QpResult {
            status: self.solver.solution.status,
            iterations: self.solver.solution.iterations,
        }
    }

    /// The solution z = [ΔU, ε] of the last solve.
    pub fn solution(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// The primal slacks s = b − A z and the duals of the rows, of the last solve.
    pub fn slacks_and_duals(&self) -> (&[f64], &[f64]) {
        (&self.solver.solution.s, &self.solver.solution.z)
    }
}

/// The same QP densely (row-major), for the active-set solver: H (n × n), g, A (m × n), b.
/// Sized and its constant rows filled once ([`DenseQpData::new`]); each cycle
/// [`DenseQpData::update`] writes the numbers that change.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQpData {
    pub h: Vec<f64>,
    pub g: Vec<f64>,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

impl DenseQpData {
    /// Sized for `shape` (allocates), with the rows that never change: the increment and angle
    /// bounds and the slack's column.
    pub fn new(shape: &QpShape) -> Self {
        let (nc, m) = (shape.nc, shape.m_stab);
        let (n, rows) = (nc + 1, MpcQp::n_rows(shape));
        let mut a = vec![0.0; rows * n];
        for j in 0..nc {
            a[j * n + j] = 1.0;
            a[(nc + j) * n + j] = -1.0;
            for l in 0..=j {
                a[(2 * nc + j) * n + l] = 1.0;
                a[(3 * nc + j) * n + l] = -1.0;
            }
        }
        for k in 0..2 * m {
            a[(4 * nc + 2 * k) * n + nc] = -1.0;
            a[(4 * nc + 2 * k + 1) * n + nc] = -1.0;
        }
        a[(4 * nc + 4 * m) * n + nc] = -1.0;
        Self {
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            a,
            b: vec![0.0; rows],
        }
    }

    /// The dense form of `data` (allocates; for tests and references).
    pub fn of(shape: &QpShape, data: &QpData) -> Self {
        let mut me = Self::new(shape);
        me.update(shape, data);
        me
    }

    /// Write this cycle's numbers (H, g, the stability rows' sensitivities, b); no allocation.
    pub fn update(&mut self, shape: &QpShape, data: &QpData) {
        let (nc, m) = (shape.nc, shape.m_stab);
        let n = nc + 1;
        for i in 0..nc {
            self.h[i * n..i * n + nc].copy_from_slice(&data.h[i * nc..(i + 1) * nc]);
        }
        self.h[nc * n + nc] = data.rho;
        self.g[..nc].copy_from_slice(&data.g);
        self.g[nc] = 0.0;
        for k in 0..2 * m {
            let (up, down) = ((4 * nc + 2 * k) * n, (4 * nc + 2 * k + 1) * n);
            for j in 0..nc {
                let s = data.stab_rows[k * nc + j];
                self.a[up + j] = s;
                self.a[down + j] = -s;
            }
        }
        MpcQp::fill_b(shape, data, &mut self.b);
    }

    /// The solver's view of it.
    pub fn qp(&self) -> DenseQp<'_> {
        DenseQp {
            n: self.g.len(),
            m: self.b.len(),
            h: &self.h,
            g: &self.g,
            a: &self.a,
            b: &self.b,
        }
    }
}
