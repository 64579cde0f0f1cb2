//! An exact primal active-set solver for the small dense MPC QP (N_c + 1 variables), beside
//! clarabel and checked against it (tests). It keeps a working set W of active rows and moves
//! from a feasible point along the step of the equality-constrained problem on W, stopping
//! when the step vanishes and every multiplier is non-negative (Nocedal & Wright, Alg. 16.3).
//!
//! The step is computed in the range space of H (N&W §16.2): H = L Lᵀ is factored once per
//! solve, each working row a_c enters as w_c = L⁻¹ a_c, and the multipliers solve the small
//! Schur complement S = A_W H⁻¹ A_Wᵀ = [w_i · w_j], whose entries are updated as rows enter
//! and leave; only S (at most n × n) is refactored per iteration.
//!
//! A warm start ([`ActiveSet::solve_warm`]) first tries the working set of the previous solve
//! (in MPC the active rows change little from one control period to the next): the
//! equality-constrained minimum on it, if feasible, is the start, and usually already the
//! optimum; otherwise the solve starts cold from the caller's feasible point.
//! All buffers are sized at construction; a solve allocates nothing.
//!
//! Problem: min ½ zᵀ H z + gᵀ z  s.t.  A z ≤ b  (H positive definite).

/// Why the active-set solver gave up (the caller then uses clarabel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ActiveSetError {
    #[error("the start point is infeasible")]
    InfeasibleStart,
    #[error("H is not positive definite, or the working set is dependent")]
    Singular,
    #[error("no convergence within the iteration cap")]
    IterationCap,
}

/// Preallocated workspace for problems of up to `n_max` variables and `m_max` rows.
#[derive(Debug, Clone)]
pub struct ActiveSet {
    n_max: usize,
    m_max: usize,
    working: Vec<usize>,
    /// The working set of the last successful solve (the warm start's guess).
    previous: Vec<usize>,
    in_working: Vec<bool>,
    /// Cholesky factor of H (lower, row-major, stride `n_max`).
    l: Vec<f64>,
    /// w_j = L⁻¹ a_c for the j-th working row (row j, stride `n_max`).
    w: Vec<f64>,
    /// S = [w_i · w_j] and its Cholesky factor (stride `n_max`).
    s: Vec<f64>,
    ls: Vec<f64>,
    /// Step, multipliers, and scratch of length `n_max`.
    p: Vec<f64>,
    lambda: Vec<f64>,
    y: Vec<f64>,
    /// Slack b − A x of every row, and A p of the current step.
    slack: Vec<f64>,
    ap: Vec<f64>,
}

/// A dense QP, row-major.
#[derive(Debug, Clone, Copy)]
pub struct DenseQp<'a> {
    pub n: usize,
    pub m: usize,
    pub h: &'a [f64],
    pub g: &'a [f64],
    pub a: &'a [f64],
    pub b: &'a [f64],
}

impl DenseQp<'_> {
    /// Row `i` of A.
    fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }

    /// The feasibility tolerance: 1e-9 of the largest |b|, at least 1e-9.
    fn feas_tol(&self) -> f64 {
        1e-9 * self.b.iter().fold(1.0_f64, |s, v| s.max(v.abs()))
    }
}

impl ActiveSet {
    pub fn new(n_max: usize, m_max: usize) -> Self {
        let nn = n_max * n_max;
        Self {
            n_max,
            m_max,
            working: Vec::with_capacity(n_max),
            previous: Vec::with_capacity(n_max),
            in_working: vec![false; m_max],
            l: vec![0.0; nn],
            w: vec![0.0; nn],
            s: vec![0.0; nn],
            ls: vec![0.0; nn],
            p: vec![0.0; n_max],
            lambda: vec![0.0; n_max],
            y: vec![0.0; n_max],
            slack: vec![0.0; m_max],
            ap: vec![0.0; m_max],
        }
    }

    /// Rows in the working set of the last successful solve (its active constraints).
    pub fn last_working_set_len(&self) -> usize {
        self.previous.len()
    }

    /// Forget the previous working set (the next warm start is a cold one).
    pub fn forget(&mut self) {
        self.previous.clear();
    }

    /// Solve from the feasible start `x` (overwritten with the solution), the working set
    /// being the rows active at `x`. Returns the number of iterations.
    pub fn solve(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> Result<u32, ActiveSetError> {
        debug_assert!(qp.n <= self.n_max && qp.m <= self.m_max);
        if !self.factor_h(qp) {
            return Err(ActiveSetError::Singular);
        }
        self.cold(qp, x)
    }

    /// Solve, trying first the previous solve's working set: its equality-constrained
    /// minimum, if feasible, is the start; else start cold from the feasible `x`.
    pub fn solve_warm(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> Result<u32, ActiveSetError> {
        debug_assert!(qp.n <= self.n_max && qp.m <= self.m_max);
        if !self.factor_h(qp) {
            return Err(ActiveSetError::Singular);
        }
        if self.previous.is_empty() || self.previous.iter().any(|&c| c >= qp.m) {
            return self.cold(qp, x);
        }
        self.clear_working(qp.m);
        for j in 0..self.previous.len() {
            self.add_row(qp, self.previous[j]);
        }
        let n = qp.n;
        if self.step(qp, x) {
            let tol = qp.feas_tol();
            let mut feasible = true;
            for i in 0..qp.m {
                let ax: f64 = (0..n).map(|r| qp.row(i)[r] * (x[r] + self.p[r])).sum();
                self.slack[i] = qp.b[i] - ax;
                feasible &= self.slack[i] >= -tol;
            }
            if feasible {
                for (xi, pi) in x.iter_mut().zip(&self.p) {
                    *xi += pi;
                }
                // λ of this step are the multipliers at the new x: optimal if none is negative
                let Some(j) = most_negative(&self.lambda[..self.working.len()]) else {
                    return Ok(1);
                };
                self.remove_at(j);
                return self.iterate(qp, x, 1);
            }
        }
        self.cold(qp, x)
    }

    /// Start from the rows active at the feasible `x` (at most n; a dependent set shows up
    /// as a singular S and its newest row is dropped).
    fn cold(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> Result<u32, ActiveSetError> {
        let tol = qp.feas_tol();
        for i in 0..qp.m {
            self.slack[i] = qp.b[i] - dot(qp.row(i), x);
        }
        if self.slack[..qp.m].iter().any(|s| *s < -tol) {
            return Err(ActiveSetError::InfeasibleStart);
        }
        self.clear_working(qp.m);
        for i in 0..qp.m {
            if self.working.len() < qp.n && self.slack[i].abs() <= tol && !self.dependent_box(qp, i)
            {
                self.add_row(qp, i);
            }
        }
        self.iterate(qp, x, 0)
    }

    /// Alg. 16.3 from `x` (feasible, the working rows active, `slack` current).
    fn iterate(
        &mut self,
        qp: &DenseQp<'_>,
        x: &mut [f64],
        done: u32,
    ) -> Result<u32, ActiveSetError> {
        let n = qp.n;
        let cap = 10 * (n + qp.m) as u32;
        // after a full, unblocked step x is the working set's minimum: the next step is zero
        // but for rounding, which on an ill-conditioned H can stay above any fixed threshold
        let mut on_minimum = false;
        for iter in done + 1..=done + cap {
            if !self.step(qp, x) {
                // a dependent working set: drop the newest row and retry
                if self.working.is_empty() {
                    return Err(ActiveSetError::Singular);
                }
                self.remove_at(self.working.len() - 1);
                continue;
            }
            let p_norm = self.p[..n].iter().fold(0.0_f64, |s, v| s.max(v.abs()));
            let x_norm = x.iter().fold(1.0_f64, |s, v| s.max(v.abs()));
            if on_minimum || p_norm <= 1e-12 * x_norm {
                on_minimum = false;
                // optimal if every multiplier is non-negative; else drop the most negative
                let Some(j) = most_negative(&self.lambda[..self.working.len()]) else {
                    self.previous.clear();
                    self.previous.extend_from_slice(&self.working);
                    return Ok(iter);
                };
                self.remove_at(j);
                continue;
            }
            let (alpha, blocking) = self.longest_step(qp);
            for (xi, pi) in x.iter_mut().zip(&self.p) {
                *xi += alpha * pi;
            }
            for i in 0..qp.m {
                self.slack[i] -= alpha * self.ap[i];
            }
            match blocking {
                Some(_) if self.working.len() == n => return Err(ActiveSetError::Singular),
                Some(i) => self.add_row(qp, i),
                None => on_minimum = true,
            }
        }
        Err(ActiveSetError::IterationCap)
    }

    /// H = L Lᵀ into `l`; false if H is not (numerically) positive definite.
    fn factor_h(&mut self, qp: &DenseQp<'_>) -> bool {
        let n = qp.n;
        for r in 0..n {
            for c in 0..n {
                self.l[r * self.n_max + c] = qp.h[r * n + c];
            }
        }
        cholesky(&mut self.l, n, self.n_max)
    }

    fn clear_working(&mut self, m: usize) {
        self.working.clear();
        self.in_working[..m].iter_mut().for_each(|w| *w = false);
    }

    /// Row `c` enters the working set: w = L⁻¹ a_c and its row and column of S.
    fn add_row(&mut self, qp: &DenseQp<'_>, c: usize) {
        let (n, nm, j) = (qp.n, self.n_max, self.working.len());
        let wj = &mut self.w[j * nm..j * nm + n];
        wj.copy_from_slice(qp.row(c));
        forward(&self.l, nm, wj);
        for i in 0..=j {
            let v = dot(&self.w[i * nm..i * nm + n], &self.w[j * nm..j * nm + n]);
            self.s[i * nm + j] = v;
            self.s[j * nm + i] = v;
        }
        self.working.push(c);
        self.in_working[c] = true;
    }

    /// The j-th working row leaves: its w and its row and column of S are removed.
    fn remove_at(&mut self, j: usize) {
        let (nm, k) = (self.n_max, self.working.len());
        let c = self.working.remove(j);
        self.in_working[c] = false;
        self.w.copy_within((j + 1) * nm..k * nm, j * nm);
        for r in 0..k - 1 {
            let rs = r + usize::from(r >= j);
            for col in 0..k - 1 {
                let cs = col + usize::from(col >= j);
                self.s[r * nm + col] = self.s[rs * nm + cs];
            }
        }
    }

    /// The step p from `x` to the minimum on the working set (A_W (x + p) = b_W) and its
    /// multipliers λ: H p + A_Wᵀ λ = −∇f. With y = L⁻¹ ∇f, S λ = −(W y + e), e = b_W − A_W x,
    /// and p = −L⁻ᵀ (y + Wᵀ λ). False when S is singular.
    fn step(&mut self, qp: &DenseQp<'_>, x: &[f64]) -> bool {
        let (n, nm, k) = (qp.n, self.n_max, self.working.len());
        for r in 0..n {
            self.y[r] = qp.g[r] + dot(&qp.h[r * n..(r + 1) * n], x);
        }
        forward(&self.l, nm, &mut self.y[..n]);
        for j in 0..k {
            let e = qp.b[self.working[j]] - dot(qp.row(self.working[j]), x);
            self.lambda[j] = -(dot(&self.w[j * nm..j * nm + n], &self.y[..n]) + e);
        }
        for r in 0..k {
            for c in 0..=r {
                self.ls[r * nm + c] = self.s[r * nm + c];
            }
        }
        if !cholesky(&mut self.ls, k, nm) {
            return false;
        }
        forward(&self.ls, nm, &mut self.lambda[..k]);
        backward(&self.ls, nm, &mut self.lambda[..k]);
        let t = &mut self.p[..n];
        t.copy_from_slice(&self.y[..n]);
        for j in 0..k {
            let lj = self.lambda[j];
            for (ti, wi) in t.iter_mut().zip(&self.w[j * nm..j * nm + n]) {
                *ti += lj * wi;
            }
        }
        backward(&self.l, nm, t);
        t.iter_mut().for_each(|v| *v = -*v);
        true
    }

    /// Whether row `i` is the opposite side of a box row already in the working set (both
    /// sides of one bound cannot be active unless the box is empty).
    fn dependent_box(&self, qp: &DenseQp<'_>, i: usize) -> bool {
        self.working.iter().any(|&c| {
            qp.row(c)
                .iter()
                .zip(qp.row(i))
                .all(|(a, b)| (a + b).abs() <= 1e-15)
        })
    }

    /// The longest feasible step along p (at most 1) and the row that blocks it; fills `ap`.
    fn longest_step(&mut self, qp: &DenseQp<'_>) -> (f64, Option<usize>) {
        let n = qp.n;
        let mut alpha = 1.0;
        let mut blocking = None;
        for i in 0..qp.m {
            let ap = dot(qp.row(i), &self.p[..n]);
            self.ap[i] = ap;
            if !self.in_working[i] && ap > 1e-14 {
                let t = self.slack[i].max(0.0) / ap;
                if t < alpha {
                    alpha = t;
                    blocking = Some(i);
                }
            }
        }
        (alpha, blocking)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>()
}

/// The working-set index of the most negative multiplier (below −1e-12), if any.
fn most_negative(lambda: &[f64]) -> Option<usize> {
    let (mut j_min, mut l_min) = (None, -1e-12);
    for (j, l) in lambda.iter().enumerate() {
        if *l < l_min {
            (j_min, l_min) = (Some(j), *l);
        }
    }
    j_min
}

/// In-place Cholesky of the k×k leading block (lower triangle read and written, stride
/// `stride`). False when a pivot is not above 1e-13 of the largest diagonal entry.
fn cholesky(a: &mut [f64], k: usize, stride: usize) -> bool {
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

/// Solve L y = v in place (L lower, from [`cholesky`]).
fn forward(l: &[f64], stride: usize, v: &mut [f64]) {
    for r in 0..v.len() {
        let mut s = v[r];
        for c in 0..r {
            s -= l[r * stride + c] * v[c];
        }
        v[r] = s / l[r * stride + r];
    }
}

/// Solve Lᵀ x = v in place.
fn backward(l: &[f64], stride: usize, v: &mut [f64]) {
    for r in (0..v.len()).rev() {
        let mut s = v[r];
        for c in r + 1..v.len() {
            s -= l[c * stride + r] * v[c];
        }
        v[r] = s / l[r * stride + r];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed<'a>(h: &'a [f64], g: &'a [f64], a: &'a [f64], b: &'a [f64]) -> DenseQp<'a> {
        DenseQp {
            n: 2,
            m: 4,
            h,
            g,
            a,
            b,
        }
    }

    #[test]
    fn a_box_constrained_quadratic() {
        // min (x−2)² + (y+3)² s.t. |x| ≤ 1, |y| ≤ 1  →  (1, −1)
        let h = [2.0, 0.0, 0.0, 2.0];
        let g = [-4.0, 6.0];
        let a = [1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0];
        let b = [1.0; 4];
        let qp = boxed(&h, &g, &a, &b);
        let mut s = ActiveSet::new(2, 4);
        let mut x = [0.0, 0.0];
        s.solve(&qp, &mut x).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] + 1.0).abs() < 1e-12);
        // interior optimum
        let g = [-1.0, 1.0];
        let qp = DenseQp { g: &g, ..qp };
        let mut x = [0.9, -0.9];
        s.solve(&qp, &mut x).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-12 && (x[1] + 0.5).abs() < 1e-12);
        // an infeasible start is refused
        let mut x = [3.0, 0.0];
        assert_eq!(s.solve(&qp, &mut x), Err(ActiveSetError::InfeasibleStart));
        // a matrix that is not positive definite is refused
        let h = [1.0, 2.0, 2.0, 1.0];
        let mut x = [0.0, 0.0];
        assert_eq!(
            s.solve(&DenseQp { h: &h, ..qp }, &mut x),
            Err(ActiveSetError::Singular)
        );
    }

    #[test]
    fn a_warm_start_on_the_right_working_set_takes_one_iteration() {
        // min (x−2)² + (y−0.3)² s.t. |x| ≤ 1, |y| ≤ 1  →  (1, 0.3), row 0 active
        let h = [2.0, 0.0, 0.0, 2.0];
        let g = [-4.0, -0.6];
        let a = [1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0];
        let b = [1.0; 4];
        let qp = boxed(&h, &g, &a, &b);
        let mut s = ActiveSet::new(2, 4);
        let mut x = [0.0, 0.0];
        let cold = s.solve_warm(&qp, &mut x).unwrap();
        assert!(cold > 1, "a cold solve steps to the bound first ({cold})");
        // a slightly different problem with the same active row
        let g = [-3.8, -0.5];
        let qp = DenseQp { g: &g, ..qp };
        let mut x = [0.0, 0.0];
        assert_eq!(s.solve_warm(&qp, &mut x), Ok(1));
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 0.25).abs() < 1e-12);
        // a problem where the previous set is wrong: the optimum moves inside
        let g = [-1.0, -0.5];
        let qp = DenseQp { g: &g, ..qp };
        let mut x = [0.0, 0.0];
        s.solve_warm(&qp, &mut x).unwrap();
        assert!((x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.25).abs() < 1e-12);
        // forgotten, the same problem starts cold again
        s.forget();
        let g = [-3.8, -0.5];
        let qp = DenseQp { g: &g, ..qp };
        let mut x = [0.0, 0.0];
        assert!(s.solve_warm(&qp, &mut x).unwrap() > 1);
    }
}
