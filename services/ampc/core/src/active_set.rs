//! An exact primal active-set solver for the small dense MPC QP (N_c + 1 variables), beside
//! clarabel and checked against it (tests). It starts from a feasible point that always
//! exists here (ΔU = 0 and a slack large enough for the soft rows), keeps a working set of
//! active rows, solves the equality-constrained step by a dense KKT factorisation and stops
//! when the step vanishes and every multiplier is non-negative (Nocedal & Wright, Alg. 16.3).
//! All buffers are sized at construction; a solve allocates nothing.
//!
//! Problem: min ½ zᵀ H z + gᵀ z  s.t.  A z ≤ b  (H positive definite).

/// Why the active-set solver gave up (the caller then uses clarabel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ActiveSetError {
    #[error("the start point is infeasible")]
    InfeasibleStart,
    #[error("the KKT system of the working set is singular")]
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
    in_working: Vec<bool>,
    kkt: Vec<f64>,
    rhs: Vec<f64>,
    perm: Vec<usize>,
    grad: Vec<f64>,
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

impl ActiveSet {
    pub fn new(n_max: usize, m_max: usize) -> Self {
        let k = 2 * n_max;
        Self {
            n_max,
            m_max,
            working: Vec::with_capacity(n_max),
            in_working: vec![false; m_max],
            kkt: vec![0.0; k * k],
            rhs: vec![0.0; k],
            perm: vec![0; k],
            grad: vec![0.0; n_max],
        }
    }

    /// Solve from the feasible start `x` (overwritten with the solution). Returns the number
    /// of iterations.
    pub fn solve(&mut self, qp: &DenseQp<'_>, x: &mut [f64]) -> Result<u32, ActiveSetError> {
        let (n, m) = (qp.n, qp.m);
        debug_assert!(n <= self.n_max && m <= self.m_max);
        let scale_b = qp.b.iter().fold(1.0_f64, |s, v| s.max(v.abs()));
        let feas_tol = 1e-9 * scale_b;
        if (0..m).any(|i| dot(row(qp, i), x) > qp.b[i] + feas_tol) {
            return Err(ActiveSetError::InfeasibleStart);
        }
        self.start_working_set(qp, x, feas_tol);
        let cap = 10 * (n + m) as u32;
        for iter in 1..=cap {
            let k = n + self.working.len();
            if !self.solve_kkt(qp, x) {
                // a dependent working set: drop the newest row and retry
                if let Some(c) = self.working.pop() {
                    self.in_working[c] = false;
                    continue;
                }
                return Err(ActiveSetError::Singular);
            }
            let (p, lambda) = self.rhs[..k].split_at(n);
            let p_norm = p.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
            let x_norm = x.iter().fold(1.0_f64, |s, v| s.max(v.abs()));
            if p_norm <= 1e-12 * x_norm {
                // optimal if every multiplier is non-negative; else drop the most negative
                let Some(j) = most_negative(lambda) else {
                    return Ok(iter);
                };
                let c = self.working.remove(j);
                self.in_working[c] = false;
                continue;
            }
            let (alpha, blocking) = longest_step(qp, x, p, &self.in_working);
            for (xi, pi) in x.iter_mut().zip(p) {
                *xi += alpha * pi;
            }
            if let Some(i) = blocking {
                if self.working.len() < n {
                    self.working.push(i);
                    self.in_working[i] = true;
                } else {
                    return Err(ActiveSetError::Singular);
                }
            }
        }
        Err(ActiveSetError::IterationCap)
    }

    /// The working set at the start: the rows active at `x` (at most n; independence is not
    /// checked here: a dependent set shows up as a singular KKT and is dropped).
    fn start_working_set(&mut self, qp: &DenseQp<'_>, x: &[f64], feas_tol: f64) {
        self.working.clear();
        self.in_working[..qp.m].iter_mut().for_each(|w| *w = false);
        for i in 0..qp.m {
            if self.working.len() < qp.n
                && (dot(row(qp, i), x) - qp.b[i]).abs() <= feas_tol
                && !self.dependent_box(qp, i)
            {
                self.working.push(i);
                self.in_working[i] = true;
            }
        }
    }

    /// The step and multipliers at `x`: KKT [[H, A_Wᵀ], [A_W, 0]] [p; λ] = [−∇f; 0], solved
    /// into `rhs`. False when the KKT matrix is singular.
    fn solve_kkt(&mut self, qp: &DenseQp<'_>, x: &[f64]) -> bool {
        let n = qp.n;
        let k = n + self.working.len();
        for r in 0..n {
            self.grad[r] = qp.g[r] + dot(&qp.h[r * n..(r + 1) * n], x);
        }
        let kkt = &mut self.kkt[..k * k];
        kkt.iter_mut().for_each(|v| *v = 0.0);
        for r in 0..n {
            kkt[r * k..r * k + n].copy_from_slice(&qp.h[r * n..(r + 1) * n]);
            self.rhs[r] = -self.grad[r];
        }
        for (j, &c) in self.working.iter().enumerate() {
            for r in 0..n {
                let v = qp.a[c * n + r];
                kkt[r * k + n + j] = v;
                kkt[(n + j) * k + r] = v;
            }
            self.rhs[n + j] = 0.0;
        }
        lu_solve(kkt, &mut self.rhs[..k], &mut self.perm[..k], k)
    }

    /// Whether row `i` is the opposite side of a box row already in the working set (both
    /// sides of one bound cannot be active unless the box is empty).
    fn dependent_box(&self, qp: &DenseQp<'_>, i: usize) -> bool {
        let n = qp.n;
        self.working
            .iter()
            .any(|&c| (0..n).all(|r| (qp.a[c * n + r] + qp.a[i * n + r]).abs() <= 1e-15))
    }
}

/// Row `i` of A.
fn row<'a>(qp: &DenseQp<'a>, i: usize) -> &'a [f64] {
    &qp.a[i * qp.n..(i + 1) * qp.n]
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

/// The longest feasible step along `p` (at most 1) and the row that blocks it.
fn longest_step(
    qp: &DenseQp<'_>,
    x: &[f64],
    p: &[f64],
    in_working: &[bool],
) -> (f64, Option<usize>) {
    let mut alpha = 1.0;
    let mut blocking = None;
    for i in 0..qp.m {
        if in_working[i] {
            continue;
        }
        let ap = dot(row(qp, i), p);
        if ap > 1e-14 {
            let slack = (qp.b[i] - dot(row(qp, i), x)).max(0.0);
            let t = slack / ap;
            if t < alpha {
                alpha = t;
                blocking = Some(i);
            }
        }
    }
    (alpha, blocking)
}

/// Solve the k×k row-major system in place by LU with partial pivoting; `rhs` becomes the
/// solution. `false` when the matrix is singular.
fn lu_solve(a: &mut [f64], rhs: &mut [f64], perm: &mut [usize], k: usize) -> bool {
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    let scale = a
        .iter()
        .fold(0.0_f64, |s, v| s.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for col in 0..k {
        let (mut piv, mut best) = (col, a[col * k + col].abs());
        for r in col + 1..k {
            let v = a[r * k + col].abs();
            if v > best {
                (piv, best) = (r, v);
            }
        }
        if best <= 1e-13 * scale {
            return false;
        }
        if piv != col {
            for c in 0..k {
                a.swap(col * k + c, piv * k + c);
            }
            rhs.swap(col, piv);
            perm.swap(col, piv);
        }
        let d = a[col * k + col];
        for r in col + 1..k {
            let f = a[r * k + col] / d;
            if f != 0.0 {
                for c in col..k {
                    a[r * k + c] -= f * a[col * k + c];
                }
                rhs[r] -= f * rhs[col];
            }
        }
    }
    for col in (0..k).rev() {
        let mut s = rhs[col];
        for c in col + 1..k {
            s -= a[col * k + c] * rhs[c];
        }
        rhs[col] = s / a[col * k + col];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_constrained_quadratic() {
        // min (x−2)² + (y+3)² s.t. |x| ≤ 1, |y| ≤ 1  →  (1, −1)
        let h = [2.0, 0.0, 0.0, 2.0];
        let g = [-4.0, 6.0];
        let a = [1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, -1.0];
        let b = [1.0; 4];
        let qp = DenseQp {
            n: 2,
            m: 4,
            h: &h,
            g: &g,
            a: &a,
            b: &b,
        };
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
    }
}
