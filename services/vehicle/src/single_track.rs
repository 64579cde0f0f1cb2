//! The 3-DOF single-track ("monorail") model of eq. 7, its analytic Jacobians (eq. 9-10) and
//! the discretisation and Δu-augmentation of eq. 11-13 used by the LTV MPC.
//!
//! State X = [v_y, v_x, φ, φ̇, Y, X, β] (eq. 8), input u = δ_f, output η = [φ + β, Y] (eq. 11).
//! Slip ratios s_f, s_r enter as parameters (held over the horizon).
//!
//! One correction to eq. 7 as printed: the body-x projection of the front lateral force is
//! −F_yf·sin δ ≈ −C_αf·α_f·δ, so the v̇_x row carries −C_αf·α_f·δ (the paper prints +).

use nalgebra::{SMatrix, SVector};

use crate::params::VehicleParams;

/// Number of states of eq. 8.
pub const NX: usize = 7;
/// Index of each state in [`State`].
pub mod idx {
    pub const VY: usize = 0;
    pub const VX: usize = 1;
    pub const YAW: usize = 2;
    pub const YAW_RATE: usize = 3;
    pub const Y: usize = 4;
    pub const X: usize = 5;
    pub const BETA: usize = 6;
}

pub type State = SVector<f64, NX>;
pub type StateMatrix = SMatrix<f64, NX, NX>;
pub type InputVector = SVector<f64, NX>;
/// Output matrix C of eq. 11: η = [φ + β, Y].
pub type OutputMatrix = SMatrix<f64, 2, NX>;
/// Augmented (eq. 12-13) sizes: n + m = 8.
pub type AugMatrix = SMatrix<f64, 8, 8>;
pub type AugInput = SVector<f64, 8>;
pub type AugOutput = SMatrix<f64, 2, 8>;

/// The single-track model with the cornering stiffness it is linearised with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingleTrack {
    pub m: f64,
    pub iz: f64,
    pub a: f64,
    pub b: f64,
    /// C_αf, C_αr per tire, paper's sign (negative); the model uses 2·C.
    pub cf: f64,
    pub cr: f64,
    /// C_lf, C_lr per tire (eq. 6).
    pub clf: f64,
    pub clr: f64,
}

/// Per-axle slip ratios s_f, s_r of eq. 6.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SlipRatios {
    pub front: f64,
    pub rear: f64,
}

impl SingleTrack {
    pub fn from_params(p: &VehicleParams) -> Self {
        Self {
            m: p.chassis.mass_kg,
            iz: p.chassis.yaw_inertia_kg_m2,
            a: p.chassis.cg_to_front_axle_m,
            b: p.chassis.cg_to_rear_axle_m,
            cf: p.tire.cornering_stiffness_front_n_per_rad,
            cr: p.tire.cornering_stiffness_rear_n_per_rad,
            clf: p.tire.longitudinal_stiffness_n,
            clr: p.tire.longitudinal_stiffness_n,
        }
    }

    /// The same model with corrected (e.g. brush-effective) cornering stiffnesses.
    pub fn with_cornering_stiffness(self, cf: f64, cr: f64) -> Self {
        Self { cf, cr, ..self }
    }

    /// Slip angles α_f, α_r of eq. 5.
    pub fn slip_angles(&self, x: &State, delta: f64) -> (f64, f64) {
        let (vy, vx, r) = (x[idx::VY], x[idx::VX], x[idx::YAW_RATE]);
        ((vy + self.a * r) / vx - delta, (vy - self.b * r) / vx)
    }

    /// f(X, u) of eq. 7-8.
    pub fn derivative(&self, x: &State, delta: f64, s: SlipRatios) -> State {
        let (vy, vx, yaw, r) = (x[idx::VY], x[idx::VX], x[idx::YAW], x[idx::YAW_RATE]);
        let (af, ar) = self.slip_angles(x, delta);
        let lateral = self.cf * af + self.cr * ar;
        let longitudinal = self.clf * s.front - self.cf * af * delta + self.clr * s.rear;
        let (sin, cos) = yaw.sin_cos();
        State::from([
            -vx * r + 2.0 / self.m * lateral,
            vy * r + 2.0 / self.m * longitudinal,
            r,
            2.0 / self.iz * (self.a * self.cf * af - self.b * self.cr * ar),
            vx * sin + vy * cos,
            vx * cos - vy * sin,
            2.0 / (self.m * vx) * lateral - r,
        ])
    }

    /// A(t) = ∂f/∂X and B(t) = ∂f/∂u at (X, u) (eq. 9-10), analytic.
    pub fn jacobians(&self, x: &State, delta: f64) -> (StateMatrix, InputVector) {
        use idx::*;
        let (vy, vx, yaw, r) = (x[VY], x[VX], x[YAW], x[YAW_RATE]);
        let (af, ar) = self.slip_angles(x, delta);
        let (m, iz, a, b, cf, cr) = (self.m, self.iz, self.a, self.b, self.cf, self.cr);
        // partial derivatives of the slip angles w.r.t. (vy, vx, r); ∂α_f/∂δ = −1
        let daf = [1.0 / vx, -(vy + a * r) / (vx * vx), a / vx];
        let dar = [1.0 / vx, -(vy - b * r) / (vx * vx), -b / vx];
        let cols = [VY, VX, YAW_RATE];
        let lateral = cf * af + cr * ar;

        let mut jac = StateMatrix::zeros();
        for k in 0..3 {
            let d_lat = cf * daf[k] + cr * dar[k];
            jac[(VY, cols[k])] = 2.0 / m * d_lat;
            jac[(VX, cols[k])] = 2.0 / m * (-cf * delta * daf[k]);
            jac[(YAW_RATE, cols[k])] = 2.0 / iz * (a * cf * daf[k] - b * cr * dar[k]);
            jac[(BETA, cols[k])] = 2.0 / (m * vx) * d_lat;
        }
        jac[(VY, VX)] += -r;
        jac[(VY, YAW_RATE)] += -vx;
        jac[(VX, VY)] += r;
        jac[(VX, YAW_RATE)] += vy;
        jac[(YAW, YAW_RATE)] = 1.0;
        let (sin, cos) = yaw.sin_cos();
        jac[(Y, VY)] = cos;
        jac[(Y, VX)] = sin;
        jac[(Y, YAW)] = vx * cos - vy * sin;
        jac[(X, VY)] = -sin;
        jac[(X, VX)] = cos;
        jac[(X, YAW)] = -vx * sin - vy * cos;
        jac[(BETA, VX)] += -2.0 / (m * vx * vx) * lateral;
        jac[(BETA, YAW_RATE)] += -1.0;

        let mut bu = InputVector::zeros();
        bu[VY] = -2.0 / m * cf;
        bu[VX] = 2.0 / m * (-cf * (af - delta));
        bu[YAW_RATE] = -2.0 / iz * a * cf;
        bu[BETA] = -2.0 / (m * vx) * cf;
        (jac, bu)
    }
}

/// Output matrix C(k) of eq. 11: η = [θ = φ + β, Y].
pub fn output_matrix() -> OutputMatrix {
    let mut c = OutputMatrix::zeros();
    c[(0, idx::YAW)] = 1.0;
    c[(0, idx::BETA)] = 1.0;
    c[(1, idx::Y)] = 1.0;
    c
}

/// Forward-Euler discretisation of eq. 11: A(k) = I + T·A(t), B(k) = T·B(t).
pub fn discretise(a: &StateMatrix, b: &InputVector, t: f64) -> (StateMatrix, InputVector) {
    (StateMatrix::identity() + a * t, b * t)
}

/// Δu augmentation of eq. 12-13: X̃ = [X; u(k−1)],
/// Ã = [A B; 0 I], B̃ = [B; I], C̃ = [C 0].
pub fn augment(ad: &StateMatrix, bd: &InputVector) -> (AugMatrix, AugInput, AugOutput) {
    let mut a = AugMatrix::zeros();
    a.fixed_view_mut::<NX, NX>(0, 0).copy_from(ad);
    a.fixed_view_mut::<NX, 1>(0, NX).copy_from(bd);
    a[(NX, NX)] = 1.0;
    let mut b = AugInput::zeros();
    b.fixed_rows_mut::<NX>(0).copy_from(bd);
    b[NX] = 1.0;
    let mut c = AugOutput::zeros();
    c.fixed_view_mut::<2, NX>(0, 0).copy_from(&output_matrix());
    (a, b, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> SingleTrack {
        SingleTrack::from_params(&VehicleParams::paper().unwrap())
    }

    fn point() -> (State, f64) {
        let x = State::from([0.4, 18.0, 0.15, 0.2, 1.3, 40.0, 0.02]);
        (x, 0.03)
    }

    #[test]
    fn jacobians_match_central_finite_differences() {
        let m = model();
        let (x, u) = point();
        let s = SlipRatios::default();
        let (a, b) = m.jacobians(&x, u);
        for j in 0..NX {
            let h = 1e-6 * x[j].abs().max(1.0);
            let mut xp = x;
            let mut xm = x;
            xp[j] += h;
            xm[j] -= h;
            let col = (m.derivative(&xp, u, s) - m.derivative(&xm, u, s)) / (2.0 * h);
            for i in 0..NX {
                let tol = 1e-6 * col[i].abs().max(1.0);
                assert!(
                    (a[(i, j)] - col[i]).abs() < tol,
                    "A[{i},{j}] {} vs {}",
                    a[(i, j)],
                    col[i]
                );
            }
        }
        let h = 1e-7;
        let col = (m.derivative(&x, u + h, s) - m.derivative(&x, u - h, s)) / (2.0 * h);
        for i in 0..NX {
            assert!(
                (b[i] - col[i]).abs() < 1e-5 * col[i].abs().max(1.0),
                "B[{i}]"
            );
        }
    }

    #[test]
    fn straight_running_is_an_equilibrium() {
        let x = State::from([0.0, 20.0, 0.0, 0.0, 1.0, 5.0, 0.0]);
        let dx = model().derivative(&x, 0.0, SlipRatios::default());
        assert_eq!(dx[idx::VY], 0.0);
        assert_eq!(dx[idx::YAW_RATE], 0.0);
        assert_eq!(dx[idx::X], 20.0);
    }

    #[test]
    fn augmentation_has_the_block_structure_of_eq_13() {
        let m = model();
        let (x, u) = point();
        let (a, b) = m.jacobians(&x, u);
        let (ad, bd) = discretise(&a, &b, 0.02);
        assert_eq!(ad, StateMatrix::identity() + a * 0.02);
        let (at, bt, ct) = augment(&ad, &bd);
        for i in 0..NX {
            for j in 0..NX {
                assert_eq!(at[(i, j)], ad[(i, j)]);
            }
            assert_eq!(at[(i, NX)], bd[i]);
            assert_eq!(at[(NX, i)], 0.0);
            assert_eq!(bt[i], bd[i]);
        }
        assert_eq!(at[(NX, NX)], 1.0);
        assert_eq!(bt[NX], 1.0);
        // C̃ X̃ = [φ + β, Y]
        let mut xt = AugInput::zeros();
        xt.fixed_rows_mut::<NX>(0).copy_from(&x);
        xt[NX] = 0.5;
        let eta = ct * xt;
        assert!((eta[0] - (x[idx::YAW] + x[idx::BETA])).abs() < 1e-15);
        assert_eq!(eta[1], x[idx::Y]);
    }
}
