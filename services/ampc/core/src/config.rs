//! AMPC / LTV MPC configuration (`configs/controllers/*.toml`).

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};

use crate::table::{AmpcTable, MpcParams, NP_MAX, QY_MIN};

/// How N_p, Q_y and R_Δδ are chosen each step.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Schedule {
    /// AMPC: looked up from speed (section 4.2), and from the road's μ when the file has
    /// tables for other roads (`roads`: the friction-aware AMPC).
    Adaptive {
        points: Vec<crate::table::TablePoint>,
        /// The road μ of `points` (default 0.6, the paper's).
        #[serde(default = "paper_mu")]
        mu: f64,
        /// `[[schedule.roads]]`: the tables of other roads; between two tables' μ the
        /// parameters are interpolated, beyond the lowest and highest held.
        #[serde(default)]
        roads: Vec<RoadTable>,
    },
    /// LTV MPC with fixed parameters (section 3).
    Fixed { np: usize, q_y: f64, r_delta: f64 },
}

/// The AMPC table of one road.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadTable {
    pub mu: f64,
    pub points: Vec<crate::table::TablePoint>,
}

/// At most this many `[[schedule.roads]]`.
pub const ROADS_MAX: usize = 16;

fn paper_mu() -> f64 {
    0.6
}

impl Schedule {
    /// The parameters at speed `vx_mps` on a road of `mu`.
    pub fn params(&self, vx_mps: f64, mu: f64) -> MpcParams {
        match self {
            // per step (twice): the rows in place, not a copy of them
            Schedule::Adaptive { points, roads, .. } if roads.is_empty() => {
                AmpcTable::lookup_in(points, vx_mps)
            }
            Schedule::Adaptive {
                points,
                mu: own,
                roads,
            } => {
                let tables = || {
                    std::iter::once((*own, points.as_slice()))
                        .chain(roads.iter().map(|r| (r.mu, r.points.as_slice())))
                };
                let below = tables()
                    .filter(|t| t.0 <= mu)
                    .max_by(|a, b| a.0.total_cmp(&b.0));
                let above = tables()
                    .filter(|t| t.0 >= mu)
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                let at = |t: (f64, &[crate::table::TablePoint])| AmpcTable::lookup_in(t.1, vx_mps);
                match (below, above) {
                    (Some(b), Some(a)) if a.0 > b.0 => {
                        let w = (mu - b.0) / (a.0 - b.0);
                        let (pb, pa) = (at(b), at(a));
                        let lerp = |x: f64, y: f64| x + w * (y - x);
                        MpcParams {
                            np: lerp(pb.np as f64, pa.np as f64).round() as usize,
                            q_y: lerp(pb.q_y, pa.q_y),
                            r_delta: lerp(pb.r_delta, pa.r_delta),
                        }
                    }
                    (Some(t), _) | (None, Some(t)) => at(t),
                    // μ not a number: the file's own road
                    (None, None) => AmpcTable::lookup_in(points, vx_mps),
                }
            }
            Schedule::Fixed { np, q_y, r_delta } => MpcParams {
                np: *np,
                q_y: *q_y,
                r_delta: *r_delta,
            },
        }
    }

    /// The largest N_p this schedule can ask for (sizes the buffers at start-up).
    pub fn np_max(&self) -> usize {
        match self {
            Schedule::Adaptive { points, roads, .. } => points
                .iter()
                .chain(roads.iter().flat_map(|r| &r.points))
                .map(|p| p[1] as usize)
                .max()
                .unwrap_or(1)
                .min(NP_MAX),
            Schedule::Fixed { np, .. } => *np,
        }
    }

    /// Every table's rows (the file's own first).
    fn tables(&self) -> Vec<&[crate::table::TablePoint]> {
        match self {
            Schedule::Adaptive { points, roads, .. } => std::iter::once(points.as_slice())
                .chain(roads.iter().map(|r| r.points.as_slice()))
                .collect(),
            Schedule::Fixed { .. } => Vec::new(),
        }
    }
}

/// Which solver solves the MPC QP.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpSolver {
    /// The exact dense active-set solver (default; clarabel takes over if it gives up).
    #[default]
    ActiveSet,
    /// clarabel, built once and updated in place every cycle (the reference).
    Clarabel,
}

/// The frame the QP is written in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// Aligned with the path tangent at the vehicle's nearest point (works for any path).
    #[default]
    PathTangent,
    /// The map frame, as the paper writes it (global Y as the lateral coordinate).
    Global,
}

/// `configs/controllers/<name>.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    pub name: String,
    /// MPC prediction sample time T, s (eq. 11).
    pub sample_time_s: f64,
    /// Control horizon N_c.
    pub nc: usize,
    /// Q_θ of eq. 16 (heading error weight).
    pub q_theta: f64,
    /// ρ of eq. 15 (slack weight).
    pub rho: f64,
    /// |δ_f| ≤ delta_max_rad (eq. 18).
    pub delta_max_rad: f64,
    /// |Δδ_f| per sample T ≤ delta_increment_max_rad (eq. 18).
    pub delta_increment_max_rad: f64,
    /// Soft |β| ≤ beta_max_rad over the horizon.
    pub beta_max_rad: f64,
    /// Soft |φ̇| ≤ factor μ g / v_x over the horizon (0.85 as in eq. 23).
    pub yaw_rate_limit_factor: f64,
    /// Number of horizon points that carry the soft stability constraints (spread evenly over
    /// the horizon; a fixed count keeps the QP's size independent of N_p).
    pub stability_points: usize,
    /// Solver time limit as a fraction of the control period; 0 = none (lockstep simulation
    /// sets 0 so that results do not depend on the machine).
    pub time_limit_fraction: f64,
    pub max_iter: u32,
    /// clarabel's gap and feasibility tolerances.
    pub solver_tolerance: f64,
    #[serde(default)]
    pub frame: Frame,
    pub qp_solver: QpSolver,
    pub schedule: Schedule,
}

impl Validate for MpcConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.check_horizon_and_limits()?;
        self.check_solver()?;
        match &self.schedule {
            Schedule::Adaptive { points, mu, roads } => check_adaptive(points, *mu, roads),
            Schedule::Fixed { np, q_y, r_delta } => check_fixed(*np, *q_y, *r_delta, self.nc),
        }?;
        self.check_tables_reach_nc()
    }
}

impl MpcConfig {
    /// The sample time, the control horizon, the weights and the constraints' bounds.
    fn check_horizon_and_limits(&self) -> Result<(), FieldError> {
        check_range("sample_time_s", self.sample_time_s, 0.001, 0.2)?;
        if !(1..=30).contains(&self.nc) {
            return Err(FieldError::new("nc", self.nc, "allowed: [1, 30]"));
        }
        check_range("q_theta", self.q_theta, 0.0, 1e9)?;
        check_positive("rho", self.rho, 1e12)?;
        check_positive("delta_max_rad", self.delta_max_rad, 1.0)?;
        check_positive("delta_increment_max_rad", self.delta_increment_max_rad, 1.0)?;
        check_positive("beta_max_rad", self.beta_max_rad, 1.0)?;
        check_positive("yaw_rate_limit_factor", self.yaw_rate_limit_factor, 2.0)?;
        if !(1..=40).contains(&self.stability_points) {
            return Err(FieldError::new(
                "stability_points",
                self.stability_points,
                "allowed: [1, 40]",
            ));
        }
        Ok(())
    }

    /// The solver's time limit, tolerance and iteration cap.
    fn check_solver(&self) -> Result<(), FieldError> {
        check_range("time_limit_fraction", self.time_limit_fraction, 0.0, 1.0)?;
        check_range("solver_tolerance", self.solver_tolerance, 1e-12, 1e-3)?;
        if !(5..=1000).contains(&self.max_iter) {
            return Err(FieldError::new(
                "max_iter",
                self.max_iter,
                "allowed: [5, 1000]",
            ));
        }
        Ok(())
    }

    /// No table row asks for an N_p shorter than the control horizon.
    fn check_tables_reach_nc(&self) -> Result<(), FieldError> {
        if self
            .schedule
            .tables()
            .iter()
            .any(|t| t.iter().any(|p| (p[1] as usize) < self.nc))
        {
            return Err(FieldError::new(
                "schedule.points",
                "Np < nc",
                format!("allowed: Np >= nc ({})", self.nc),
            ));
        }
        Ok(())
    }
}

/// An adaptive schedule: its own road's μ and table, and at most [`ROADS_MAX`] tables of
/// other roads, each of a μ no other table has.
fn check_adaptive(
    points: &[crate::table::TablePoint],
    mu: f64,
    roads: &[RoadTable],
) -> Result<(), FieldError> {
    check_range("schedule.mu", mu, 0.05, 1.5)?;
    if roads.len() > ROADS_MAX {
        return Err(FieldError::new(
            "schedule.roads",
            roads.len(),
            format!("allowed: at most {ROADS_MAX} tables"),
        ));
    }
    let mut seen = vec![mu];
    for (i, r) in roads.iter().enumerate() {
        let field = format!("schedule.roads[{i}]");
        check_range("mu", r.mu, 0.05, 1.5).map_err(|e| e.within(&field))?;
        if seen.contains(&r.mu) {
            return Err(FieldError::new(
                format!("{field}.mu"),
                r.mu,
                "allowed: a μ no other table has",
            ));
        }
        seen.push(r.mu);
        AmpcTable {
            points: r.points.clone(),
        }
        .validate()
        .map_err(|e| e.within(&field))?;
    }
    AmpcTable {
        points: points.to_vec(),
    }
    .validate()
    .map_err(|e| e.within("schedule"))
}

/// A fixed schedule: N_p within the buffers and not shorter than N_c, and its weights.
fn check_fixed(np: usize, q_y: f64, r_delta: f64, nc: usize) -> Result<(), FieldError> {
    if !(1..=NP_MAX).contains(&np) {
        return Err(FieldError::new(
            "schedule.np",
            np,
            format!("allowed: [1, {NP_MAX}]"),
        ));
    }
    if np < nc {
        return Err(FieldError::new(
            "schedule.np",
            np,
            format!("allowed: >= nc ({nc})"),
        ));
    }
    check_range("schedule.q_y", q_y, QY_MIN, 1e9)?;
    check_positive("schedule.r_delta", r_delta, 1e9)
}
