//! One cycle's QP, built into the workspace in the four steps of the module doc: the state
//! in the QP frame, the linearisation (eq. 6-13), the condensed prediction and its reference
//! (eq. 14), the cost (eq. 15-17) and the soft stability rows (eq. 18). A skeleton over named
//! steps, as Clarabel's solver loop is.

use ddev_vehicle::path::wrap_angle;
use ddev_vehicle::single_track::{SlipRatios, State as ModelState, augment, discretise, idx};
use ddev_vehicle::tire::effective_cornering_stiffness;
use ddev_vehicle::{GRAVITY_MPS2, Projection, State};

use crate::{Ampc, Aug, Frame, MpcParams};

/// The QP's frame: origin and rotation (the path tangent at the nearest point, or the map).
#[derive(Clone, Copy)]
struct QpFrame {
    ox: f64,
    oy: f64,
    psi: f64,
    sin: f64,
    cos: f64,
}

impl QpFrame {
    fn new(ox: f64, oy: f64, psi: f64) -> Self {
        let (sin, cos) = psi.sin_cos();
        Self {
            ox,
            oy,
            psi,
            sin,
            cos,
        }
    }

    /// A map point in this frame.
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.ox, y - self.oy);
        (
            dx * self.cos + dy * self.sin,
            -dx * self.sin + dy * self.cos,
        )
    }
}

/// The augmented prediction model of one cycle: Ã, B̃, C̃ and the affine term d̃.
struct Augmented {
    a: crate::AugMat,
    b: Aug,
    c: nalgebra::SMatrix<f64, 2, 8>,
    d: Aug,
}

impl Ampc {
    /// Build this cycle's linearisation, prediction and QP data into the workspace.
    /// Returns the parameters used, the projection and whether the path end was reached.
    pub(crate) fn prepare(&mut self, inp: &State) -> (MpcParams, Projection, bool) {
        let params = self.cfg.schedule.params(inp.vx_mps, inp.mu);
        let np = params.np.clamp(self.cfg.nc, self.np_max);
        let proj = self.path.project(inp.x_m, inp.y_m, self.s_hint);
        self.s_hint = Some(proj.point.s);
        let frame = match self.cfg.frame {
            Frame::PathTangent => QpFrame::new(proj.point.x, proj.point.y, proj.point.heading),
            Frame::Global => QpFrame::new(0.0, 0.0, 0.0),
        };
        let x0 = self.frame_state(inp, &frame);
        let model = self.linearise(&x0, inp.mu, &frame);
        self.ws.np = np;
        let path_end = self.predict(&model, &x0, inp.vx_mps, proj.point.s, &frame);
        self.cost(&params);
        self.stability_rows(inp);
        let qd = &mut self.ws.qp;
        qd.du_max = self.cfg.delta_increment_max_rad;
        qd.u_max = self.cfg.delta_max_rad;
        qd.u_prev = self.u_prev;
        (params, proj, path_end)
    }

    /// The state of eq. 7 in the QP frame.
    fn frame_state(&self, inp: &State, frame: &QpFrame) -> ModelState {
        let (xf, yf) = frame.local(inp.x_m, inp.y_m);
        let yaw = match self.cfg.frame {
            Frame::PathTangent => wrap_angle(inp.yaw_rad - frame.psi),
            Frame::Global => inp.yaw_rad,
        };
        let mut x0 = ModelState::zeros();
        x0[idx::VY] = inp.vy_mps;
        x0[idx::VX] = inp.vx_mps;
        x0[idx::YAW] = yaw;
        x0[idx::YAW_RATE] = inp.yaw_rate_radps;
        x0[idx::Y] = yf;
        x0[idx::X] = xf;
        x0[idx::BETA] = (inp.vy_mps / inp.vx_mps).atan();
        x0
    }

    /// Step 1: cornering stiffness from the brush model at the current slip angles, the
    /// Jacobians at (x0, u(k−1)), discretised with the affine term (eq. 11), augmented with
    /// u(k−1) (eq. 12-13).
    fn linearise(&mut self, x0: &ModelState, mu: f64, frame: &QpFrame) -> Augmented {
        let t = self.cfg.sample_time_s;
        let u0 = self.u_prev;
        let (af, ar) = self.model.slip_angles(x0, u0);
        let cf = effective_cornering_stiffness(self.ca[0], mu, self.fz[0], af);
        let cr = effective_cornering_stiffness(self.ca[1], mu, self.fz[1], ar);
        let model = self.model.with_cornering_stiffness(cf, cr);
        let (a, b) = model.jacobians(x0, u0);
        let f0 = model.derivative(x0, u0, SlipRatios::default());
        let (ad, bd) = discretise(&a, &b, t);
        let d = (f0 - a * x0 - b * u0) * t;
        let (at, bt, ct) = augment(&ad, &bd);
        let mut dt = Aug::zeros();
        dt.fixed_rows_mut::<7>(0).copy_from(&d);
        let ws = &mut self.ws;
        ws.a_d = ad;
        ws.b_d = bd;
        ws.d = d;
        ws.a_aug = at;
        ws.b_aug = bt;
        ws.frame = [frame.ox, frame.oy, frame.psi];
        ws.cornering_stiffness = [cf, cr];
        ws.state = *x0;
        Augmented {
            a: at,
            b: bt,
            c: ct,
            d: dt,
        }
    }

    /// Step 2: the free response z_i = Ã z_{i−1} + d̃, the sensitivities v_k = Ã^k B̃, Θ
    /// (eq. 14), and the reference: the path point reached after i steps at the current
    /// speed. Returns whether the horizon passed the path's end.
    fn predict(&mut self, m: &Augmented, x0: &ModelState, vx: f64, s0: f64, f: &QpFrame) -> bool {
        let (np, nc, t) = (self.ws.np, self.cfg.nc, self.cfg.sample_time_s);
        let ws = &mut self.ws;
        let mut z = Aug::zeros();
        z.fixed_rows_mut::<7>(0).copy_from(x0);
        z[7] = self.u_prev;
        ws.z_free[0] = z;
        ws.v_b[0] = m.b;
        // the two recursions in one loop: independent chains the CPU overlaps
        for i in 1..np {
            ws.z_free[i] = m.a * ws.z_free[i - 1] + m.d;
            ws.v_b[i] = m.a * ws.v_b[i - 1];
        }
        ws.z_free[np] = m.a * ws.z_free[np - 1] + m.d;
        for k in 0..np {
            let e = m.c * ws.v_b[k];
            ws.c_v[k] = [e[0], e[1]];
        }
        let mut path_end = false;
        for i in 1..=np {
            let eta = m.c * ws.z_free[i];
            ws.eta_free[2 * (i - 1)] = eta[0];
            ws.eta_free[2 * (i - 1) + 1] = eta[1];
            for j in 0..nc {
                let [th, y] = if j < i { ws.c_v[i - 1 - j] } else { [0.0; 2] };
                ws.theta[(2 * (i - 1)) * nc + j] = th;
                ws.theta[(2 * (i - 1) + 1) * nc + j] = y;
            }
            let s_i = s0 + i as f64 * vx * t;
            path_end |= s_i > self.path.length();
            let p = self.path.at(s_i);
            let (_, y_ref) = f.local(p.x, p.y);
            let heading = match self.cfg.frame {
                Frame::PathTangent => p.heading - f.psi,
                Frame::Global => p.heading,
            };
            ws.eta_ref[2 * (i - 1)] = heading;
            ws.eta_ref[2 * (i - 1) + 1] = y_ref;
        }
        path_end
    }

    /// Step 3: H = ΘᵀQΘ + R, g = ΘᵀQ(η_free − η_ref); P = 2H, q = 2g, scaled so that P's
    /// largest diagonal entry is 1. Θ is block Toeplitz (block (i, j) = C̃ Ã^(i−1−j) B̃ =
    /// `c_v[i−1−j]`, eq. 14), so H(a, a+d) = Σ_{t=d}^{N_p−1−a} c_v[t]ᵀ Q c_v[t−d]: one running
    /// sum per diagonal d, read off at its last N_c − d terms (the terms in the order of a
    /// direct sum; no cancellation).
    fn cost(&mut self, params: &MpcParams) {
        let (np, nc) = (self.ws.np, self.cfg.nc);
        let q_w = [self.cfg.q_theta, params.q_y];
        let ws = &mut self.ws;
        let qd = &mut ws.qp;
        let weighted = |u: &[f64; 2], v: &[f64; 2]| q_w[0] * u[0] * v[0] + q_w[1] * u[1] * v[1];
        // g(a) = Σ_i c_v[i−1−a]ᵀ Q e_i, summed over the horizon in the outer loop (N_c
        // independent sums the CPU overlaps)
        qd.g.iter_mut().for_each(|v| *v = 0.0);
        for i in 1..=np {
            let e = [
                ws.eta_free[2 * (i - 1)] - ws.eta_ref[2 * (i - 1)],
                ws.eta_free[2 * (i - 1) + 1] - ws.eta_ref[2 * (i - 1) + 1],
            ];
            for a in 0..nc.min(i) {
                qd.g[a] += weighted(&ws.c_v[i - 1 - a], &e);
            }
        }
        let diagonals = &mut ws.diagonal_sums[..nc];
        diagonals.iter_mut().for_each(|v| *v = 0.0);
        for t in 0..np {
            for d in 0..nc.min(t + 1) {
                diagonals[d] += weighted(&ws.c_v[t], &ws.c_v[t - d]);
                if t + nc >= np + d {
                    let a = np - 1 - t;
                    qd.h[a * nc + a + d] = diagonals[d];
                    qd.h[(a + d) * nc + a] = diagonals[d];
                }
            }
        }
        for j in 0..nc {
            qd.h[j * nc + j] += params.r_delta;
        }
        let hmax = (0..nc)
            .map(|j| qd.h[j * nc + j])
            .fold(0.0, f64::max)
            .max(1e-12);
        let scale = 1.0 / (2.0 * hmax);
        qd.h.iter_mut().for_each(|v| *v *= 2.0 * scale);
        qd.g.iter_mut().for_each(|v| *v *= 2.0 * scale);
        qd.rho = 2.0 * self.cfg.rho * scale;
        ws.cost_scale = scale;
    }

    /// Step 4: the soft stability rows |φ̇| ≤ k μ g / v_x and |β| ≤ β_max, normalised by their
    /// limits, at `stability_points` evenly spread horizon steps.
    fn stability_rows(&mut self, inp: &State) {
        let (np, nc, cfg) = (self.ws.np, self.cfg.nc, &self.cfg);
        let r_max = cfg.yaw_rate_limit_factor * inp.mu * GRAVITY_MPS2 / inp.vx_mps;
        let m = cfg.stability_points;
        let ws = &mut self.ws;
        for k in 0..m {
            let step = (((k + 1) * np) as f64 / m as f64)
                .round()
                .clamp(1.0, np as f64) as usize;
            ws.stability_steps[k] = step;
            for (q_i, (state_idx, limit)) in [(idx::YAW_RATE, r_max), (idx::BETA, cfg.beta_max_rad)]
                .into_iter()
                .enumerate()
            {
                let row = 2 * k + q_i;
                for j in 0..nc {
                    ws.qp.stab_rows[row * nc + j] = if j < step {
                        ws.v_b[step - 1 - j][state_idx] / limit
                    } else {
                        0.0
                    };
                }
                ws.qp.stab_limit[row] = 1.0;
                ws.qp.stab_free[row] = ws.z_free[step][state_idx] / limit;
            }
        }
    }
}
