//! Continuous LQR of eq. 22-29 on the 2-DOF model, without LAPACK.
//!
//! P solves the algebraic Riccati equation (eq. 29) AᵀP + PA + Q − P S P = 0, S = B R⁻¹ Bᵀ,
//! by the matrix-sign function of the Hamiltonian H = [[A, −S], [−Q, −Aᵀ]] with determinant
//! scaling (Z ← ½(Z/c + c Z⁻¹), c = |det Z|^{1/2n}); P from [W₁₂; W₂₂ + I] P = −[W₁₁ + I; W₂₁]
//! in least squares; then Newton–Kleinman steps (a Lyapunov solve each) polish P to machine
//! precision.
//!
//! The control law (eq. 26-28, with the reference X_d and the steering disturbance W = δ_f
//! kept apart so the reference can be limited, eq. 24):
//!   M_z = −K ξ + G_ref X_d + G_δ δ_f,  K = R⁻¹BᵀP,
//!   G_ref = R⁻¹Bᵀ(P S − Aᵀ)⁻¹ Q,  G_δ = −R⁻¹Bᵀ(P S − Aᵀ)⁻¹ P E,
//! so that K_FB = −K and K_FF = G_ref A_d + G_δ of eq. 28 (A_d of eq. 25).

use nalgebra::{Matrix2, Matrix4, RowVector2, Vector2, Vector4};

/// Why the Riccati equation could not be solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CareError {
    #[error("input matrices are not finite or R is not positive")]
    BadInput,
    #[error("the Hamiltonian became singular (no stabilising solution)")]
    Singular,
    #[error("the sign iteration did not converge")]
    NoConvergence,
}

/// Solve eq. 29 for the stabilising P.
pub fn care(
    a: &Matrix2<f64>,
    b: &Vector2<f64>,
    q: &Matrix2<f64>,
    r: f64,
) -> Result<Matrix2<f64>, CareError> {
    let finite = a
        .iter()
        .chain(b.iter())
        .chain(q.iter())
        .all(|v| v.is_finite());
    if !finite || !r.is_finite() || r <= 0.0 {
        return Err(CareError::BadInput);
    }
    let s = b * b.transpose() / r;
    let mut z = Matrix4::<f64>::zeros();
    z.fixed_view_mut::<2, 2>(0, 0).copy_from(a);
    z.fixed_view_mut::<2, 2>(0, 2).copy_from(&(-s));
    z.fixed_view_mut::<2, 2>(2, 0).copy_from(&(-q));
    z.fixed_view_mut::<2, 2>(2, 2).copy_from(&(-a.transpose()));
    let mut converged = false;
    for _ in 0..100 {
        let inv = z.try_inverse().ok_or(CareError::Singular)?;
        let c = z.determinant().abs().powf(1.0 / 4.0);
        if !c.is_finite() || c <= 0.0 {
            return Err(CareError::Singular);
        }
        let next = (z / c + inv * c) * 0.5;
        let change = (next - z).abs().max();
        z = next;
        if change <= 1e-13 * z.abs().max().max(1.0) {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(CareError::NoConvergence);
    }
    // [W12; W22 + I] P = −[W11 + I; W21]
    let mut m = nalgebra::Matrix4x2::<f64>::zeros();
    let mut n = nalgebra::Matrix4x2::<f64>::zeros();
    m.fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&z.fixed_view::<2, 2>(0, 2));
    m.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&(z.fixed_view::<2, 2>(2, 2) + Matrix2::identity()));
    n.fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&(z.fixed_view::<2, 2>(0, 0) + Matrix2::identity()));
    n.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&z.fixed_view::<2, 2>(2, 0));
    let mtm = m.transpose() * m;
    let mut p = mtm.try_inverse().ok_or(CareError::Singular)? * (m.transpose() * (-n));
    p = (p + p.transpose()) * 0.5;
    for _ in 0..3 {
        p = newton_kleinman_step(a, b, q, r, &p).ok_or(CareError::Singular)?;
    }
    if p.iter().all(|v| v.is_finite()) {
        Ok(p)
    } else {
        Err(CareError::NoConvergence)
    }
}

/// One Newton–Kleinman step: with K = R⁻¹BᵀP and A_c = A − BK, solve
/// A_cᵀ X + X A_c + Q + Kᵀ R K = 0 for X.
fn newton_kleinman_step(
    a: &Matrix2<f64>,
    b: &Vector2<f64>,
    q: &Matrix2<f64>,
    r: f64,
    p: &Matrix2<f64>,
) -> Option<Matrix2<f64>> {
    let k: RowVector2<f64> = b.transpose() * p / r;
    let ac = a - b * k;
    let rhs = -(q + k.transpose() * k * r);
    lyapunov(&ac, &rhs)
}

/// Solve A_cᵀ X + X A_c = C (2×2) through the Kronecker form (column-major vec).
pub fn lyapunov(ac: &Matrix2<f64>, c: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let at = ac.transpose();
    let i2 = Matrix2::<f64>::identity();
    let big = i2.kronecker(&at) + ac.transpose().kronecker(&i2);
    let sol = big
        .lu()
        .solve(&Vector4::new(c[(0, 0)], c[(1, 0)], c[(0, 1)], c[(1, 1)]))?;
    let x = Matrix2::new(sol[0], sol[2], sol[1], sol[3]);
    Some((x + x.transpose()) * 0.5)
}

/// The gains of the control law above.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LqrGains {
    /// K = R⁻¹BᵀP (M_z = −K ξ), per [β, φ̇].
    pub k: [f64; 2],
    /// G_ref, per [β_ref, φ̇_ref].
    pub g_ref: [f64; 2],
    /// G_δ, per rad of δ_f.
    pub g_delta: f64,
}

impl LqrGains {
    /// The gains for the model ξ̇ = A ξ + B M_z + E δ with weights Q, R.
    pub fn design(
        a: &Matrix2<f64>,
        b: &Vector2<f64>,
        e: &Vector2<f64>,
        q: &Matrix2<f64>,
        r: f64,
    ) -> Result<(Self, Matrix2<f64>), CareError> {
        let p = care(a, b, q, r)?;
        let s = b * b.transpose() / r;
        let m = (p * s - a.transpose())
            .try_inverse()
            .ok_or(CareError::Singular)?;
        let row: RowVector2<f64> = b.transpose() * m / r;
        let k: RowVector2<f64> = b.transpose() * p / r;
        let g_ref = row * q;
        let g_delta = -(row * p * e)[0];
        Ok((
            Self {
                k: [k[0], k[1]],
                g_ref: [g_ref[0], g_ref[1]],
                g_delta,
            },
            p,
        ))
    }

    /// M_z for state ξ = [β, φ̇], reference X_d = [β_ref, φ̇_ref] and steering δ_f.
    pub fn moment(&self, xi: [f64; 2], x_ref: [f64; 2], delta: f64) -> f64 {
        -(self.k[0] * xi[0] + self.k[1] * xi[1])
            + self.g_ref[0] * x_ref[0]
            + self.g_ref[1] * x_ref[1]
            + self.g_delta * delta
    }

    /// K_FF of eq. 28 for A_d = [0, φ̇_d/δ_f] (eq. 25), given the yaw-rate gain φ̇_d/δ_f.
    pub fn k_ff(&self, yaw_rate_gain: f64) -> f64 {
        self.g_ref[1] * yaw_rate_gain + self.g_delta
    }

    /// Linear interpolation between two gain sets.
    pub fn lerp(&self, other: &Self, w: f64) -> Self {
        let l = |a: f64, b: f64| a + w * (b - a);
        Self {
            k: [l(self.k[0], other.k[0]), l(self.k[1], other.k[1])],
            g_ref: [
                l(self.g_ref[0], other.g_ref[0]),
                l(self.g_ref[1], other.g_ref[1]),
            ],
            g_delta: l(self.g_delta, other.g_delta),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddev_vehicle::VehicleParams;
    use ddev_vehicle::two_dof::TwoDof;

    fn golden() -> serde_json::Value {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/lqr_golden.json"
        ))
        .unwrap();
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn p_and_k_match_scipy_to_1e_9() {
        let g = golden();
        let params = VehicleParams::paper().unwrap();
        for case in g["cases"].as_array().unwrap() {
            let vx = case["vx"].as_f64().unwrap();
            let m = TwoDof::linear(&params, vx);
            let qd = &case["Q_diag"];
            let q = Matrix2::new(qd[0].as_f64().unwrap(), 0.0, 0.0, qd[1].as_f64().unwrap());
            let r = case["R"].as_f64().unwrap();
            let (gains, p) = LqrGains::design(&m.a, &m.b, &m.e, &q, r).unwrap();
            for i in 0..2 {
                for j in 0..2 {
                    let want = case["P_care"][i][j].as_f64().unwrap();
                    assert!(
                        (p[(i, j)] - want).abs() <= 1e-9 * want.abs(),
                        "P[{i}{j}] {} vs {want}",
                        p[(i, j)]
                    );
                }
                let want = case["K_scipy"][0][i].as_f64().unwrap();
                assert!(
                    (gains.k[i] - want).abs() <= 1e-9 * want.abs(),
                    "K[{i}] {} vs {want}",
                    gains.k[i]
                );
            }
            // the Riccati residual is tiny and the closed loop matches the reference eigenvalues
            let s = m.b * m.b.transpose() / r;
            let res = m.a.transpose() * p + p * m.a + q - p * s * p;
            assert!(res.abs().max() < 1e-9);
            let ac = m.a - m.b * RowVector2::new(gains.k[0], gains.k[1]);
            let tr = ac.trace();
            assert!(
                (tr / 2.0 + 7.020902491957301).abs() < 1e-6,
                "real part of the eigenvalues"
            );
        }
    }

    #[test]
    fn the_tracking_law_reaches_the_reference_in_steady_state() {
        // with an ideal plant ξ̇ = Aξ + B M_z + E δ, the closed loop settles where ξ̇ = 0;
        // the infinite-horizon tracking law drives φ̇ close to a reachable φ̇_ref
        let params = VehicleParams::paper().unwrap();
        let m = TwoDof::linear(&params, 20.0);
        let q = Matrix2::new(1.0e3, 0.0, 0.0, 1.0e4);
        let (g, _) = LqrGains::design(&m.a, &m.b, &m.e, &q, 1e-6).unwrap();
        let delta = 0.02;
        let r_ref = 0.8 * 7.2 * delta;
        let k = RowVector2::new(g.k[0], g.k[1]);
        let ac = m.a - m.b * k;
        let forcing = m.b * (g.g_ref[1] * r_ref + g.g_delta * delta) + m.e * delta;
        let xi = -(ac.try_inverse().unwrap() * forcing);
        assert!(
            (xi[1] - r_ref).abs() < 0.05 * r_ref,
            "yaw rate {} vs ref {r_ref}",
            xi[1]
        );
        assert!(xi[0].abs() < 0.02, "sideslip stays small");
    }

    #[test]
    fn bad_weights_are_errors() {
        let a = Matrix2::new(-7.7, -1.0, 1.4, -6.3);
        let b = Vector2::new(0.0, 2.4e-4);
        assert_eq!(
            care(&a, &b, &Matrix2::identity(), 0.0),
            Err(CareError::BadInput)
        );
        assert_eq!(
            care(&a, &b, &Matrix2::identity(), f64::NAN),
            Err(CareError::BadInput)
        );
        let mut qn = Matrix2::identity();
        qn[(0, 0)] = f64::INFINITY;
        assert_eq!(care(&a, &b, &qn, 1.0), Err(CareError::BadInput));
    }

    #[test]
    fn lyapunov_solution_satisfies_its_equation() {
        let ac = Matrix2::new(-2.0, 1.0, -0.5, -3.0);
        let c = Matrix2::new(-1.0, 0.2, 0.2, -4.0);
        let x = lyapunov(&ac, &c).unwrap();
        assert!((ac.transpose() * x + x * ac - c).abs().max() < 1e-12);
    }
}
