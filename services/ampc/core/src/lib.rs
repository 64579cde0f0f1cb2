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
mod prepare;
pub mod qp;
mod step;
pub mod table;

use nalgebra::{SMatrix, SVector};

use ddev_vehicle::single_track::{SingleTrack, State as ModelState};
use ddev_vehicle::{Path, SolverStatus, State, VehicleParams};

pub use config::{Frame, MpcConfig, QpSolver, RoadTable, Schedule};
pub use qp::{DenseQpData, MpcQp, QpBuildError, QpData, QpShape};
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

/// What the command is when the solve did not give one; its `u8` is the wire code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Ã^k B̃, k = 0..N_p−1, and its outputs C̃ Ã^k B̃ (Θ's blocks).
    v_b: Vec<Aug>,
    c_v: Vec<[f64; 2]>,
    /// Running sums along H's diagonals (N_c).
    diagonal_sums: Vec<f64>,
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

/// The QP densely and the active-set solver's last solution (sized at start-up).
#[derive(Debug, Clone)]
struct DenseBuffers {
    qp: DenseQpData,
    z: Vec<f64>,
}

impl Workspace {
    /// Sized for horizons up to `np` (allocates; a step does not).
    fn new(np: usize, cfg: &MpcConfig, shape: &QpShape) -> Self {
        Workspace {
            np,
            a_d: SMatrix::zeros(),
            b_d: SVector::zeros(),
            d: SVector::zeros(),
            a_aug: AugMat::zeros(),
            b_aug: Aug::zeros(),
            eta_free: vec![0.0; 2 * np],
            eta_ref: vec![0.0; 2 * np],
            theta: vec![0.0; 2 * np * cfg.nc],
            eta_pred: vec![0.0; 2 * np],
            qp: QpData::zeros(shape),
            cost_scale: 1.0,
            frame: [0.0; 3],
            stability_steps: vec![0; cfg.stability_points],
            delta_u: vec![0.0; cfg.nc],
            cornering_stiffness: [0.0; 2],
            state: ModelState::zeros(),
            z_free: vec![Aug::zeros(); np + 1],
            v_b: vec![Aug::zeros(); np],
            c_v: vec![[0.0; 2]; np],
            diagonal_sums: vec![0.0; cfg.nc],
        }
    }
}

impl DenseBuffers {
    fn new(shape: &QpShape) -> Self {
        Self {
            qp: DenseQpData::new(shape),
            z: vec![0.0; shape.nc + 1],
        }
    }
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
            ws: Workspace::new(np_max, &cfg, &shape),
            u_prev: 0.0,
            plan: vec![0.0; cfg.nc],
            plan_valid: false,
            plan_age: 0,
            s_hint: None,
            dense: DenseBuffers::new(&shape),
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
        self.dense.z.iter_mut().for_each(|v| *v = 0.0);
        self.active_set.forget();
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

    /// Fault injection (`--fault solver:every=N`): from now on every `n`-th step's QP ends as
    /// if it had hit its iteration limit (status `MaxIterations`, no solution), so the
    /// fallback path runs; 0 switches it off. Deterministic: it counts steps, not time.
    pub fn inject_solver_fault_every(&mut self, n: u64) {
        self.solver_fault_every = n;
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

    /// Constraints active at the active-set solver's last solution (its working set).
    pub fn active_constraints(&self) -> usize {
        self.active_set.last_working_set_len()
    }

    /// ΔU of the last solve, one per sample T over the control horizon N_c.
    pub fn steering_increments(&self) -> &[f64] {
        &self.ws.delta_u
    }

    /// The reference [θ_ref, Y_ref] of the last step, in the QP frame.
    pub fn reference_outputs(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.ws.eta_ref[..2 * self.ws.np]
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
    }
}
