//! One control step: reject bad input, prepare the QP, solve it (the exact active-set solver
//! when configured, else or when it gives up clarabel; a forced fault skips both), take the
//! first move or fall back (the previous plan's next move, else hold), and keep the predicted
//! outputs.

use ddev_vehicle::path::wrap_angle;
use ddev_vehicle::{SolverStatus, State};

use crate::{Ampc, AmpcOutput, Fallback, QpData, QpSolver, active_set, rejection};

/// Which solver's solution a step has (none for a forced fault).
#[derive(Clone, Copy)]
enum Solved {
    ForcedFault,
    ActiveSet,
    Clarabel,
}

impl Ampc {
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
            params: self.cfg.schedule.params(
                if inp.vx_mps.is_finite() {
                    inp.vx_mps
                } else {
                    0.0
                },
                inp.mu,
            ),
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
        let solved = self.solve(&mut out);
        let du = self.next_move(solved, &mut out);
        let frac = (self.period_s / self.cfg.sample_time_s).min(1.0);
        let delta =
            (self.u_prev + du * frac).clamp(-self.cfg.delta_max_rad, self.cfg.delta_max_rad);
        self.keep_prediction(out.fallback);
        self.u_prev = delta;
        out.delta_rad = delta;
        out
    }

    /// Solve the prepared QP; sets the status and iterations of `out`.
    fn solve(&mut self, out: &mut AmpcOutput) -> Solved {
        if self.solver_fault_every > 0 && self.steps.is_multiple_of(self.solver_fault_every) {
            out.status = SolverStatus::MaxIterations;
            out.iterations = self.cfg.max_iter;
            return Solved::ForcedFault;
        }
        if self.cfg.qp_solver == QpSolver::ActiveSet {
            if let Some(it) = self.solve_active_set() {
                out.iterations = it;
                out.status = SolverStatus::Solved;
                return Solved::ActiveSet;
            }
            self.active_set_giveups += 1;
        }
        let res = self.qp.solve(&self.ws.qp);
        out.status = status_from_clarabel(res.status);
        out.iterations = res.iterations;
        Solved::Clarabel
    }

    /// The move ΔU per sample T for this control period: the solution's first (it becomes
    /// the plan), else the previous plan's move for the next control period while the plan
    /// lasts, else 0 (hold); sets the slack and fallback of `out`.
    fn next_move(&mut self, solved: Solved, out: &mut AmpcOutput) -> f64 {
        let nc = self.cfg.nc;
        let sol: &[f64] = match solved {
            Solved::ForcedFault => &[],
            Solved::ActiveSet => &self.dense.z,
            Solved::Clarabel => self.qp.solution(),
        };
        let finite = sol.len() == nc + 1 && sol.iter().all(|v| v.is_finite());
        if out.status.is_usable() && finite {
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
            self.plan_age += 1;
            let t_plan = self.plan_age as f64 * self.period_s;
            let j = ((t_plan / self.cfg.sample_time_s) as usize).min(nc - 1);
            out.fallback = Fallback::PreviousPlan;
            self.plan[j]
        } else {
            self.plan_valid = false;
            out.fallback = Fallback::Hold;
            0.0
        }
    }

    /// The predicted outputs η = η_free + Θ ΔU (with the plan used; the free response on a
    /// fallback).
    fn keep_prediction(&mut self, fallback: Fallback) {
        let (np, nc) = (self.ws.np, self.cfg.nc);
        for row in 0..2 * np {
            let th = &self.ws.theta[row * nc..(row + 1) * nc];
            let corr: f64 = if fallback == Fallback::None {
                th.iter().zip(&self.plan).map(|(a, b)| a * b).sum()
            } else {
                0.0
            };
            self.ws.eta_pred[row] = self.ws.eta_free[row] + corr;
        }
    }

    /// The exact active-set solve of the prepared QP, warm-started from the previous solve's
    /// working set, else from the previous solution made feasible. `None` if it gives up.
    fn solve_active_set(&mut self) -> Option<u32> {
        let d = &mut self.dense;
        d.qp.update(&self.shape, &self.ws.qp);
        let qp = d.qp.qp();
        feasible_start(&self.ws.qp, &qp, &mut d.z);
        self.active_set.solve_warm(&qp, &mut d.z).ok()
    }
}

/// Make `z` = [ΔU, ε] feasible, staying near it: each move clipped to its increment bound and
/// to what keeps u within ±u_max (ΔU = 0 always does), then the smallest slack that satisfies
/// every soft row (with a margin so that none starts exactly active by rounding).
fn feasible_start(data: &QpData, qp: &active_set::DenseQp<'_>, z: &mut [f64]) {
    let nc = qp.n - 1;
    let mut u = data.u_prev;
    for v in &mut z[..nc] {
        let lo = (-data.du_max).max(-data.u_max - u).min(0.0);
        let hi = data.du_max.min(data.u_max - u).max(0.0);
        let want = if v.is_finite() { *v } else { 0.0 };
        *v = want.max(lo).min(hi);
        u += *v;
    }
    let soft = 4 * nc..qp.m - 1;
    let eps = soft
        .map(|i| {
            let r = &qp.a[i * qp.n..i * qp.n + nc];
            r.iter().zip(&z[..nc]).map(|(a, x)| a * x).sum::<f64>() - qp.b[i]
        })
        .fold(0.0, f64::max);
    z[nc] = eps * (1.0 + 1e-9) + 1e-12;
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
