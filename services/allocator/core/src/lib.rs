//! Four-wheel torque allocation (eq. 30-33): the drive force F_x and direct yaw moment M_z
//! from the lower layer become four hub-motor torques with the least tire adhesion use.
//!
//! See [`problem`] for the QP as solved (the consistent form of eq. 32, the soft problem that
//! keeps the yaw moment first when the demand is out of reach). The default solver is the
//! exact active-set enumeration of [`active_set`]; clarabel ([`reference`]) is the reference
//! and can be selected. Pure and deterministic, no allocation in [`Allocator::allocate`]
//! with the default solver.

pub mod active_set;
pub mod problem;
pub mod reference;

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate};
use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::{SolverStatus, State, VehicleParams};

pub use problem::{Qp, SoftWeights};

/// Which solver [`Allocator`] uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverChoice {
    /// Exact active-set enumeration (default; about a microsecond, no allocation).
    #[default]
    ActiveSet,
    /// clarabel interior point (the reference; allocates per solve).
    Clarabel,
}

/// `configs/controllers/allocator.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocatorConfig {
    pub solver: SolverChoice,
    pub soft: SoftWeights,
    /// Lowest wheel load the load-transfer estimate reports, as a fraction of the static load
    /// (a lifted wheel then keeps a tiny torque bound instead of an invalid zero load).
    pub min_load_fraction: f64,
    /// Re-allocate on the available wheels when one is lost (default). `false` allocates on
    /// four wheels whatever the bridge reports (for comparison only: the lost wheel's share
    /// of [F_x, M_z] is then simply missing).
    #[serde(default = "yes")]
    pub reallocate_on_fault: bool,
}

fn yes() -> bool {
    true
}

impl Default for AllocatorConfig {
    fn default() -> Self {
        Self {
            solver: SolverChoice::ActiveSet,
            soft: SoftWeights::default(),
            min_load_fraction: 0.05,
            reallocate_on_fault: true,
        }
    }
}

impl Validate for AllocatorConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.soft.validate().map_err(|e| e.within("soft"))?;
        ddev_vehicle::config::check_range("min_load_fraction", self.min_load_fraction, 0.0, 1.0)
    }
}

/// One allocation request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocationInput {
    pub fx_n: f64,
    pub mz_nm: f64,
    /// F_z per wheel (FL, FR, RL, RR), N.
    pub wheel_load_n: [f64; 4],
    /// μ under each wheel.
    pub mu: [f64; 4],
    /// false = motor fault: the wheel gets a zero bound and the others re-allocate.
    pub available: [bool; 4],
}

impl AllocationInput {
    /// The request of one tick (the one assembly `ddev sim` and the allocator node share):
    /// the demand [F_x, M_z], the wheel loads from state `s`'s accelerations, `mu` under all
    /// four wheels, on the `available` wheels.
    pub fn from_demand(
        allocator: &Allocator,
        demand: [f64; 2],
        s: &State,
        mu: f64,
        available: [bool; 4],
    ) -> Self {
        Self {
            fx_n: demand[0],
            mz_nm: demand[1],
            wheel_load_n: allocator.wheel_loads_from_accel(s.ax_mps2, s.ay_mps2),
            mu: [mu; 4],
            available,
        }
    }
}

/// What was wrong with an input; the allocation is then zero torque.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize,
)]
pub enum InputError {
    #[error("demand is not finite")]
    DemandNotFinite,
    #[error("wheel load is not finite or not positive")]
    BadWheelLoad,
    #[error("friction coefficient is not finite or not positive")]
    BadFriction,
}

/// Outcome of one allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AllocationStatus {
    /// [F_x, M_z] met exactly within the limits.
    Exact,
    /// Out of reach: the soft problem's solution (M_z first, then F_x).
    Saturated,
    /// Rejected input: zero torque.
    InvalidInput(InputError),
    /// The selected solver failed (clarabel only): zero torque.
    SolverFailed,
}

impl AllocationStatus {
    /// As the wire and Health report it: a met or saturated demand is solved.
    pub fn solver_status(self) -> SolverStatus {
        match self {
            Self::Exact | Self::Saturated => SolverStatus::Solved,
            Self::InvalidInput(_) => SolverStatus::InvalidInput,
            Self::SolverFailed => SolverStatus::NumericalError,
        }
    }
}

/// Result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    pub torque_nm: [f64; 4],
    pub status: AllocationStatus,
    /// [F_x, M_z] the torques actually produce.
    pub achieved: [f64; 2],
    /// Per-wheel bound used, N m.
    pub bound_nm: [f64; 4],
    /// Σ (T/(μ F_z r))², the tire adhesion use of eq. 30.
    pub adhesion_cost: f64,
}

/// The allocator: geometry, limits and solver choice, fixed at start-up.
#[derive(Debug, Clone)]
pub struct Allocator {
    cfg: AllocatorConfig,
    r: f64,
    half_track: f64,
    t_max: f64,
    loads: LoadTransfer,
}

impl Allocator {
    pub fn new(params: &VehicleParams, cfg: AllocatorConfig) -> Self {
        Self {
            cfg,
            r: params.tire.wheel_radius_m,
            half_track: params.chassis.track_width_m / 2.0,
            t_max: params.motor.peak_torque_nm,
            loads: LoadTransfer::new(params),
        }
    }

    /// F_z per wheel estimated from the body accelerations by load transfer.
    pub fn wheel_loads_from_accel(&self, ax: f64, ay: f64) -> [f64; 4] {
        let s = self.loads.static_loads_n();
        let floor = self.cfg.min_load_fraction * s.iter().copied().fold(f64::INFINITY, f64::min);
        self.loads.loads_n(ax, ay, floor)
    }

    /// The QP of an input (after validation).
    pub fn problem(&self, input: &AllocationInput) -> Qp {
        let (r, h) = (self.r, self.half_track);
        let mut w = [0.0; 4];
        let mut ub = [0.0; 4];
        for i in 0..4 {
            let grip = input.mu[i] * input.wheel_load_n[i] * r;
            w[i] = 1.0 / (grip * grip);
            ub[i] = if input.available[i] || !self.cfg.reallocate_on_fault {
                grip.min(self.t_max)
            } else {
                0.0
            };
        }
        Qp {
            demand: [input.fx_n, input.mz_nm],
            w,
            ub,
            b: [[1.0 / r; 4], [-h / r, h / r, -h / r, h / r]],
        }
    }

    fn check(input: &AllocationInput) -> Result<(), InputError> {
        if !input.fx_n.is_finite() || !input.mz_nm.is_finite() {
            return Err(InputError::DemandNotFinite);
        }
        if input
            .wheel_load_n
            .iter()
            .any(|f| !f.is_finite() || *f <= 0.0)
        {
            return Err(InputError::BadWheelLoad);
        }
        if input.mu.iter().any(|m| !m.is_finite() || *m <= 0.0) {
            return Err(InputError::BadFriction);
        }
        Ok(())
    }

    /// Allocate [F_x, M_z] to four torques. Never NaN; zero torque on bad input.
    pub fn allocate(&self, input: &AllocationInput) -> Allocation {
        let zero = |status| Allocation {
            torque_nm: [0.0; 4],
            status,
            achieved: [0.0; 2],
            bound_nm: [0.0; 4],
            adhesion_cost: 0.0,
        };
        if let Err(e) = Self::check(input) {
            return zero(AllocationStatus::InvalidInput(e));
        }
        let qp = self.problem(input);
        let solved = match self.cfg.solver {
            SolverChoice::ActiveSet => Some(match active_set::solve_exact(&qp) {
                Some(u) => (u, AllocationStatus::Exact),
                None => (
                    active_set::solve_soft(&qp, &self.cfg.soft),
                    AllocationStatus::Saturated,
                ),
            }),
            SolverChoice::Clarabel => self.solve_clarabel(&qp),
        };
        let Some((u, status)) = solved.filter(|(u, _)| u.iter().all(|t| t.is_finite())) else {
            return zero(AllocationStatus::SolverFailed);
        };
        Allocation {
            torque_nm: u,
            status,
            achieved: qp.apply(&u),
            bound_nm: qp.ub,
            adhesion_cost: qp.cost(&u),
        }
    }

    fn solve_clarabel(&self, qp: &Qp) -> Option<([f64; 4], AllocationStatus)> {
        use clarabel::solver::SolverStatus as S;
        let ok = |s: S| matches!(s, S::Solved | S::AlmostSolved);
        match reference::solve_exact(qp) {
            Some(sol) if ok(sol.status) => {
                let clamp = [0, 1, 2, 3].map(|i| sol.u[i].clamp(-qp.ub[i], qp.ub[i]));
                Some((clamp, AllocationStatus::Exact))
            }
            _ => reference::solve_soft(qp, &self.cfg.soft)
                .filter(|sol| ok(sol.status))
                .map(|sol| {
                    (
                        [0, 1, 2, 3].map(|i| sol.u[i].clamp(-qp.ub[i], qp.ub[i])),
                        AllocationStatus::Saturated,
                    )
                }),
        }
    }
}
