//! Discrete LQR for a small continuous model ẋ = A x + B u sampled with a zero-order hold:
//! the steering-failure fallback's design ([`crate::fallback`]).
//!
//! - the hold: [Φ Γ; 0 1] = exp([A B; 0 0] T), by scaling and squaring of a Taylor series;
//! - the Riccati equation P = ΦᵀPΦ − ΦᵀPΓ(R + ΓᵀPΓ)⁻¹ΓᵀPΦ + Q by the structure-preserving
//!   doubling algorithm (quadratic convergence, no eigenvectors): with A₀ = Φ, G₀ = Γ R⁻¹ Γᵀ,
//!   H₀ = Q, W = (I + G H)⁻¹,
//!   A ← A W A, G ← G + A W G Aᵀ, H ← H + Aᵀ H W A, and H → P;
//! - K = (R + ΓᵀPΓ)⁻¹ ΓᵀPΦ, u = −K x.

use nalgebra::{DMatrix, DVector};

use crate::CareError;

/// Sample ẋ = A x + B u (A n × n, B n × 1) every `period_s` with the input held: (Φ, Γ).
/// Design-time code: it allocates.
pub fn zero_order_hold(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    period_s: f64,
) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut z = DMatrix::<f64>::zeros(n + 1, n + 1);
    z.view_mut((0, 0), (n, n)).copy_from(&(a * period_s));
    z.view_mut((0, n), (n, 1)).copy_from(&(b * period_s));
    let e = expm(&z);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, 1)).column(0).into_owned(),
    )
}

/// exp(Z): Z scaled below norm 0.5, an 18-term Taylor series, squared back.
fn expm(z: &DMatrix<f64>) -> DMatrix<f64> {
    let norm = z.abs().row_sum().max();
    let squarings = if norm > 0.5 {
        ((norm / 0.5).log2().ceil() as i32).clamp(0, 60)
    } else {
        0
    };
    let scaled = z / 2f64.powi(squarings);
    let mut term = DMatrix::<f64>::identity(z.nrows(), z.ncols());
    let mut sum = term.clone();
    for k in 1..=18 {
        term = &term * &scaled / f64::from(k);
        sum += &term;
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    sum
}

/// The stabilising solution P of the discrete Riccati equation and the gain K (u = −K x).
pub fn dlqr(
    phi: &DMatrix<f64>,
    gamma: &DVector<f64>,
    q: &DMatrix<f64>,
    r: f64,
) -> Result<(DMatrix<f64>, DVector<f64>), CareError> {
    let finite = phi
        .iter()
        .chain(gamma.iter())
        .chain(q.iter())
        .all(|v| v.is_finite());
    if !finite || !r.is_finite() || r <= 0.0 {
        return Err(CareError::BadInput);
    }
    let eye = DMatrix::<f64>::identity(phi.nrows(), phi.ncols());
    let (mut a, mut g, mut h) = (phi.clone(), gamma * gamma.transpose() / r, q.clone());
    let mut converged = false;
    for _ in 0..60 {
        let w = (&eye + &g * &h).try_inverse().ok_or(CareError::Singular)?;
        let wa = &w * &a;
        let h_next = &h + a.transpose() * &h * &wa;
        g += &a * &w * &g * a.transpose();
        a = &a * &wa;
        let change = (&h_next - &h).abs().max();
        h = h_next;
        if change <= 1e-12 * h.abs().max().max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged || !h.iter().all(|v| v.is_finite()) {
        return Err(CareError::NoConvergence);
    }
    let p = (&h + h.transpose()) * 0.5;
    let denom = r + (gamma.transpose() * &p * gamma)[(0, 0)];
    let k = (gamma.transpose() * &p * phi).transpose() / denom;
    Ok((p, k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{dmatrix, dvector};

    /// A double integrator sampled at T has Φ = [1 T; 0 1], Γ = [T²/2; T] (closed form).
    #[test]
    fn the_hold_of_a_double_integrator_is_its_closed_form() {
        let a = dmatrix![0.0, 1.0; 0.0, 0.0];
        let b = dvector![0.0, 1.0];
        let t = 0.37;
        let (phi, gamma) = zero_order_hold(&a, &b, t);
        assert!((phi - dmatrix![1.0, t; 0.0, 1.0]).abs().max() < 1e-14);
        assert!((gamma - dvector![t * t / 2.0, t]).abs().max() < 1e-14);
    }

    /// exp of a large stable scalar mode (scaling and squaring) against `f64::exp`.
    #[test]
    fn the_hold_of_a_fast_scalar_mode_matches_exp() {
        let a = dmatrix![-300.0];
        let b = dvector![2.0];
        let (phi, gamma) = zero_order_hold(&a, &b, 0.01);
        let e = (-3.0f64).exp();
        assert!((phi[(0, 0)] - e).abs() < 1e-14);
        assert!((gamma[0] - 2.0 * (1.0 - e) / 300.0).abs() < 1e-15);
    }

    /// The solution satisfies the Riccati equation, and the closed loop Φ − ΓK is stable.
    #[test]
    fn the_riccati_residual_is_small_and_the_loop_stable() {
        let a = dmatrix![0.0, 1.0; 2.0, -0.5]; // an unstable mode
        let b = dvector![0.0, 1.0];
        let (phi, gamma) = zero_order_hold(&a, &b, 0.05);
        let q = dmatrix![10.0, 0.0; 0.0, 1.0];
        let r = 0.1;
        let (p, k) = dlqr(&phi, &gamma, &q, r).unwrap();
        let s = r + (gamma.transpose() * &p * &gamma)[(0, 0)];
        let pg = phi.transpose() * &p * &gamma;
        let residual = phi.transpose() * &p * &phi - &pg * pg.transpose() / s + &q - &p;
        assert!(residual.abs().max() < 1e-9 * p.abs().max(), "{residual}");
        let closed = &phi - &gamma * k.transpose();
        let eig = closed.complex_eigenvalues();
        assert!(eig.iter().all(|l| l.norm() < 1.0), "{eig}");
    }

    #[test]
    fn bad_input_is_refused() {
        let phi = DMatrix::<f64>::identity(2, 2);
        let gamma = dvector![0.0, 1.0];
        assert_eq!(
            dlqr(&phi, &gamma, &phi, 0.0).unwrap_err(),
            CareError::BadInput
        );
    }
}
