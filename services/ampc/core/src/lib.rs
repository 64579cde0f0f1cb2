//! Upper layer: LTV MPC (section 3) and adaptive MPC (section 4) path tracking.
//!
//! Each step, at the current state and the last command:
//! 1. correct the cornering stiffness with the brush model at the current slip angles (text
//!    after eq. 6), linearise the 3-DOF model (eq. 7-10, analytic Jacobians) and discretise it
//!    with its affine term: X(k+1) = (I + T A) X(k) + T B u(k) + T (f₀ − A X₀ − B u₀) (eq. 11);
//! 2. augment with u(k−1) (eq. 12-13) and condense over N_p: Ỹ = Ψ X̃ + Θ ΔU (eq. 14);
//! 3. minimise eq. 15-17 under eq. 18 with a slack ε on soft stability limits (|φ̇| ≤ k μ g / v_x
//!    and |β| ≤ β_max at `stability_points` horizon points) — always feasible;
//! 4. apply the first move, interpolated to the control period (the plan's u is piecewise
//!    linear over samples of T).
//!
//! The reference at prediction step i is the path point at arc length s₀ + i v_x T; the QP is
//! written in the frame of the path tangent at the vehicle's nearest point (any path works),
//! or in the map frame (the paper's global-Y form). AMPC looks N_p, Q_y, R_Δδ up from speed.
//!
//! A failed solve falls back to the next move of the previous plan, else holds δ; the output
//! says which. The core has no clock; clarabel's own time limit is set from the period.

pub mod active_set;
pub mod config;
pub mod qp;
pub mod table;

use nalgebra::{SMatrix, SVector};

use ddev_vehicle::path::wrap_angle;
use ddev_vehicle::single_track::{
    SingleTrack, SlipRatios, State as ModelState, augment, discretise, idx,
};
use ddev_vehicle::tire::effective_cornering_stiffness;
use ddev_vehicle::{GRAVITY_MPS2, Path, SolverStatus, State, VehicleParams};

pub use config::{Frame, MpcConfig, QpSolver, Schedule};
pub use qp::{MpcQp, QpBuildError, QpData, QpShape};
pub use table::{AmpcTable, MpcParams};

type Aug = SVector<f64, 8>;
type AugMat = SMatrix<f64, 8, 8>;

/// Why a step would not solve for state `s`: NaN/Inf in what it reads or μ ≤ 0, or
/// v_x ≤ 0.5 m/s (the model of eq. 7 divides by v_x).
pub fn rejection(s: &State) -> Option<SolverStatus> {
    let vals = [
        s.x_m,
        s.y_m,
        s.yaw_rad,
        s.vx_mps,
        s.vy_mps,
        s.yaw_rate_radps,
        s.mu,
    ];
    if vals.iter().any(|v| !v.is_finite()) || s.mu <= 0.0 {
        Some(SolverStatus::InvalidInput)
    } else if s.vx_mps <= 0.5 {
        Some(SolverStatus::LowSpeed)
    } else {
        None
    }
}

fn status_from_clarabel(s: clarabel::solver::SolverStatus) -> SolverStatus {
    use clarabel::solver::SolverStatus as S;
    match s {
        S::Solved => SolverStatus::Solved,
        S::AlmostSolved => SolverStatus::AlmostSolved,
        S::MaxIterations => SolverStatus::MaxIterations,
        S::MaxTime => SolverStatus::MaxTime,
        S::PrimalInfeasible | S::AlmostPrimalInfeasible => SolverStatus::PrimalInfeasible,
        S::DualInfeasible | S::AlmostDualInfeasible => SolverStatus::DualInfeasible,
        _ => SolverStatus::NumericalError,
    }
}

/// What the command is when the solve did not give one; its `u8` is the wire code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Fallback {
    None = 0,
    /// The next move of the last good plan.
    PreviousPlan = 1,
    /// δ held at its last value.
    Hold = 2,
}

impl Fallback {
    /// Decode a wire byte; `None` for an unknown code.
    pub fn from_u8(code: u8) -> Option<Self> {
        [Self::None, Self::PreviousPlan, Self::Hold]
            .into_iter()
            .find(|f| *f as u8 == code)
    }

    /// Short name for CSVs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::PreviousPlan => "previous_plan",
            Self::Hold => "hold",
        }
    }
}

/// Output of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmpcOutput {
    pub delta_rad: f64,
    pub params: MpcParams,
    pub status: SolverStatus,
    pub iterations: u32,
    pub slack: f64,
    pub fallback: Fallback,
    /// Nearest path point and the vehicle's offset from it.
    pub s_m: f64,
    pub lateral_error_m: f64,
    pub heading_error_rad: f64,
    /// The horizon reached past the end of the path (its last point was used as reference).
    pub path_end: bool,
}

/// Why a controller could not be built.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Qp(#[from] QpBuildError),
    #[error("path of {length_m:.1} m is too short for a controller (at least 10 m)")]
    PathTooShort { length_m: f64 },
}

/// Everything one step computes, kept for `explain` and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    pub np: usize,
    /// Linearisation: A(k), B(k) (discrete, eq. 11), the affine term and the augmented system.
    pub a_d: SMatrix<f64, 7, 7>,
    pub b_d: SVector<f64, 7>,
    pub d: SVector<f64, 7>,
    pub a_aug: AugMat,
    pub b_aug: Aug,
    /// Free response η (2 per step) and the reference, steps 1..=N_p.
    pub eta_free: Vec<f64>,
    pub eta_ref: Vec<f64>,
    /// Θ, (2 N_p) × N_c row-major.
    pub theta: Vec<f64>,
    /// Predicted η after the solve.
    pub eta_pred: Vec<f64>,
    /// The QP as handed to clarabel.
    pub qp: QpData,
    /// Scale applied to the cost (P and q are multiplied by it).
    pub cost_scale: f64,
    /// Frame origin and rotation.
    pub frame: [f64; 3],
    /// Horizon indices that carry stability rows.
    pub stability_steps: Vec<usize>,
    /// Solution ΔU of the last solve, per sample T.
    pub delta_u: Vec<f64>,
    /// The cornering stiffness used (per tire, paper's sign).
    pub cornering_stiffness: [f64; 2],
    /// State in the QP frame.
    pub state: ModelState,
    /// Free-response state at each step (8 per step), steps 0..=N_p.
    z_free: Vec<Aug>,
    /// Ã^k B̃, k = 0..N_p−1.
    v_b: Vec<Aug>,
}

/// The LTV MPC / AMPC controller.
#[derive(Debug)]
pub struct Ampc {
    cfg: MpcConfig,
    model: SingleTrack,
    ca: [f64; 2],
    fz: [f64; 2],
    path: Path,
    period_s: f64,
    np_max: usize,
    shape: QpShape,
    qp: MpcQp,
    ws: Workspace,
    /// δ of the last step, u(k−1).
    u_prev: f64,
    /// Last good plan and how many control periods of it have been used since.
    plan: Vec<f64>,
    plan_valid: bool,
    plan_age: usize,
    s_hint: Option<f64>,
    dense: DenseBuffers,
    active_set: active_set::ActiveSet,
    /// Solves the active-set solver handed to clarabel.
    active_set_giveups: u64,
    /// Fault injection: every n-th step's QP "hits its iteration limit" (0 = off).
    solver_fault_every: u64,
    steps: u64,
}

/// The QP densely, for the active-set solver (sized at start-up).
#[derive(Debug, Clone)]
struct DenseBuffers {
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    z: Vec<f64>,
}

impl Ampc {
    /// Build the controller and its one clarabel solver (from a nominal problem).
    pub fn new(
        params: &VehicleParams,
        cfg: MpcConfig,
        path: Path,
        period_s: f64,
    ) -> Result<Self, BuildError> {
        if path.length() < 10.0 {
            return Err(BuildError::PathTooShort {
                length_m: path.length(),
            });
        }
        let np_max = cfg.schedule.np_max().max(cfg.nc);
        let shape = QpShape {
            nc: cfg.nc,
            m_stab: cfg.stability_points,
            max_iter: cfg.max_iter,
            // 0 = no wall-clock limit (lockstep runs stay deterministic)
            time_limit_s: if cfg.time_limit_fraction > 0.0 {
                cfg.time_limit_fraction * period_s
            } else {
                f64::INFINITY
            },
            tolerance: cfg.solver_tolerance,
        };
        let fz = params.static_wheel_loads_n();
        let ws = Workspace {
            np: np_max,
            a_d: SMatrix::zeros(),
            b_d: SVector::zeros(),
            d: SVector::zeros(),
            a_aug: AugMat::zeros(),
            b_aug: Aug::zeros(),
            eta_free: vec![0.0; 2 * np_max],
            eta_ref: vec![0.0; 2 * np_max],
            theta: vec![0.0; 2 * np_max * cfg.nc],
            eta_pred: vec![0.0; 2 * np_max],
            qp: QpData::zeros(&shape),
            cost_scale: 1.0,
            frame: [0.0; 3],
            stability_steps: vec![0; cfg.stability_points],
            delta_u: vec![0.0; cfg.nc],
            cornering_stiffness: [0.0; 2],
            state: ModelState::zeros(),
            z_free: vec![Aug::zeros(); np_max + 1],
            v_b: vec![Aug::zeros(); np_max],
        };
        let model = SingleTrack::from_params(params);
        let ca = [model.cf.abs(), model.cr.abs()];
        let mut me = Self {
            cfg: cfg.clone(),
            model,
            ca,
            fz: [fz[0], fz[2]],
            path,
            period_s,
            np_max,
            shape,
            // placeholder replaced right below, after the nominal problem is prepared
            qp: MpcQp::new(shape, &QpData::zeros(&shape))?,
            ws,
            u_prev: 0.0,
            plan: vec![0.0; cfg.nc],
            plan_valid: false,
            plan_age: 0,
            s_hint: None,
            dense: DenseBuffers {
                h: vec![0.0; (cfg.nc + 1) * (cfg.nc + 1)],
                g: vec![0.0; cfg.nc + 1],
                a: vec![0.0; MpcQp::n_rows(&shape) * (cfg.nc + 1)],
                b: vec![0.0; MpcQp::n_rows(&shape)],
                z: vec![0.0; cfg.nc + 1],
            },
            active_set: active_set::ActiveSet::new(cfg.nc + 1, MpcQp::n_rows(&shape)),
            active_set_giveups: 0,
            solver_fault_every: 0,
            steps: 0,
        };
        // a representative problem for clarabel's equilibration: on the path at 15 m/s
        let p0 = me.path.at(0.0);
        let nominal = State {
            mu: 0.8,
            ..State::at(p0.x, p0.y, p0.heading, 15.0, 0.0, 0.0)
        };
        me.prepare(&nominal);
        me.qp = MpcQp::new(shape, &me.ws.qp)?;
        me.s_hint = None;
        Ok(me)
    }

    /// The path this controller follows.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The last step's intermediate results (linearisation, condensed matrices, QP).
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// The QP shape (fixed for this controller).
    pub fn shape(&self) -> QpShape {
        self.shape
    }

    /// Reset to a new run starting with steering `delta_rad`.
    pub fn reset(&mut self, delta_rad: f64) {
        self.u_prev = delta_rad;
        self.plan_valid = false;
        self.plan_age = 0;
        self.s_hint = None;
    }

    /// Linearise, condense and build this cycle's QP without solving it (for `explain` and the
    /// naive-solver benchmark baseline). `None` for input a step would reject.
    pub fn prepare_qp(&mut self, inp: &State) -> Option<&QpData> {
        if rejection(inp).is_some() {
            return None;
        }
        self.prepare(inp);
        Some(&self.ws.qp)
    }

    /// Build this cycle's linearisation, prediction and QP data into the workspace.
    /// Returns the parameters used, the projection and whether the path end was reached.
    fn prepare(&mut self, inp: &State) -> (MpcParams, ddev_vehicle::Projection, bool) {
        let cfg = &self.cfg;
        let t = cfg.sample_time_s;
        let params = cfg.schedule.params(inp.vx_mps);
        let np = params.np.clamp(cfg.nc, self.np_max);
        let proj = self.path.project(inp.x_m, inp.y_m, self.s_hint);
        self.s_hint = Some(proj.point.s);
        let (ox, oy, psi) = match cfg.frame {
            Frame::PathTangent => (proj.point.x, proj.point.y, proj.point.heading),
            Frame::Global => (0.0, 0.0, 0.0),
        };
        let (sp, cp) = psi.sin_cos();
        let to_frame = |x: f64, y: f64| {
            (
                (x - ox) * cp + (y - oy) * sp,
                -(x - ox) * sp + (y - oy) * cp,
            )
        };
        let (xf, yf) = to_frame(inp.x_m, inp.y_m);
        let yaw = match cfg.frame {
            Frame::PathTangent => wrap_angle(inp.yaw_rad - psi),
            Frame::Global => inp.yaw_rad,
        };
        let beta = (inp.vy_mps / inp.vx_mps).atan();
        let mut x0 = ModelState::zeros();
        x0[idx::VY] = inp.vy_mps;
        x0[idx::VX] = inp.vx_mps;
        x0[idx::YAW] = yaw;
        x0[idx::YAW_RATE] = inp.yaw_rate_radps;
        x0[idx::Y] = yf;
        x0[idx::X] = xf;
        x0[idx::BETA] = beta;
        let u0 = self.u_prev;

        // 1. cornering stiffness from the brush model at the current slip angles
        let (af, ar) = self.model.slip_angles(&x0, u0);
        let cf = effective_cornering_stiffness(self.ca[0], inp.mu, self.fz[0], af);
        let cr = effective_cornering_stiffness(self.ca[1], inp.mu, self.fz[1], ar);
        let model = self.model.with_cornering_stiffness(cf, cr);
        let (a, b) = model.jacobians(&x0, u0);
        let f0 = model.derivative(&x0, u0, SlipRatios::default());
        let (ad, bd) = discretise(&a, &b, t);
        let d = (f0 - a * x0 - b * u0) * t;
        let (at, bt, ct) = augment(&ad, &bd);
        let mut dt = Aug::zeros();
        dt.fixed_rows_mut::<7>(0).copy_from(&d);

        let ws = &mut self.ws;
        ws.np = np;
        ws.a_d = ad;
        ws.b_d = bd;
        ws.d = d;
        ws.a_aug = at;
        ws.b_aug = bt;
        ws.frame = [ox, oy, psi];
        ws.cornering_stiffness = [cf, cr];
        ws.state = x0;

        // 2. recursions: free response z_i = Ã z_{i−1} + d̃, sensitivities v_k = Ã^k B̃
        let mut z = Aug::zeros();
        z.fixed_rows_mut::<7>(0).copy_from(&x0);
        z[7] = u0;
        ws.z_free[0] = z;
        for i in 1..=np {
            ws.z_free[i] = at * ws.z_free[i - 1] + dt;
        }
        ws.v_b[0] = bt;
        for k in 1..np {
            ws.v_b[k] = at * ws.v_b[k - 1];
        }
        let nc = cfg.nc;
        let mut path_end = false;
        for i in 1..=np {
            let eta = ct * ws.z_free[i];
            ws.eta_free[2 * (i - 1)] = eta[0];
            ws.eta_free[2 * (i - 1) + 1] = eta[1];
            for j in 0..nc {
                let (th, y) = if j < i {
                    let e = ct * ws.v_b[i - 1 - j];
                    (e[0], e[1])
                } else {
                    (0.0, 0.0)
                };
                ws.theta[(2 * (i - 1)) * nc + j] = th;
                ws.theta[(2 * (i - 1) + 1) * nc + j] = y;
            }
            // reference: the path point reached after i steps at the current speed
            let s_i = proj.point.s + i as f64 * inp.vx_mps * t;
            path_end |= s_i > self.path.length();
            let p = self.path.at(s_i);
            let (_, y_ref) = to_frame(p.x, p.y);
            let heading = match cfg.frame {
                Frame::PathTangent => p.heading - psi,
                Frame::Global => p.heading,
            };
            ws.eta_ref[2 * (i - 1)] = heading;
            ws.eta_ref[2 * (i - 1) + 1] = y_ref;
        }

        // 3. cost: H = ΘᵀQΘ + R, g = ΘᵀQ(η_free − η_ref); P = 2H, q = 2g, then scaled
        let q_w = [cfg.q_theta, params.q_y];
        let qd = &mut ws.qp;
        qd.h.iter_mut().for_each(|v| *v = 0.0);
        qd.g.iter_mut().for_each(|v| *v = 0.0);
        for row in 0..2 * np {
            let w = q_w[row % 2];
            let e = ws.eta_free[row] - ws.eta_ref[row];
            let th = &ws.theta[row * nc..(row + 1) * nc];
            for a_i in 0..nc {
                if th[a_i] == 0.0 {
                    continue;
                }
                qd.g[a_i] += w * th[a_i] * e;
                for b_i in 0..nc {
                    qd.h[a_i * nc + b_i] += w * th[a_i] * th[b_i];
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
        qd.rho = 2.0 * cfg.rho * scale;
        ws.cost_scale = scale;

        // 4. soft stability rows (normalised by their limits) at M evenly spread steps
        let r_max = cfg.yaw_rate_limit_factor * inp.mu * GRAVITY_MPS2 / inp.vx_mps;
        let m = cfg.stability_points;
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
                    qd.stab_rows[row * nc + j] = if j < step {
                        ws.v_b[step - 1 - j][state_idx] / limit
                    } else {
                        0.0
                    };
                }
                qd.stab_limit[row] = 1.0;
                qd.stab_free[row] = ws.z_free[step][state_idx] / limit;
            }
        }
        qd.du_max = cfg.delta_increment_max_rad;
        qd.u_max = cfg.delta_max_rad;
        qd.u_prev = u0;
        (params, proj, path_end)
    }

    /// Fault injection (`--fault solver:every=N`): from now on every `n`-th step's QP ends as
    /// if it had hit its iteration limit (status `MaxIterations`, no solution), so the
    /// fallback path runs; 0 switches it off. Deterministic: it counts steps, not time.
    pub fn inject_solver_fault_every(&mut self, n: u64) {
        self.solver_fault_every = n;
    }

    /// One control step.
    pub fn step(&mut self, inp: &State) -> AmpcOutput {
        self.step_on(inp, true)
    }

    /// One control step on a state estimate: when `state_ok` is false (the estimator flags
    /// part of the state invalid) no QP is solved and δ is held (status `InvalidInput`).
    pub fn step_on(&mut self, inp: &State, state_ok: bool) -> AmpcOutput {
        self.steps += 1;
        let mut out = AmpcOutput {
            delta_rad: self.u_prev,
            params: self.cfg.schedule.params(if inp.vx_mps.is_finite() {
                inp.vx_mps
            } else {
                0.0
            }),
            status: SolverStatus::InvalidInput,
            iterations: 0,
            slack: 0.0,
            fallback: Fallback::Hold,
            s_m: self.s_hint.unwrap_or(0.0),
            lateral_error_m: 0.0,
            heading_error_rad: 0.0,
            path_end: false,
        };
        if let Some(status) = rejection(inp) {
            out.status = status;
            return out;
        }
        if !state_ok {
            return out;
        }
        let (params, proj, path_end) = self.prepare(inp);
        out.params = params;
        out.s_m = proj.point.s;
        out.lateral_error_m = proj.lateral_error_m;
        out.heading_error_rad =
            wrap_angle(inp.yaw_rad + (inp.vy_mps / inp.vx_mps).atan() - proj.point.heading);
        out.path_end = path_end;
        let nc = self.cfg.nc;
        let forced_fault =
            self.solver_fault_every > 0 && self.steps.is_multiple_of(self.solver_fault_every);
        let dense_ok = !forced_fault
            && self.cfg.qp_solver == QpSolver::ActiveSet
            && self.solve_active_set().is_some_and(|it| {
                out.iterations = it;
                true
            });
        let sol: &[f64] = if forced_fault {
            out.status = SolverStatus::MaxIterations;
            out.iterations = self.cfg.max_iter;
            &[]
        } else if dense_ok {
            out.status = SolverStatus::Solved;
            &self.dense.z
        } else {
            if self.cfg.qp_solver == QpSolver::ActiveSet {
                self.active_set_giveups += 1;
            }
            let res = self.qp.solve(&self.ws.qp);
            out.status = status_from_clarabel(res.status);
            out.iterations = res.iterations;
            self.qp.solution()
        };
        let frac = (self.period_s / self.cfg.sample_time_s).min(1.0);
        let finite = sol.len() == nc + 1 && sol.iter().all(|v| v.is_finite());
        let du = if out.status.is_usable() && finite {
            self.plan.copy_from_slice(&sol[..nc]);
            self.ws.delta_u.copy_from_slice(&sol[..nc]);
            self.plan_valid = true;
            self.plan_age = 0;
            out.slack = sol[nc].max(0.0);
            out.fallback = Fallback::None;
            self.plan[0]
        } else if self.plan_valid
            && (self.plan_age + 1) as f64 * self.period_s < (nc as f64) * self.cfg.sample_time_s
        {
            // the plan's move for the next control period
            self.plan_age += 1;
            let t_plan = self.plan_age as f64 * self.period_s;
            let j = ((t_plan / self.cfg.sample_time_s) as usize).min(nc - 1);
            out.fallback = Fallback::PreviousPlan;
            self.plan[j]
        } else {
            self.plan_valid = false;
            out.fallback = Fallback::Hold;
            0.0
        };
        let delta =
            (self.u_prev + du * frac).clamp(-self.cfg.delta_max_rad, self.cfg.delta_max_rad);
        // predicted outputs η = η_free + Θ ΔU (with the plan used)
        let np = self.ws.np;
        for row in 0..2 * np {
            let th = &self.ws.theta[row * nc..(row + 1) * nc];
            let corr: f64 = if out.fallback == Fallback::None {
                th.iter().zip(&self.plan).map(|(a, b)| a * b).sum()
            } else {
                0.0
            };
            self.ws.eta_pred[row] = self.ws.eta_free[row] + corr;
        }
        self.u_prev = delta;
        out.delta_rad = delta;
        out
    }

    /// The exact active-set solve of the prepared QP from the feasible start ΔU = 0 with a
    /// slack that satisfies every soft row. `None` if it gives up.
    fn solve_active_set(&mut self) -> Option<u32> {
        let shape = self.shape;
        let d = &mut self.dense;
        MpcQp::fill_dense(&shape, &self.ws.qp, &mut d.h, &mut d.g, &mut d.a, &mut d.b);
        let nc = shape.nc;
        d.z.iter_mut().for_each(|v| *v = 0.0);
        let eps0 = self
            .ws
            .qp
            .stab_free
            .iter()
            .zip(&self.ws.qp.stab_limit)
            .map(|(f, l)| f.abs() - l)
            .fold(0.0, f64::max);
        d.z[nc] = eps0 * (1.0 + 1e-9) + 1e-12;
        let qp = active_set::DenseQp {
            n: nc + 1,
            m: d.b.len(),
            h: &d.h,
            g: &d.g,
            a: &d.a,
            b: &d.b,
        };
        self.active_set.solve(&qp, &mut d.z).ok()
    }

    /// How often the active-set solver handed a step to clarabel.
    pub fn active_set_giveups(&self) -> u64 {
        self.active_set_giveups
    }

    /// The predicted outputs [θ, Y] of the last step, in the QP frame, steps 1..=N_p.
    pub fn predicted_outputs(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.ws.eta_pred[..2 * self.ws.np]
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
    }

    /// The reference [θ_ref, Y_ref] of the last step, in the QP frame.
    pub fn reference_outputs(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.ws.eta_ref[..2 * self.ws.np]
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
    }
}
