//! The DYC's Riccati designs over its speed grids (`configs/controllers/dyc.toml`):
//!
//! - the continuous one of the yaw-moment LQR (`ddev_dyc::lqr::care`: the sign function of the
//!   4×4 Hamiltonian, a least-squares P, three Newton–Kleinman steps with a 4×4 Kronecker
//!   Lyapunov solve) on nalgebra's fixed-size 2×2 and 4×4 types, against the same algorithm
//!   on faer's matrices;
//! - the discrete one of the steering-failure fallback (`ddev_dyc::dlqr::dlqr`: the
//!   structure-preserving doubling algorithm on the sampled 4-state model) on nalgebra's
//!   dynamic matrices, against the same algorithm on faer's.
//!
//! Both are design-time code (the step looks its gains up), so they allocate on either side.

use ddev_dyc::dlqr::{dlqr, zero_order_hold};
use ddev_dyc::lqr::care;
use ddev_dyc::{DycConfig, SteeringFallback};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;
use ddev_vehicle::two_dof::TwoDof;
use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, MatRef};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

use crate::compare::{Impl, Row, check, compare};

pub fn bench(crit: &mut criterion::Criterion, rows: &mut Vec<Row>) -> Result<(), String> {
    let params = VehicleParams::paper().map_err(|e| e.to_string())?;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/controllers/dyc.toml");
    let cfg = DycConfig::load(&path).map_err(|e| e.to_string())?;
    let l = &cfg.lqr;
    let grid = |step: f64| {
        let n = ((l.schedule_max_mps - l.schedule_min_mps) / step).ceil() as usize + 1;
        (0..n)
            .map(|i| (l.schedule_min_mps + i as f64 * step).min(l.schedule_max_mps))
            .collect::<Vec<f64>>()
    };

    let q = Matrix2::new(l.q_beta, 0.0, 0.0, l.q_yaw_rate);
    let care_cases: Vec<CareCase> = grid(l.schedule_step_mps)
        .into_iter()
        .map(|vx| {
            let m = TwoDof::linear(&params, vx);
            (m.a, m.b, q, l.r_mz)
        })
        .collect();
    compare(
        crit,
        rows,
        "dyc_care",
        "2x2",
        care_cases.len(),
        &mut [
            ("nalgebra", &mut CareNalgebra::new(&care_cases)),
            ("faer", &mut CareFaer::new(&care_cases)),
        ],
    )?;

    let f = &cfg.fallback;
    let q4 = DMatrix::from_diagonal(&DVector::from_column_slice(&[
        f.q_lateral,
        f.q_heading,
        f.q_beta,
        f.q_yaw_rate,
    ]));
    let fallback_grid = grid(f.schedule_step_mps);
    let dare_cases: Vec<DareCase> = fallback_grid
        .iter()
        .map(|&vx| {
            let (a, b) = design_model(&params, f.design_front_stiffness_fraction, vx);
            let (phi, gamma) = zero_order_hold(&a, &b, 0.01);
            (phi, gamma, q4.clone(), f.r_mz)
        })
        .collect();
    // the cases are the fallback's own designs: its scheduled gains are their K
    let fallback =
        SteeringFallback::new(&params, cfg.fallback, &cfg.lqr, 0.01).map_err(|e| e.to_string())?;
    let mut reference = DareNalgebra::new(&dare_cases);
    for (i, &vx) in fallback_grid.iter().enumerate() {
        reference.run(i);
        let out = reference.result();
        check(
            &format!("DARE at {vx} m/s against the fallback's gains"),
            &fallback.gains_at(vx),
            out.get(16..).unwrap_or_default(),
        )?;
    }
    compare(
        crit,
        rows,
        "dyc_dare",
        "4x4",
        dare_cases.len(),
        &mut [
            ("nalgebra", &mut reference),
            ("faer", &mut DareFaer::new(&dare_cases)),
        ],
    )
}

/// The fallback's design model at `vx`: x = [e_y, e_ψ, β, φ̇], u = M_z (as
/// `ddev_dyc::fallback` builds it).
fn design_model(p: &VehicleParams, front_fraction: f64, vx: f64) -> (DMatrix<f64>, DVector<f64>) {
    let cf = p.tire.cornering_stiffness_front_n_per_rad * front_fraction;
    let m = TwoDof::new(p, vx, cf, p.tire.cornering_stiffness_rear_n_per_rad);
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, vx,  vx,          0.0,
        0.0, 0.0, 0.0,         1.0,
        0.0, 0.0, m.a[(0, 0)], m.a[(0, 1)],
        0.0, 0.0, m.a[(1, 0)], m.a[(1, 1)],
    ]);
    (a, DVector::from_column_slice(&[0.0, 0.0, m.b[0], m.b[1]]))
}

type CareCase = (Matrix2<f64>, Vector2<f64>, Matrix2<f64>, f64);
type DareCase = (DMatrix<f64>, DVector<f64>, DMatrix<f64>, f64);
/// A case on faer's matrices: the model's two matrices, the state weight and R.
type FaerCase = (Mat<f64>, Mat<f64>, Mat<f64>, f64);

/// A matrix's entries row by row (NaN for a failed design).
fn entries(m: Option<MatRef<'_, f64>>, rows: usize, cols: usize) -> Vec<f64> {
    (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (r, c)))
        .map(|(r, c)| m.map_or(f64::NAN, |m| m[(r, c)]))
        .collect()
}

struct CareNalgebra<'a> {
    cases: &'a [CareCase],
    p: Option<Matrix2<f64>>,
}

impl<'a> CareNalgebra<'a> {
    fn new(cases: &'a [CareCase]) -> Self {
        Self { cases, p: None }
    }
}

impl Impl for CareNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let (a, b, q, r) = &self.cases[i];
        self.p = care(a, b, q, *r).ok();
    }

    fn result(&self) -> Vec<f64> {
        self.p.map_or(vec![f64::NAN; 4], |p| {
            vec![p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]]
        })
    }
}

struct CareFaer {
    cases: Vec<FaerCase>,
    p: Option<Mat<f64>>,
}

impl CareFaer {
    fn new(cases: &[CareCase]) -> Self {
        Self {
            cases: cases
                .iter()
                .map(|(a, b, q, r)| {
                    (
                        Mat::from_fn(2, 2, |i, j| a[(i, j)]),
                        Mat::from_fn(2, 1, |i, _| b[i]),
                        Mat::from_fn(2, 2, |i, j| q[(i, j)]),
                        *r,
                    )
                })
                .collect(),
            p: None,
        }
    }
}

impl Impl for CareFaer {
    fn run(&mut self, i: usize) {
        let (a, b, q, r) = &self.cases[i];
        self.p = care_faer(a.as_ref(), b.as_ref(), q.as_ref(), *r);
    }

    fn result(&self) -> Vec<f64> {
        entries(self.p.as_ref().map(|p| p.as_ref()), 2, 2)
    }
}

/// `ddev_dyc::lqr::care`'s algorithm on faer's matrices, step for step.
fn care_faer(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: f64,
) -> Option<Mat<f64>> {
    let s = Mat::from_fn(2, 2, |i, j| b[(i, 0)] * b[(j, 0)] / r);
    let mut z = Mat::from_fn(4, 4, |i, j| match (i < 2, j < 2) {
        (true, true) => a[(i, j)],
        (true, false) => -s[(i, j - 2)],
        (false, true) => -q[(i - 2, j)],
        (false, false) => -a[(j - 2, i - 2)],
    });
    let mut converged = false;
    for _ in 0..100 {
        let inv = z.partial_piv_lu().inverse();
        if !inv.norm_max().is_finite() {
            return None;
        }
        let c = z.determinant().abs().powf(1.0 / 4.0);
        if !c.is_finite() || c <= 0.0 {
            return None;
        }
        let next = Mat::from_fn(4, 4, |i, j| (z[(i, j)] / c + inv[(i, j)] * c) * 0.5);
        let change = (&next - &z).norm_max();
        z = next;
        if change <= 1e-13 * z.norm_max().max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged {
        return None;
    }
    // [W12; W22 + I] P = −[W11 + I; W21]
    let eye = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    let m = Mat::from_fn(4, 2, |i, j| {
        if i < 2 {
            z[(i, j + 2)]
        } else {
            z[(i, j + 2)] + eye(i - 2, j)
        }
    });
    let n = Mat::from_fn(4, 2, |i, j| {
        if i < 2 {
            -(z[(i, j)] + eye(i, j))
        } else {
            -z[(i, j)]
        }
    });
    let mtm = m.transpose() * &m;
    let p = mtm.partial_piv_lu().inverse() * (m.transpose() * &n);
    let mut p = Mat::from_fn(2, 2, |i, j| (p[(i, j)] + p[(j, i)]) * 0.5);
    for _ in 0..3 {
        p = newton_kleinman_step(a, b, q, r, p.as_ref())?;
    }
    (p.norm_max().is_finite()).then_some(p)
}

fn newton_kleinman_step(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: f64,
    p: MatRef<'_, f64>,
) -> Option<Mat<f64>> {
    let bp = b.transpose() * p;
    let k = Mat::from_fn(1, 2, |_, j| bp[(0, j)] / r);
    let ac = a - b * &k;
    let ktk = k.transpose() * &k;
    let rhs = Mat::from_fn(2, 2, |i, j| -(q[(i, j)] + ktk[(i, j)] * r));
    lyapunov_faer(ac.as_ref(), rhs.as_ref())
}

/// A_cᵀ X + X A_c = C through the Kronecker form, as `ddev_dyc::lqr::lyapunov`.
fn lyapunov_faer(ac: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Option<Mat<f64>> {
    let i2 = Mat::<f64>::identity(2, 2);
    let mut left = Mat::<f64>::zeros(4, 4);
    let mut right = Mat::<f64>::zeros(4, 4);
    faer::linalg::kron::kron(left.as_mut(), i2.as_ref(), ac.transpose());
    faer::linalg::kron::kron(right.as_mut(), ac.transpose(), i2.as_ref());
    let big = &left + &right;
    let rhs = Mat::from_fn(4, 1, |i, _| c[(i % 2, i / 2)]);
    let sol = big.partial_piv_lu().solve(&rhs);
    if !sol.norm_max().is_finite() {
        return None;
    }
    let x = Mat::from_fn(2, 2, |i, j| sol[(i + 2 * j, 0)]);
    Some(Mat::from_fn(2, 2, |i, j| (x[(i, j)] + x[(j, i)]) * 0.5))
}

struct DareNalgebra<'a> {
    cases: &'a [DareCase],
    out: Vec<f64>,
}

impl<'a> DareNalgebra<'a> {
    fn new(cases: &'a [DareCase]) -> Self {
        Self {
            cases,
            out: Vec::new(),
        }
    }
}

impl Impl for DareNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let (phi, gamma, q, r) = &self.cases[i];
        self.out = match dlqr(phi, gamma, q, *r) {
            // P row by row (symmetric), then K
            Ok((p, k)) => p.iter().chain(k.iter()).copied().collect(),
            Err(_) => vec![f64::NAN],
        };
    }

    fn result(&self) -> Vec<f64> {
        self.out.clone()
    }
}

struct DareFaer {
    cases: Vec<FaerCase>,
    out: Option<(Mat<f64>, Mat<f64>)>,
}

impl DareFaer {
    fn new(cases: &[DareCase]) -> Self {
        Self {
            cases: cases
                .iter()
                .map(|(phi, gamma, q, r)| {
                    let n = phi.nrows();
                    (
                        Mat::from_fn(n, n, |i, j| phi[(i, j)]),
                        Mat::from_fn(n, 1, |i, _| gamma[i]),
                        Mat::from_fn(n, n, |i, j| q[(i, j)]),
                        *r,
                    )
                })
                .collect(),
            out: None,
        }
    }
}

impl Impl for DareFaer {
    fn run(&mut self, i: usize) {
        let (phi, gamma, q, r) = &self.cases[i];
        self.out = dare_faer(phi.as_ref(), gamma.as_ref(), q.as_ref(), *r);
    }

    fn result(&self) -> Vec<f64> {
        match &self.out {
            Some((p, k)) => {
                let n = p.nrows();
                let mut v = entries(Some(p.as_ref()), n, n);
                v.extend(entries(Some(k.as_ref()), n, 1));
                v
            }
            None => vec![f64::NAN],
        }
    }
}

/// `ddev_dyc::dlqr::dlqr`'s doubling algorithm on faer's matrices, step for step.
fn dare_faer(
    phi: MatRef<'_, f64>,
    gamma: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: f64,
) -> Option<(Mat<f64>, Mat<f64>)> {
    let n = phi.nrows();
    let eye = Mat::<f64>::identity(n, n);
    let gg = gamma * gamma.transpose();
    let (mut a, mut g, mut h) = (
        phi.to_owned(),
        Mat::from_fn(n, n, |i, j| gg[(i, j)] / r),
        q.to_owned(),
    );
    let mut converged = false;
    for _ in 0..60 {
        let w = (&eye + &g * &h).partial_piv_lu().inverse();
        if !w.norm_max().is_finite() {
            return None;
        }
        let wa = &w * &a;
        let h_next = &h + a.transpose() * &h * &wa;
        g = &g + &a * &w * &g * a.transpose();
        a = &a * &wa;
        let change = (&h_next - &h).norm_max();
        h = h_next;
        if change <= 1e-12 * h.norm_max().max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged || !h.norm_max().is_finite() {
        return None;
    }
    let p = Mat::from_fn(n, n, |i, j| (h[(i, j)] + h[(j, i)]) * 0.5);
    let denom = r + (gamma.transpose() * &p * gamma)[(0, 0)];
    let gpp = gamma.transpose() * &p * phi;
    let k = Mat::from_fn(n, 1, |i, _| gpp[(0, i)] / denom);
    Some((p, k))
}
