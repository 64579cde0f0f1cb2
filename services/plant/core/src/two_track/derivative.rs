//! ẋ of the two-track model: per wheel the slip, the brush tire's forces on the friction
//! ellipse, the wheel spin and the motor lag; on the body the forces, the yaw moment, drag
//! and rolling resistance, and the steering actuator.

use ddev_vehicle::tire::{four, friction_ellipse, inside_friction_ellipse};

use super::model::{Model, SLIP_ANGLE_SPEED_FLOOR, StepFrame};
use super::{PlantVector, ix};

/// Forces and kinematics of one evaluation, kept for outputs.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Eval {
    pub(super) ax: f64,
    pub(super) ay: f64,
    pub(super) fz: [f64; 4],
    pub(super) slip: [f64; 4],
    pub(super) tan_alpha: [f64; 4],
    pub(super) fx: [f64; 4],
    pub(super) fy: [f64; 4],
}

/// a + b + c + d as two pairs (a shorter chain of additions than one by one).
#[inline(always)]
fn sum4(v: [f64; 4]) -> f64 {
    (v[0] + v[1]) + (v[2] + v[3])
}

impl Model {
    /// ẋ at `x` in the step's frame `f` (which holds the commands), but for the travel
    /// (X, Y, distance), which [`TwoTrack::step`](super::TwoTrack::step) adds: nothing here
    /// depends on it; (sin δ, cos δ) of `x`'s δ are passed in (they are known before the
    /// stage, off its chain of dependent operations).
    #[inline(always)]
    pub(super) fn derivative(
        &self,
        x: &PlantVector,
        f: &StepFrame,
        (sd, cd): (f64, f64),
    ) -> (PlantVector, Eval) {
        let (vx, vy, r) = (x[ix::VX], x[ix::VY], x[ix::R]);
        // The four wheels side by side, lane by lane (the compiler pairs the lanes).
        // Wheel-centre velocity in the body frame, then in the wheel frame (the front
        // wheels turned by δ, the rear ones straight):
        let vxi = four(|i| vx - r * self.wy[i]);
        let vyi = four(|i| vy + r * self.wx[i]);
        let to_wheel = |i: usize| {
            if i < 2 {
                (vxi[i] * cd + vyi[i] * sd, -vxi[i] * sd + vyi[i] * cd)
            } else {
                (vxi[i], vyi[i])
            }
        };
        let v_long = four(|i| to_wheel(i).0);
        let v_lat = four(|i| to_wheel(i).1);
        let v_abs = four(|i| v_long[i].abs());
        let inv = four(|i| 1.0 / v_abs[i].max(SLIP_ANGLE_SPEED_FLOOR));
        // above the slip floor both ratios share the denominator
        let slip = four(|i| {
            let inv_slip = if v_abs[i] >= self.slip_floor {
                inv[i]
            } else {
                self.inv_slip_floor
            };
            (x[ix::OMEGA + i] * self.r_w - v_long[i]) * inv_slip
        });
        let tan_alpha = four(|i| v_lat[i] * inv[i]);
        let fx0 = four(|i| self.cx * slip[i]);
        let fy0 = f.tires.force_tan(&tan_alpha);
        let f_max = f.tires.f_max();
        // off the friction ellipse is rare: scale only then
        let (fx, fy) = if (0..4).all(|i| inside_friction_ellipse(fx0[i], fy0[i], f_max[i])) {
            (fx0, fy0)
        } else {
            let scaled = four(|i| friction_ellipse(fx0[i], fy0[i], f_max[i]));
            (four(|i| scaled[i].0), four(|i| scaled[i].1))
        };
        let to_body = |i: usize| {
            if i < 2 {
                (fx[i] * cd - fy[i] * sd, fx[i] * sd + fy[i] * cd)
            } else {
                (fx[i], fy[i])
            }
        };
        let fxb = four(|i| to_body(i).0);
        let fyb = four(|i| to_body(i).1);
        let moment = four(|i| self.wx[i] * fyb[i] - self.wy[i] * fxb[i]);
        let (fx_body, fy_body, mz) = (sum4(fxb), sum4(fyb), sum4(moment));
        let mut dx = PlantVector::zeros();
        for i in 0..4 {
            let torque = x[ix::TORQUE + i];
            dx[ix::OMEGA + i] = (torque - fx[i] * self.r_w) * self.inv_j_w;
            dx[ix::TORQUE + i] = (f.torque_cmd[i] - torque) * self.inv_tau_m;
        }
        let mut ev = Eval {
            ax: 0.0,
            ay: 0.0,
            fz: f.fz,
            slip,
            tan_alpha,
            fx,
            fy,
        };
        let resist = self.drag * vx * vx.abs() + f.rolling_n * (vx * 2.0).clamp(-1.0, 1.0);
        ev.ax = (fx_body - resist) * self.inv_m;
        ev.ay = fy_body * self.inv_m;
        dx[ix::YAW] = r;
        dx[ix::VX] = ev.ax + vy * r;
        dx[ix::VY] = ev.ay - vx * r;
        dx[ix::R] = mz * self.inv_iz;
        dx[ix::DELTA] = self.steer_rate(f, x[ix::DELTA]);
        dx[ix::TIME] = 1.0;
        (dx, ev)
    }
}
