//! Exact solvers for the 4-variable allocation QPs by active-set enumeration.
//!
//! Each of the 3⁴ = 81 patterns fixes every wheel at its lower bound, its upper bound, or
//! leaves it free; the free wheels solve the equality-constrained (or unconstrained) problem on
//! that face in closed form. The convex QP's optimum is the optimum on the face of its own
//! active set, so the cheapest primal-feasible candidate is the global optimum; a candidate
//! that also meets the KKT sign conditions is that optimum, so the enumeration (all wheels
//! free first) stops at it — usually the first pattern, at most 81 tiny solves. No iteration,
//! no tolerance loop, no allocation.

use nalgebra::{Matrix4, Vector4};

use crate::problem::{Qp, SoftWeights};

/// Relative feasibility tolerance on the bounds and on the equality.
const TOL: f64 = 1e-9;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Fix {
    Free,
    Upper,
    Lower,
}

/// Calls `f` with each pattern, all wheels free first, until it returns true; wheels whose
/// bound is 0 are always fixed (at 0).
fn for_each_pattern(ub: &[f64; 4], mut f: impl FnMut(&[Fix; 4]) -> bool) {
    for code in 0..81u32 {
        let mut p = [Fix::Free; 4];
        let mut c = code;
        let mut skip = false;
        for (i, slot) in p.iter_mut().enumerate() {
            *slot = match c % 3 {
                0 => Fix::Free,
                1 => Fix::Upper,
                _ => Fix::Lower,
            };
            c /= 3;
            // a zero-width box has one pattern: fixed (at 0)
            if ub[i] == 0.0 && *slot != Fix::Upper {
                skip = true;
            }
        }
        if !skip && f(&p) {
            return;
        }
    }
}

fn fixed_value(fix: Fix, ub: f64) -> f64 {
    match fix {
        Fix::Upper => ub,
        Fix::Lower => -ub,
        Fix::Free => 0.0,
    }
}

/// Whether a fixed wheel's multiplier has the sign of an active bound: the value the wheel
/// would take if freed (`wish`) lies beyond its bound, on the side it is fixed at (a wheel of
/// zero width may take either).
fn bound_is_active(fix: Fix, wish: f64, ub: f64) -> bool {
    let slack = TOL * (ub + 1.0);
    match fix {
        Fix::Free => true,
        _ if ub == 0.0 => true,
        Fix::Upper => wish >= ub - slack,
        Fix::Lower => wish <= -ub + slack,
    }
}

/// The exact problem: `Some(u)` when the demand is reachable within the bounds. A candidate
/// that also satisfies the KKT sign conditions (ν unique, every fixed wheel pushing against
/// its bound) is the optimum, and the enumeration stops there; otherwise the cheapest
/// feasible candidate of all 81 wins.
pub fn solve_exact(qp: &Qp) -> Option<[f64; 4]> {
    let scale = qp.demand[0].abs() + qp.demand[1].abs() + 1.0;
    if out_of_reach(qp, scale) {
        return None;
    }
    let mut best: Option<([f64; 4], f64)> = None;
    for_each_pattern(&qp.ub, |p| {
        let mut u = [0.0; 4];
        let mut rhs = qp.demand;
        let mut free = [false; 4];
        for i in 0..4 {
            if p[i] == Fix::Free {
                free[i] = true;
            } else {
                u[i] = fixed_value(p[i], qp.ub[i]);
                rhs[0] -= qp.b[0][i] * u[i];
                rhs[1] -= qp.b[1][i] * u[i];
            }
        }
        // M = B_F W⁻¹ B_Fᵀ
        let (mut m00, mut m01, mut m11) = (0.0, 0.0, 0.0);
        for i in (0..4).filter(|&i| free[i]) {
            let wi = 1.0 / qp.w[i];
            m00 += qp.b[0][i] * qp.b[0][i] * wi;
            m01 += qp.b[0][i] * qp.b[1][i] * wi;
            m11 += qp.b[1][i] * qp.b[1][i] * wi;
        }
        let det = m00 * m11 - m01 * m01;
        let mut kkt = false;
        if det > 1e-12 * (m00 * m11).max(f64::MIN_POSITIVE) {
            let nu0 = (m11 * rhs[0] - m01 * rhs[1]) / det;
            let nu1 = (m00 * rhs[1] - m01 * rhs[0]) / det;
            let wish = |i: usize| (qp.b[0][i] * nu0 + qp.b[1][i] * nu1) / qp.w[i];
            for i in (0..4).filter(|&i| free[i]) {
                u[i] = wish(i);
            }
            kkt = (0..4).all(|i| bound_is_active(p[i], wish(i), qp.ub[i]));
        } else if !solve_rank_one(qp, &free, &rhs, &mut u) {
            return false;
        }
        let feasible = within_box(&u, &qp.ub);
        let r = qp.apply(&u);
        let meets = (r[0] - qp.demand[0]).abs() + (r[1] - qp.demand[1]).abs() <= TOL * scale;
        if feasible && meets {
            let c = qp.cost(&u);
            if best.is_none_or(|(_, bc)| c < bc) {
                best = Some((u, c));
            }
            return kkt;
        }
        false
    });
    best.map(|(u, _)| clamp_to_box(u, &qp.ub))
}

/// Whether the demand is provably out of reach: B·box is a zonotope with generators
/// ū_i B_i; a normal n of one generator bounds it by Σ|nᵀ ū_i B_i|, and a demand beyond that
/// bound by more than the equality tolerance (`TOL · scale`, Hölder: |nᵀv| ≤ ‖n‖_∞ ‖v‖₁) has
/// no candidate, on the box widened as the candidates' test widens it. Inconclusive (false) for
/// degenerate generators.
fn out_of_reach(qp: &Qp, scale: f64) -> bool {
    let widened = qp.ub.map(widened_bound);
    (0..4).any(|j| {
        let n = [-qp.b[1][j], qp.b[0][j]];
        let n_inf = n[0].abs().max(n[1].abs());
        if n_inf == 0.0 || qp.ub[j] == 0.0 {
            return false;
        }
        let reach: f64 = (0..4)
            .map(|i| widened[i] * (n[0] * qp.b[0][i] + n[1] * qp.b[1][i]).abs())
            .sum();
        (n[0] * qp.demand[0] + n[1] * qp.demand[1]).abs() > reach + TOL * scale * n_inf
    })
}

/// Free wheels all on one side (or none free): B_F has rank ≤ 1. Solve when consistent.
fn solve_rank_one(qp: &Qp, free: &[bool; 4], rhs: &[f64; 2], u: &mut [f64; 4]) -> bool {
    let Some(first) = (0..4).find(|&i| free[i]) else {
        return rhs[0].abs() + rhs[1].abs()
            <= TOL * (qp.demand[0].abs() + qp.demand[1].abs() + 1.0);
    };
    // every free column equals c = B[:, first]
    let c = [qp.b[0][first], qp.b[1][first]];
    let cc = c[0] * c[0] + c[1] * c[1];
    let s = (c[0] * rhs[0] + c[1] * rhs[1]) / cc;
    let res = (rhs[0] - c[0] * s).abs() + (rhs[1] - c[1] * s).abs();
    if res > TOL * (rhs[0].abs() + rhs[1].abs() + 1.0) {
        return false;
    }
    let inv_sum: f64 = (0..4).filter(|&i| free[i]).map(|i| 1.0 / qp.w[i]).sum();
    for i in (0..4).filter(|&i| free[i]) {
        u[i] = s * (1.0 / qp.w[i]) / inv_sum;
    }
    true
}

/// The soft problem (box constraints only): always has a solution. A feasible candidate
/// whose gradient pushes every fixed wheel against its bound is the optimum (KKT), and the
/// enumeration stops there.
pub fn solve_soft(qp: &Qp, weights: &SoftWeights) -> [f64; 4] {
    let (h, g) = qp.soft_quadratic(weights);
    let mut best: Option<([f64; 4], f64)> = None;
    // whether the face minimum `u` of pattern `p` is the optimum (feasible, KKT signs); keeps
    // the cheapest feasible candidate. `wish`: where each wheel would go if freed (−∂f/∂u_i
    // scaled by H_ii from where it is)
    let wish = |u: &[f64; 4]| {
        [0, 1, 2, 3].map(|i| {
            let grad = g[i] + (0..4).map(|j| h[i][j] * u[j]).sum::<f64>();
            u[i] - grad / h[i][i]
        })
    };
    let mut consider = |p: &[Fix; 4], u: [f64; 4]| {
        if !within_box(&u, &qp.ub) {
            return false;
        }
        let c = qp.soft_cost(&u, weights);
        if best.is_none_or(|(_, bc)| c < bc) {
            best = Some((u, c));
        }
        let w = wish(&u);
        (0..4).all(|i| bound_is_active(p[i], w[i], qp.ub[i]))
    };
    // primal-dual active-set guesses (each wheel fixed where its wish crosses a bound, from
    // all free), usually the answer in one or two; else every pattern
    let mut p = [Fix::Free; 4];
    let mut found = false;
    for _ in 0..6 {
        let Some(u) = soft_face_minimum(&h, &g, &qp.ub, &p) else {
            break;
        };
        if consider(&p, u) {
            found = true;
            break;
        }
        let w = wish(&u);
        let next = [0, 1, 2, 3].map(|i| match w[i] {
            _ if qp.ub[i] == 0.0 => Fix::Upper,
            v if v > qp.ub[i] => Fix::Upper,
            v if v < -qp.ub[i] => Fix::Lower,
            _ => Fix::Free,
        });
        if next == p {
            break;
        }
        p = next;
    }
    if !found {
        for_each_pattern(&qp.ub, |p| {
            soft_face_minimum(&h, &g, &qp.ub, p).is_some_and(|u| consider(p, u))
        });
    }
    // the all-fixed patterns are always feasible, so `best` is set; zero is the safe default
    best.map_or([0.0; 4], |(u, _)| clamp_to_box(u, &qp.ub))
}

/// The soft objective's minimum on the face of pattern `p`: fixed wheels at their bound, the
/// free ones' rows H u + g = 0. `None` if that system is singular.
fn soft_face_minimum(
    h: &[[f64; 4]; 4],
    g: &[f64; 4],
    ub: &[f64; 4],
    p: &[Fix; 4],
) -> Option<[f64; 4]> {
    let mut m = Matrix4::<f64>::zeros();
    let mut rhs = Vector4::<f64>::zeros();
    for i in 0..4 {
        if p[i] == Fix::Free {
            for j in 0..4 {
                m[(i, j)] = h[i][j];
            }
            rhs[i] = -g[i];
        } else {
            m[(i, i)] = 1.0;
            rhs[i] = fixed_value(p[i], ub[i]);
        }
    }
    let x = m.lu().solve(&rhs)?;
    Some([x[0], x[1], x[2], x[3]])
}

/// A bound widened by the feasibility tolerance (the one test of every candidate).
fn widened_bound(ub: f64) -> f64 {
    ub * (1.0 + TOL) + TOL
}

/// Whether every torque lies within its widened bound.
fn within_box(u: &[f64; 4], ub: &[f64; 4]) -> bool {
    (0..4).all(|i| u[i].abs() <= widened_bound(ub[i]))
}

fn clamp_to_box(u: [f64; 4], ub: &[f64; 4]) -> [f64; 4] {
    [0, 1, 2, 3].map(|i| u[i].clamp(-ub[i], ub[i]))
}
