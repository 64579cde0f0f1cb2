//! Reference paths as arc-length curves: position, heading and curvature at any s, and the
//! nearest point to a vehicle position.
//!
//! Kinds: the textbook double lane change (tanh form), the ISO 3888-1 and ISO 3888-2 lane
//! centre lines, a straight line Y = y₀ (section 4.1), and a polyline from points.

use serde::Deserialize;

pub mod cones;
mod shapes;

use crate::config::{FieldError, Validate, check_positive, check_range};
use shapes::gate_centre_line;
pub use shapes::{Gate, double_lane_change, iso3888_1_gates, iso3888_2_gates};

/// What a scenario file says about its path (`[path]`, `kind = …`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathSpec {
    /// The classic tanh double lane change (Gong et al.'s MPC textbook; constants in
    /// `services/vehicle/tests/data/dlc_paths.json`): Y goes 0 → 4.05 → −1.65 m over X ≈ 15..75 m.
    DoubleLaneChange { length_m: f64 },
    /// ISO 3888-1 (severe lane change) centre line for a vehicle of the given width.
    Iso3888_1 { vehicle_width_m: f64, length_m: f64 },
    /// ISO 3888-2 (obstacle avoidance) centre line for a vehicle of the given width.
    Iso3888_2 { vehicle_width_m: f64, length_m: f64 },
    /// Y = `y_m` for X in [0, length_m] (the paper's section 4.1 uses Y = 1).
    Straight { y_m: f64, length_m: f64 },
    /// Polyline through `points` ([X, Y] in m), at least two, X need not be monotonic.
    Points { points: Vec<[f64; 2]> },
}

impl PathSpec {
    /// The gates of an ISO 3888 course; `None` for the other paths.
    pub fn gates(&self) -> Option<[Gate; 3]> {
        match self {
            PathSpec::Iso3888_1 {
                vehicle_width_m, ..
            } => Some(iso3888_1_gates(*vehicle_width_m)),
            PathSpec::Iso3888_2 {
                vehicle_width_m, ..
            } => Some(iso3888_2_gates(*vehicle_width_m)),
            _ => None,
        }
    }
}

impl Validate for PathSpec {
    fn validate(&self) -> Result<(), FieldError> {
        let len = |l: f64| check_range("length_m", l, 10.0, 1.0e5);
        let width = |w: f64| check_range("vehicle_width_m", w, 1.0, 3.0);
        match self {
            PathSpec::DoubleLaneChange { length_m } => len(*length_m),
            PathSpec::Iso3888_1 {
                vehicle_width_m,
                length_m,
            } => {
                width(*vehicle_width_m)?;
                check_range("length_m", *length_m, 110.0, 1.0e5)
            }
            PathSpec::Iso3888_2 {
                vehicle_width_m,
                length_m,
            } => {
                width(*vehicle_width_m)?;
                check_range("length_m", *length_m, 61.0, 1.0e5)
            }
            PathSpec::Straight { y_m, length_m } => {
                check_range("y_m", *y_m, -1.0e4, 1.0e4)?;
                len(*length_m)
            }
            PathSpec::Points { points } => {
                if points.len() < 2 {
                    return Err(FieldError::new(
                        "points",
                        format!("{} point(s)", points.len()),
                        "allowed: at least 2 points [X, Y]",
                    ));
                }
                for p in points {
                    check_range("points", p[0], -1.0e6, 1.0e6)?;
                    check_range("points", p[1], -1.0e6, 1.0e6)?;
                }
                let total: f64 = points
                    .windows(2)
                    .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                    .sum();
                check_positive("points (total length, m)", total, f64::INFINITY)
            }
        }
    }
}

/// A point of the path at arc length `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    pub s: f64,
    pub x: f64,
    pub y: f64,
    /// Tangent direction, rad (continuous, not wrapped).
    pub heading: f64,
    /// Signed curvature, 1/m (positive turns left).
    pub curvature: f64,
}

/// The vehicle relative to the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    pub point: PathPoint,
    /// Signed lateral offset of the vehicle from the path, m (positive: vehicle to the left).
    pub lateral_error_m: f64,
}

/// An arc-length parametrised curve, resampled at a uniform step.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    ds: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
    curvature: Vec<f64>,
}

/// Resampling step of every path, m.
const DS: f64 = 0.05;

impl Path {
    /// Build the path a spec describes (the spec must have passed `validate()`).
    pub fn from_spec(spec: &PathSpec) -> Self {
        match spec {
            PathSpec::DoubleLaneChange { length_m } => {
                Self::from_graph(*length_m, double_lane_change)
            }
            PathSpec::Iso3888_1 {
                vehicle_width_m,
                length_m,
            } => Self::through_gates(*length_m, &iso3888_1_gates(*vehicle_width_m)),
            PathSpec::Iso3888_2 {
                vehicle_width_m,
                length_m,
            } => Self::through_gates(*length_m, &iso3888_2_gates(*vehicle_width_m)),
            PathSpec::Straight { y_m, length_m } => {
                let y = *y_m;
                Self::from_graph(*length_m, move |_| (y, 0.0, 0.0))
            }
            PathSpec::Points { points } => Self::from_points(points),
        }
    }

    /// The centre line through an ISO 3888 course's gates.
    fn through_gates(length_m: f64, gates: &[Gate; 3]) -> Self {
        Self::from_graph(length_m, |x| gate_centre_line(gates, x))
    }

    /// A path Y = g(X), X ∈ [0, length], from (Y, Y', Y'') with analytic heading and curvature.
    pub fn from_graph(length: f64, g: impl Fn(f64) -> (f64, f64, f64)) -> Self {
        // Fine X grid → arc length, then invert s(X) at uniform s by linear interpolation
        // on the fine grid and evaluate g there.
        let dx = DS / 10.0;
        let n_fine = (length / dx).ceil() as usize + 1;
        let mut xs = Vec::with_capacity(n_fine);
        let mut ss = Vec::with_capacity(n_fine);
        let mut s = 0.0;
        let mut prev: Option<(f64, f64)> = None;
        for i in 0..n_fine {
            let x = (i as f64 * dx).min(length);
            let y = g(x).0;
            if let Some((px, py)) = prev {
                s += (x - px).hypot(y - py);
            }
            xs.push(x);
            ss.push(s);
            prev = Some((x, y));
        }
        let n = (s / DS).floor() as usize + 1;
        let mut path = Self::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let sk = k as f64 * DS;
            while j + 2 < ss.len() && ss[j + 1] < sk {
                j += 1;
            }
            let w = ((sk - ss[j]) / (ss[j + 1] - ss[j])).clamp(0.0, 1.0);
            let x = xs[j] + w * (xs[j + 1] - xs[j]);
            let (y, dy, ddy) = g(x);
            path.push(x, y, dy.atan(), ddy / (1.0 + dy * dy).powf(1.5));
        }
        path
    }

    /// A polyline resampled at uniform s. The heading is interpolated linearly between the
    /// segments' midpoints, so the curvature (its slope) is that of the curve the points sample.
    pub fn from_points(points: &[[f64; 2]]) -> Self {
        // segments of non-zero length: start point, direction (unwrapped), start s, length
        let mut segs: Vec<([f64; 2], f64, f64, f64)> = Vec::with_capacity(points.len());
        let mut s0 = 0.0;
        for w in points.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            if len <= f64::EPSILON {
                continue;
            }
            let mut h = dy.atan2(dx);
            if let Some(last) = segs.last() {
                h = last.1 + wrap_angle(h - last.1);
            }
            segs.push((w[0], h, s0, len));
            s0 += len;
        }
        let mid_heading: Vec<[f64; 2]> = segs.iter().map(|g| [g.2 + g.3 / 2.0, g.1]).collect();
        let n = (s0 / DS).floor() as usize + 1;
        let mut path = Self::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let sk = k as f64 * DS;
            while j + 1 < segs.len() && segs[j].2 + segs[j].3 < sk {
                j += 1;
            }
            let (p0, h, start, len) = segs[j];
            let w = ((sk - start) / len).clamp(0.0, 1.0);
            let (x, y) = (p0[0] + w * len * h.cos(), p0[1] + w * len * h.sin());
            let i = mid_heading
                .partition_point(|m| m[0] <= sk)
                .clamp(1, mid_heading.len().max(2) - 1);
            let curvature = match (mid_heading.get(i - 1), mid_heading.get(i)) {
                (Some(a), Some(b))
                    if sk > mid_heading[0][0] && sk < mid_heading[mid_heading.len() - 1][0] =>
                {
                    (b[1] - a[1]) / (b[0] - a[0])
                }
                _ => 0.0,
            };
            path.push(
                x,
                y,
                crate::speed_profile::interpolate(&mid_heading, sk),
                curvature,
            );
        }
        path
    }

    fn with_capacity(n: usize) -> Self {
        Self {
            ds: DS,
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            heading: Vec::with_capacity(n),
            curvature: Vec::with_capacity(n),
        }
    }

    fn push(&mut self, x: f64, y: f64, heading: f64, curvature: f64) {
        self.x.push(x);
        self.y.push(y);
        self.heading.push(heading);
        self.curvature.push(curvature);
    }

    /// Total arc length, m.
    pub fn length(&self) -> f64 {
        (self.x.len().saturating_sub(1)) as f64 * self.ds
    }

    /// The point at arc length `s`, clamped to [0, length] (linear interpolation).
    #[inline]
    pub fn at(&self, s: f64) -> PathPoint {
        let last = self.x.len().saturating_sub(1);
        let u = (s / self.ds).clamp(0.0, last as f64);
        // u ≥ 0 (or NaN, which casts to 0): truncation is the floor
        let i = (u as usize).min(last.saturating_sub(1));
        let w = if last == 0 { 0.0 } else { u - i as f64 };
        let j = (i + 1).min(last);
        let lerp = |v: &[f64]| v[i] + w * (v[j] - v[i]);
        PathPoint {
            s: u * self.ds,
            x: lerp(&self.x),
            y: lerp(&self.y),
            heading: lerp(&self.heading),
            curvature: lerp(&self.curvature),
        }
    }

    /// The sample in `lo..=hi` nearest to (x, y), the first of equals, and its squared
    /// distance. Four interleaved running minima (independent chains the CPU overlaps),
    /// merged so that the result is the sequential scan's.
    fn nearest_sample(&self, x: f64, y: f64, lo: usize, hi: usize) -> (f64, usize) {
        let d2 = |i: usize| (self.x[i] - x).powi(2) + (self.y[i] - y).powi(2);
        let mut lanes = [(f64::INFINITY, lo); 4];
        let mut i = lo;
        while i + 3 <= hi {
            for (l, lane) in lanes.iter_mut().enumerate() {
                let d = d2(i + l);
                if d < lane.0 {
                    *lane = (d, i + l);
                }
            }
            i += 4;
        }
        for j in i..=hi {
            let d = d2(j);
            if d < lanes[0].0 {
                lanes[0] = (d, j);
            }
        }
        lanes.into_iter().fold((f64::INFINITY, lo), |best, lane| {
            if lane.0 < best.0 || (lane.0 == best.0 && lane.1 < best.1) {
                lane
            } else {
                best
            }
        })
    }

    /// Nearest point to (x, y). With `s_hint` (e.g. last tick's s) only a window of ±20 m
    /// around it is searched, which keeps the call O(1) and never jumps to a distant branch
    /// of a path that crosses itself.
    pub fn project(&self, x: f64, y: f64, s_hint: Option<f64>) -> Projection {
        let n = self.x.len();
        let (lo, hi) = match s_hint {
            Some(s) => {
                let c = (s / self.ds).round().clamp(0.0, n as f64 - 1.0) as usize;
                let w = (20.0 / self.ds) as usize;
                (c.saturating_sub(w), (c + w).min(n - 1))
            }
            None => (0, n - 1),
        };
        let best = self.nearest_sample(x, y, lo, hi);
        // refine on the neighbouring segments
        let i = best.1;
        let mut s_best = i as f64 * self.ds;
        let mut d_best = best.0;
        for (a, b) in [(i.saturating_sub(1), i), (i, (i + 1).min(n - 1))] {
            if a == b {
                continue;
            }
            let (ex, ey) = (self.x[b] - self.x[a], self.y[b] - self.y[a]);
            let len2 = ex * ex + ey * ey;
            let t = (((x - self.x[a]) * ex + (y - self.y[a]) * ey) / len2).clamp(0.0, 1.0);
            let (px, py) = (self.x[a] + t * ex, self.y[a] + t * ey);
            let d = (px - x).powi(2) + (py - y).powi(2);
            if d < d_best {
                d_best = d;
                s_best = (a as f64 + t) * self.ds;
            }
        }
        let point = self.at(s_best);
        let (sin, cos) = point.heading.sin_cos();
        let lateral = -(x - point.x) * sin + (y - point.y) * cos;
        Projection {
            point,
            lateral_error_m: lateral,
        }
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w - two_pi
    } else {
        w
    }
}

#[cfg(test)]
mod tests;
