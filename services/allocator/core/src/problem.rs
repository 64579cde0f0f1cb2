//! The allocation problem of eq. 30-33 in the consistent form.
//!
//! Variables: hub-motor torques u = [T_FL, T_FR, T_RL, T_RR] (N m). Eq. 32 as printed bounds
//! the torque by μ·F_z (a force); we use |T_ij| ≤ min(μ F_z,ij r, T_max), the torque at which
//! the tire's longitudinal force reaches its friction limit. Eq. 30's cost Σ F_x²/(μ F_z)²
//! with F_x = T/r is, up to the constant r², Σ (T_ij / (μ F_z,ij r))².
//!
//! Exact problem (demand reachable):
//!   min Σ w_i u_i²   s.t.  B u = [F_x, M_z],  |u_i| ≤ ū_i,
//!   w_i = 1/(μ_i F_z,i r)²,  B = (1/r)·[[1, 1, 1, 1], [−d/2, d/2, −d/2, d/2]].
//!
//! Soft problem (demand out of reach; never infeasible):
//!   min Σ w_i u_i² + ρ_M ((b_M·u − M_z)/M_ref)² + ρ_F ((b_F·u − F_x)/F_ref)²  s.t. |u_i| ≤ ū_i,
//! with ρ_M ≫ ρ_F so the yaw moment is met first: stability before speed.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive};

/// Weights of the soft problem (`[soft]` of `configs/controllers/allocator.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoftWeights {
    /// ρ_M: weight of the normalised yaw-moment error.
    pub mz_weight: f64,
    /// ρ_F: weight of the normalised drive-force error.
    pub fx_weight: f64,
    /// M_ref: yaw-moment error that costs ρ_M, N m.
    pub mz_ref_nm: f64,
    /// F_ref: force error that costs ρ_F, N.
    pub fx_ref_n: f64,
}

impl Default for SoftWeights {
    fn default() -> Self {
        Self {
            mz_weight: 1.0e4,
            fx_weight: 10.0,
            mz_ref_nm: 1000.0,
            fx_ref_n: 1000.0,
        }
    }
}

impl Validate for SoftWeights {
    fn validate(&self) -> Result<(), FieldError> {
        check_positive("mz_weight", self.mz_weight, 1e12)?;
        check_positive("fx_weight", self.fx_weight, 1e12)?;
        check_positive("mz_ref_nm", self.mz_ref_nm, 1e6)?;
        check_positive("fx_ref_n", self.fx_ref_n, 1e6)
    }
}

/// One instance: demand, weights, bounds and geometry rows of B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qp {
    /// Demand [F_x (N), M_z (N m)].
    pub demand: [f64; 2],
    /// w_i = 1/(μ_i F_z,i r)².
    pub w: [f64; 4],
    /// ū_i ≥ 0 (0 for an unavailable wheel).
    pub ub: [f64; 4],
    /// Rows of B: b_F (force per torque) and b_M (yaw moment per torque).
    pub b: [[f64; 4]; 2],
}

impl Qp {
    /// B u.
    pub fn apply(&self, u: &[f64; 4]) -> [f64; 2] {
        let dot = |row: &[f64; 4]| row.iter().zip(u).map(|(a, b)| a * b).sum::<f64>();
        [dot(&self.b[0]), dot(&self.b[1])]
    }

    /// Σ w_i u_i² (eq. 30 up to r²).
    pub fn cost(&self, u: &[f64; 4]) -> f64 {
        self.w.iter().zip(u).map(|(w, x)| w * x * x).sum()
    }

    /// The soft objective at u (without constant terms dropped).
    pub fn soft_cost(&self, u: &[f64; 4], s: &SoftWeights) -> f64 {
        let [fx, mz] = self.apply(u);
        self.cost(u)
            + s.mz_weight * ((mz - self.demand[1]) / s.mz_ref_nm).powi(2)
            + s.fx_weight * ((fx - self.demand[0]) / s.fx_ref_n).powi(2)
    }

    /// Hessian H and gradient g at 0 of the soft objective (½uᵀHu + gᵀu + const).
    pub fn soft_quadratic(&self, s: &SoftWeights) -> ([[f64; 4]; 4], [f64; 4]) {
        let km = s.mz_weight / (s.mz_ref_nm * s.mz_ref_nm);
        let kf = s.fx_weight / (s.fx_ref_n * s.fx_ref_n);
        let (bf, bm) = (self.b[0], self.b[1]);
        let mut h = [[0.0; 4]; 4];
        let mut g = [0.0; 4];
        for i in 0..4 {
            for j in 0..4 {
                h[i][j] = 2.0 * (km * bm[i] * bm[j] + kf * bf[i] * bf[j]);
            }
            h[i][i] += 2.0 * self.w[i];
            g[i] = -2.0 * (km * self.demand[1] * bm[i] + kf * self.demand[0] * bf[i]);
        }
        (h, g)
    }
}
