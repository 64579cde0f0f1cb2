//! The 2-DOF (β, φ̇) model of eq. 20-21 that the LQR DYC is designed on:
//! ξ̇ = A ξ + B M_z + E δ_f with ξ = [β, φ̇] (the paper calls E "C").

use nalgebra::{Complex, Matrix2, Vector2};

use crate::params::VehicleParams;

/// A, B, E of eq. 21 at one longitudinal speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoDof {
    pub a: Matrix2<f64>,
    pub b: Vector2<f64>,
    pub e: Vector2<f64>,
}

impl TwoDof {
    /// Eq. 21 at `vx` (> 0) with per-tire cornering stiffnesses `cf`, `cr` (paper's sign).
    pub fn new(p: &VehicleParams, vx: f64, cf: f64, cr: f64) -> Self {
        let (m, iz) = (p.chassis.mass_kg, p.chassis.yaw_inertia_kg_m2);
        let (a, b) = (p.chassis.cg_to_front_axle_m, p.chassis.cg_to_rear_axle_m);
        Self {
            a: Matrix2::new(
                2.0 * (cf + cr) / (m * vx),
                2.0 * (a * cf - b * cr) / (m * vx * vx) - 1.0,
                2.0 * (a * cf - b * cr) / iz,
                2.0 * (a * a * cf + b * b * cr) / (iz * vx),
            ),
            b: Vector2::new(0.0, 1.0 / iz),
            e: Vector2::new(-2.0 * cf / (m * vx), -2.0 * a * cf / iz),
        }
    }

    /// Eq. 21 with Table 1's linear cornering stiffness.
    pub fn linear(p: &VehicleParams, vx: f64) -> Self {
        Self::new(
            p,
            vx,
            p.tire.cornering_stiffness_front_n_per_rad,
            p.tire.cornering_stiffness_rear_n_per_rad,
        )
    }

    /// Steady state [β, φ̇] per radian of δ_f with M_z = 0: −A⁻¹E. `None` if A is singular.
    pub fn steady_state_per_delta(&self) -> Option<Vector2<f64>> {
        self.a.try_inverse().map(|ai| -(ai * self.e))
    }

    /// Frequency response (jωI − A)⁻¹ E of [β, φ̇] to δ_f at `omega_radps`.
    pub fn steer_frequency_response(&self, omega_radps: f64) -> [Complex<f64>; 2] {
        let jw = Complex::new(0.0, omega_radps);
        let (a11, a12, a21, a22) = (
            Complex::from(self.a[(0, 0)]),
            Complex::from(self.a[(0, 1)]),
            Complex::from(self.a[(1, 0)]),
            Complex::from(self.a[(1, 1)]),
        );
        let (e1, e2) = (Complex::from(self.e[0]), Complex::from(self.e[1]));
        // M = jωI − A, M⁻¹ = adj(M)/det(M)
        let (m11, m12, m21, m22) = (jw - a11, -a12, -a21, jw - a22);
        let det = m11 * m22 - m12 * m21;
        [(m22 * e1 - m12 * e2) / det, (-m21 * e1 + m11 * e2) / det]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrices_match_the_lqr_golden_file() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/lqr_golden.json"
        ))
        .unwrap();
        let g: serde_json::Value = serde_json::from_str(&text).unwrap();
        let p = VehicleParams::paper().unwrap();
        for case in g["cases"].as_array().unwrap() {
            let vx = case["vx"].as_f64().unwrap();
            let m = TwoDof::linear(&p, vx);
            let at = |k: &str, i: usize, j: usize| case[k][i][j].as_f64().unwrap();
            for i in 0..2 {
                for j in 0..2 {
                    assert!((m.a[(i, j)] - at("A", i, j)).abs() < 1e-12, "A[{i}{j}]");
                }
                assert!((m.b[i] - at("B", i, 0)).abs() < 1e-15, "B[{i}]");
                assert!((m.e[i] - at("E_steer", i, 0)).abs() < 1e-12, "E[{i}]");
            }
            let ss = m.steady_state_per_delta().unwrap();
            let beta = case["steady_state_beta_per_rad_delta"].as_f64().unwrap();
            let r = case["steady_state_r_per_rad_delta"].as_f64().unwrap();
            assert!((ss[0] - beta).abs() < 1e-10 && (ss[1] - r).abs() < 1e-10);
            // and the textbook formula v/(L(1 + K v²))
            let k = p.stability_factor();
            assert!((r - vx / (p.wheelbase_m() * (1.0 + k * vx * vx))).abs() < 1e-9);
        }
    }

    #[test]
    fn frequency_response_tends_to_the_steady_state() {
        let p = VehicleParams::paper().unwrap();
        let m = TwoDof::linear(&p, 20.0);
        let ss = m.steady_state_per_delta().unwrap();
        let h = m.steer_frequency_response(1e-6);
        assert!((h[1].re - ss[1]).abs() < 1e-6 && h[1].im.abs() < 1e-5);
        // yaw rate lags the steering at 1 Hz
        assert!(m.steer_frequency_response(2.0 * std::f64::consts::PI)[1].arg() < 0.0);
    }
}
