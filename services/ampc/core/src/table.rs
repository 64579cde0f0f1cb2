//! The AMPC lookup tables: speed → (N_p, Q_y, R_Δδ) (Fig. 4 of the paper), linear
//! interpolation, held outside the first and last points, N_p ≤ 75 and Q_y ≥ 2 enforced.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate};

/// Upper bound on the prediction horizon (paper: 75).
pub const NP_MAX: usize = 75;
/// Lower bound on Q_y (paper: 2).
pub const QY_MIN: f64 = 2.0;

/// The weights and horizon of one MPC step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpcParams {
    pub np: usize,
    pub q_y: f64,
    pub r_delta: f64,
}

/// One table point: `[speed_kmh, np, q_y, r_delta]`.
pub type TablePoint = [f64; 4];

/// `[table]` of an AMPC controller file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmpcTable {
    /// Rows `[speed_kmh, Np, Qy, R_delta]`, speed strictly increasing.
    pub points: Vec<TablePoint>,
}

impl AmpcTable {
    /// Parameters at speed `vx_mps`.
    pub fn lookup(&self, vx_mps: f64) -> MpcParams {
        Self::lookup_in(&self.points, vx_mps)
    }

    /// [`AmpcTable::lookup`] on rows held elsewhere (the step's schedule: no copy, no
    /// allocation).
    pub fn lookup_in(pts: &[TablePoint], vx_mps: f64) -> MpcParams {
        let kmh = vx_mps * 3.6;
        let row = match pts {
            [] => [0.0, 1.0, QY_MIN, 1.0],
            [only] => *only,
            [first, .., last] if kmh <= first[0] => *first,
            [.., last] if kmh >= last[0] => *last,
            _ => {
                let i = pts.partition_point(|p| p[0] <= kmh).clamp(1, pts.len() - 1);
                let (a, b) = (pts[i - 1], pts[i]);
                // a stated point is returned exactly, whatever km/h ↔ m/s rounding did
                let w = match (kmh - a[0]) / (b[0] - a[0]) {
                    w if w < 1e-9 => 0.0,
                    w if w > 1.0 - 1e-9 => 1.0,
                    w => w,
                };
                let lerp = |k: usize| {
                    if w == 1.0 {
                        b[k]
                    } else {
                        a[k] + w * (b[k] - a[k])
                    }
                };
                [kmh, lerp(1), lerp(2), lerp(3)]
            }
        };
        MpcParams {
            np: (row[1].round() as usize).clamp(1, NP_MAX),
            q_y: row[2].max(QY_MIN),
            r_delta: row[3],
        }
    }
}

impl Validate for AmpcTable {
    fn validate(&self) -> Result<(), FieldError> {
        if self.points.is_empty() {
            return Err(FieldError::new(
                "points",
                "[]",
                "allowed: at least one [speed_kmh, Np, Qy, R_delta]",
            ));
        }
        for (i, p) in self.points.iter().enumerate() {
            let field = format!("points[{i}]");
            if p.iter().any(|v| !v.is_finite()) {
                return Err(FieldError::new(
                    field,
                    format!("{p:?}"),
                    "allowed: finite numbers",
                ));
            }
            if !(0.0..=300.0).contains(&p[0]) {
                return Err(FieldError::new(field, p[0], "speed_kmh allowed: [0, 300]"));
            }
            if p[1] < 1.0 || p[1] > NP_MAX as f64 || p[1].fract() != 0.0 {
                return Err(FieldError::new(
                    field,
                    p[1],
                    format!("Np allowed: an integer in [1, {NP_MAX}]"),
                ));
            }
            if p[2] < QY_MIN {
                return Err(FieldError::new(
                    field,
                    p[2],
                    format!("Qy allowed: >= {QY_MIN}"),
                ));
            }
            if p[3] <= 0.0 {
                return Err(FieldError::new(field, p[3], "R_delta allowed: > 0"));
            }
            if i > 0 && p[0] <= self.points[i - 1][0] {
                return Err(FieldError::new(
                    field,
                    p[0],
                    format!(
                        "allowed: speeds strictly increasing (previous {} km/h)",
                        self.points[i - 1][0]
                    ),
                ));
            }
        }
        Ok(())
    }
}
