//! Target speed of a scenario: constant, or piecewise-linear in distance or in time.

use serde::Deserialize;

use crate::config::{FieldError, Validate, check_range};

/// `[speed]` of a scenario. Speeds in km/h as the paper states them.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SpeedProfile {
    Constant {
        speed_kmh: f64,
    },
    /// `points = [[distance_m, speed_kmh], …]`, distance increasing; held beyond the ends.
    PiecewiseDistance {
        points: Vec<[f64; 2]>,
    },
    /// `points = [[time_s, speed_kmh], …]`, time increasing; held beyond the ends.
    PiecewiseTime {
        points: Vec<[f64; 2]>,
    },
    /// ISO 3888-2's entry: `speed_kmh` held up to `from_m` of travel (the entry gate's end),
    /// then the accelerator released — no drive force, the vehicle coasts (the yaw moment
    /// still acts: a stability function, as an ESC's braking).
    CoastFrom {
        speed_kmh: f64,
        from_m: f64,
    },
}

impl SpeedProfile {
    /// Target speed in m/s at travelled distance `s_m` and time `t_s`.
    pub fn target_mps(&self, s_m: f64, t_s: f64) -> f64 {
        let kmh = match self {
            SpeedProfile::Constant { speed_kmh } => *speed_kmh,
            SpeedProfile::PiecewiseDistance { points } => interpolate(points, s_m),
            SpeedProfile::PiecewiseTime { points } => interpolate(points, t_s),
            SpeedProfile::CoastFrom { speed_kmh, .. } => *speed_kmh,
        };
        kmh / 3.6
    }

    /// Whether the accelerator is released at travelled distance `s_m` (no drive force).
    pub fn coasting(&self, s_m: f64) -> bool {
        matches!(self, SpeedProfile::CoastFrom { from_m, .. } if s_m >= *from_m)
    }

    /// Target speed and its rate of change (forward difference over `h` seconds, advancing the
    /// distance at `vx`), m/s and m/s²: what the speed controller tracks and feeds forward.
    pub fn target_and_accel(&self, s_m: f64, t_s: f64, vx: f64, h: f64) -> (f64, f64) {
        let v = self.target_mps(s_m, t_s);
        let ahead = self.target_mps(s_m + vx.max(0.0) * h, t_s + h);
        (v, (ahead - v) / h)
    }

    /// Highest speed the profile asks for, m/s.
    pub fn max_mps(&self) -> f64 {
        match self {
            SpeedProfile::Constant { speed_kmh } | SpeedProfile::CoastFrom { speed_kmh, .. } => {
                *speed_kmh / 3.6
            }
            SpeedProfile::PiecewiseDistance { points } | SpeedProfile::PiecewiseTime { points } => {
                points.iter().map(|p| p[1]).fold(0.0, f64::max) / 3.6
            }
        }
    }
}

/// Linear interpolation in a table sorted by its first column, clamped at both ends.
pub fn interpolate(points: &[[f64; 2]], x: f64) -> f64 {
    match points {
        [] => 0.0,
        [only] => only[1],
        [first, .., last] => {
            if x <= first[0] {
                return first[1];
            }
            if x >= last[0] {
                return last[1];
            }
            let i = points
                .partition_point(|p| p[0] <= x)
                .clamp(1, points.len() - 1);
            let (a, b) = (points[i - 1], points[i]);
            a[1] + (x - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
        }
    }
}

impl Validate for SpeedProfile {
    fn validate(&self) -> Result<(), FieldError> {
        match self {
            SpeedProfile::Constant { speed_kmh } => {
                check_range("speed_kmh", *speed_kmh, 0.0, 300.0)
            }
            SpeedProfile::CoastFrom { speed_kmh, from_m } => {
                check_range("speed_kmh", *speed_kmh, 0.0, 300.0)?;
                check_range("from_m", *from_m, 0.0, 1.0e5)
            }
            SpeedProfile::PiecewiseDistance { points } | SpeedProfile::PiecewiseTime { points } => {
                if points.is_empty() {
                    return Err(FieldError::new("points", "[]", "allowed: at least 1 point"));
                }
                for w in points.windows(2) {
                    if w[1][0].partial_cmp(&w[0][0]) != Some(std::cmp::Ordering::Greater) {
                        return Err(FieldError::new(
                            "points",
                            format!("{} after {}", w[1][0], w[0][0]),
                            "allowed: strictly increasing first column",
                        ));
                    }
                }
                points
                    .iter()
                    .try_for_each(|p| check_range("points (speed_kmh)", p[1], 0.0, 300.0))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_coasting_profile_releases_the_accelerator_at_its_distance() {
        let p = SpeedProfile::CoastFrom {
            speed_kmh: 60.0,
            from_m: 12.0,
        };
        assert!(!p.coasting(11.99));
        assert!(p.coasting(12.0));
        assert!(!SpeedProfile::Constant { speed_kmh: 60.0 }.coasting(1e3));
        assert_eq!(p.max_mps(), 60.0 / 3.6);
        let bad = SpeedProfile::CoastFrom {
            speed_kmh: 60.0,
            from_m: f64::NAN,
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn piecewise_profiles_interpolate_and_hold() {
        let p = SpeedProfile::PiecewiseDistance {
            points: vec![[0.0, 5.0], [60.0, 65.0]],
        };
        assert_eq!(p.target_mps(-1.0, 0.0), 5.0 / 3.6);
        assert!((p.target_mps(30.0, 99.0) - 35.0 / 3.6).abs() < 1e-12);
        assert_eq!(p.target_mps(1e3, 0.0), 65.0 / 3.6);
        let t = SpeedProfile::PiecewiseTime {
            points: vec![[0.0, 0.0], [10.0, 36.0], [20.0, 36.0]],
        };
        assert!((t.target_mps(0.0, 5.0) - 5.0).abs() < 1e-12);
        assert_eq!(t.max_mps(), 10.0);
    }

    #[test]
    fn bad_profiles_are_refused() {
        assert!(
            SpeedProfile::Constant { speed_kmh: -3.0 }
                .validate()
                .is_err()
        );
        let e = SpeedProfile::PiecewiseTime {
            points: vec![[0.0, 5.0], [0.0, 10.0]],
        }
        .validate()
        .unwrap_err();
        assert!(e.allowed.contains("increasing"));
        assert!(
            SpeedProfile::PiecewiseTime { points: vec![] }
                .validate()
                .is_err()
        );
    }
}
