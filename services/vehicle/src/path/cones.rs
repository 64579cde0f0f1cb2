//! ISO 3888 cones and the cone-strike score of a run.
//!
//! Cones stand on both edges of each gate (the entry lane, the offset lane, the exit lane): at
//! the gate's start and end and evenly between, at most [`MAX_CONE_SPACING_M`] apart (the
//! figures of ISO 3888-1 and -2 show the lanes so marked; the standards count a run that
//! displaces a cone as failed). A cone is a point on the edge; a strike is the vehicle's body
//! (its footprint rectangle, from [`Footprint`]) over that point at a sample of the run. At
//! 10 ms samples the body moves at most 0.3 m (110 km/h) between two, far less than its 4.7 m
//! length, so a cone the body passes over is seen.

use super::shapes::Gate;
use crate::VehicleParams;

/// Largest distance between two cones along a gate's edge, m.
pub const MAX_CONE_SPACING_M: f64 = 3.0;

/// Which edge of its gate a cone marks (looking along +X).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Side {
    Left,
    Right,
}

/// One cone: where it stands, and which gate (0 entry, 1 offset lane, 2 exit) and edge.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Cone {
    pub x_m: f64,
    pub y_m: f64,
    pub gate: usize,
    pub side: Side,
}

impl std::fmt::Display for Cone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let gate = ["entry", "offset", "exit"]
            .get(self.gate)
            .unwrap_or(&"gate");
        let side = match self.side {
            Side::Left => "left",
            Side::Right => "right",
        };
        write!(
            f,
            "{gate} gate, {side} edge, X = {:.2} m, Y = {:.2} m",
            self.x_m, self.y_m
        )
    }
}

/// The cones of a course: each gate's left edge, then its right edge, in order of X.
pub fn gate_cones(gates: &[Gate]) -> Vec<Cone> {
    let mut cones = Vec::new();
    for (g, gate) in gates.iter().enumerate() {
        let len = gate.x_end - gate.x_start;
        let gaps = (len / MAX_CONE_SPACING_M).ceil().max(1.0) as usize;
        for (side, y_m) in [(Side::Left, gate.y_left), (Side::Right, gate.y_right)] {
            for k in 0..=gaps {
                cones.push(Cone {
                    x_m: gate.x_start + len * k as f64 / gaps as f64,
                    y_m,
                    gate: g,
                    side,
                });
            }
        }
    }
    cones
}

/// The body's outline about the CG: a rectangle `front_m` ahead, `rear_m` behind and
/// `half_width_m` to each side, turned with the yaw angle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Footprint {
    pub front_m: f64,
    pub rear_m: f64,
    pub half_width_m: f64,
}

impl Footprint {
    /// The body of `params` (`[chassis]` body_length_m, body_width_m, front_overhang_m).
    pub fn of(params: &VehicleParams) -> Self {
        let c = &params.chassis;
        let front_m = c.cg_to_front_axle_m + c.front_overhang_m;
        Self {
            front_m,
            rear_m: c.body_length_m - front_m,
            half_width_m: c.body_width_m / 2.0,
        }
    }

    /// Whether the point (`px`, `py`) lies on or under the body with its CG at (`x`, `y`)
    /// and heading `yaw`.
    pub fn covers(&self, x: f64, y: f64, yaw: f64, px: f64, py: f64) -> bool {
        let (s, c) = yaw.sin_cos();
        let (dx, dy) = (px - x, py - y);
        let along = dx * c + dy * s;
        let across = -dx * s + dy * c;
        along <= self.front_m && along >= -self.rear_m && across.abs() <= self.half_width_m
    }
}

/// A run's cone strikes so far: feed it the poses in time order. A run that drives past a
/// gate outside its lane (the CG beyond the gate's edges within its length) strikes no cone
/// of it but fails too: it missed the gate.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ConeScore {
    footprint: Footprint,
    gates: Vec<Gate>,
    cones: Vec<Cone>,
    /// When each cone was first struck, s.
    struck_at: Vec<Option<f64>>,
    missed: Vec<bool>,
}

/// A cone struck, and when first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strike {
    pub cone: Cone,
    pub t_s: f64,
}

impl ConeScore {
    /// The score of a course of `gates` and their [`gate_cones`].
    pub fn new(footprint: Footprint, gates: &[Gate]) -> Self {
        let cones = gate_cones(gates);
        Self {
            footprint,
            gates: gates.to_vec(),
            struck_at: vec![None; cones.len()],
            cones,
            missed: vec![false; gates.len()],
        }
    }

    /// The body at (`x`, `y`, `yaw`) at time `t_s`; a cone counts once, at its first strike.
    pub fn observe(&mut self, t_s: f64, x: f64, y: f64, yaw: f64) {
        for (gate, missed) in self.gates.iter().zip(self.missed.iter_mut()) {
            let within = x >= gate.x_start && x <= gate.x_end;
            if within && !(y >= gate.y_right && y <= gate.y_left) {
                *missed = true;
            }
        }
        // only cones within reach of the body (its diagonal) can be under it
        let reach = self.footprint.front_m.max(self.footprint.rear_m) + self.footprint.half_width_m;
        for (cone, at) in self.cones.iter().zip(self.struck_at.iter_mut()) {
            if at.is_none()
                && (cone.x_m - x).abs() <= reach
                && self.footprint.covers(x, y, yaw, cone.x_m, cone.y_m)
            {
                *at = Some(t_s);
            }
        }
    }

    /// The cones struck, in the order of the course.
    pub fn strikes(&self) -> Vec<Strike> {
        self.cones
            .iter()
            .zip(&self.struck_at)
            .filter_map(|(cone, at)| at.map(|t_s| Strike { cone: *cone, t_s }))
            .collect()
    }

    /// The gates (0 entry, 1 offset, 2 exit) passed with the CG outside the lane.
    pub fn missed_gates(&self) -> Vec<usize> {
        (0..self.gates.len()).filter(|&g| self.missed[g]).collect()
    }

    /// No cone struck and no gate missed: the run passes.
    pub fn passed(&self) -> bool {
        self.struck_at.iter().all(Option::is_none) && !self.missed.contains(&true)
    }

    pub fn cones(&self) -> &[Cone] {
        &self.cones
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::shapes::{iso3888_1_gates, iso3888_2_gates};

    /// A course of three straight gates 3 m wide, the middle one 3 m to the left.
    fn course() -> [Gate; 3] {
        let gate = |x0: f64, y0: f64| Gate {
            x_start: x0,
            x_end: x0 + 12.0,
            y_right: y0 - 1.5,
            y_left: y0 + 1.5,
        };
        [gate(0.0, 0.0), gate(30.0, 3.0), gate(60.0, 0.0)]
    }

    fn car() -> Footprint {
        Footprint {
            front_m: 2.2,
            rear_m: 2.5,
            half_width_m: 0.9,
        }
    }

    /// Along the entry lane (Y = 0), over to the offset lane (Y = 3) between `from` and `to`
    /// m, back between 46 and 56 m to `exit_y` and on to 80 m.
    fn lane_change(from: f64, to: f64, exit_y: f64) -> [(f64, f64); 6] {
        [
            (-10.0, 0.0),
            (from, 0.0),
            (to, 3.0),
            (46.0, 3.0),
            (56.0, exit_y),
            (80.0, exit_y),
        ]
    }

    /// Drive a polyline of (X, Y) points at 0.1 m spacing, heading along it.
    fn drive(score: &mut ConeScore, points: &[(f64, f64)]) {
        let mut t = 0.0;
        for w in points.windows(2) {
            let ((x0, y0), (x1, y1)) = (w[0], w[1]);
            let n = (((x1 - x0).hypot(y1 - y0)) / 0.1).ceil() as usize;
            let yaw = (y1 - y0).atan2(x1 - x0);
            for k in 0..n {
                let f = k as f64 / n as f64;
                score.observe(t, x0 + f * (x1 - x0), y0 + f * (y1 - y0), yaw);
                t += 0.01;
            }
        }
    }

    #[test]
    fn cones_mark_both_edges_of_every_gate_at_most_3_m_apart() {
        let cones = gate_cones(&course());
        // 12 m gates: 4 gaps of 3 m, 5 cones per edge, 2 edges, 3 gates
        assert_eq!(cones.len(), 30);
        assert_eq!(cones[0].x_m, 0.0);
        assert_eq!(cones[4].x_m, 12.0);
        assert!(
            cones
                .iter()
                .filter(|c| c.gate == 1)
                .all(|c| c.y_m == 4.5 || c.y_m == 1.5)
        );
        for gates in [iso3888_1_gates(1.8), iso3888_2_gates(1.8)] {
            let cones = gate_cones(&gates);
            for pair in cones.windows(2) {
                if pair[0].gate == pair[1].gate && pair[0].side == pair[1].side {
                    let gap = pair[1].x_m - pair[0].x_m;
                    assert!(gap > 0.0 && gap <= MAX_CONE_SPACING_M + 1e-12, "{gap}");
                }
            }
        }
    }

    #[test]
    fn the_footprint_covers_what_is_under_the_body_only() {
        let f = car();
        assert!(f.covers(0.0, 0.0, 0.0, 2.2, 0.9));
        assert!(f.covers(0.0, 0.0, 0.0, -2.5, -0.9));
        assert!(!f.covers(0.0, 0.0, 0.0, 2.3, 0.0));
        assert!(!f.covers(0.0, 0.0, 0.0, 0.0, 0.95));
        // turned by 90 degrees: the length now lies along Y
        let q = std::f64::consts::FRAC_PI_2;
        assert!(f.covers(0.0, 0.0, q, 0.0, 2.1));
        assert!(!f.covers(0.0, 0.0, q, 2.1, 0.0));
    }

    #[test]
    fn a_path_through_the_gates_passes() {
        let mut s = ConeScore::new(car(), &course());
        // straight through each gate's centre, lane changes between gates
        drive(&mut s, &lane_change(14.0, 26.0, 0.0));
        assert!(s.passed(), "{:?} {:?}", s.strikes(), s.missed_gates());
    }

    #[test]
    fn a_path_clipping_a_cone_fails_and_names_it() {
        let mut s = ConeScore::new(car(), &course());
        // the lane change comes late (22..32 m instead of 14..26 m): the body's right side
        // clips the offset gate's first right-edge cone (X = 30, Y = 1.5), and only that one
        drive(&mut s, &lane_change(22.0, 32.0, 0.0));
        let strikes = s.strikes();
        assert!(!s.passed());
        assert_eq!(strikes.len(), 1, "{strikes:?}");
        let c = strikes[0].cone;
        assert_eq!((c.gate, c.side, c.x_m, c.y_m), (1, Side::Right, 30.0, 1.5));
        assert_eq!(
            c.to_string(),
            "offset gate, right edge, X = 30.00 m, Y = 1.50 m"
        );
    }

    #[test]
    fn a_path_beside_the_course_or_off_its_centre_is_scored_by_the_cones_it_touches() {
        // straight on at Y = 0 the body (0.9 m to each side) passes beside the offset gate,
        // whose nearest cones stand at Y = 1.5: nothing struck, but the gate is missed
        let mut s = ConeScore::new(car(), &course());
        drive(&mut s, &[(-10.0, 0.0), (80.0, 0.0)]);
        assert!(s.strikes().is_empty());
        assert_eq!(s.missed_gates(), vec![1]);
        assert!(!s.passed());
        // 0.7 m left of the exit gate's centre: its left edge (Y = 1.5) is under the body,
        // every cone of it, each counted once
        let mut s = ConeScore::new(car(), &course());
        drive(&mut s, &lane_change(14.0, 26.0, 0.7));
        let named: Vec<_> = s
            .strikes()
            .iter()
            .map(|k| (k.cone.gate, k.cone.side))
            .collect();
        assert_eq!(named, vec![(2, Side::Left); 5]);
    }
}
