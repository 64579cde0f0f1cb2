//! Open-loop input profiles for `ddev open-loop`: a steering and a wheel-torque time history.
//!
//! Spec strings (t in s, values in rad or N m):
//! - `const:V`
//! - `step:V[@T0]` — 0 before T0 (default 0), V from T0;
//! - `sine:AMP:FREQ_HZ[@T0]` — AMP·sin(2π f (t − T0)) from T0;
//! - `ramp:RATE[:LIMIT][@T0]` — RATE·(t − T0) from T0, saturated at ±LIMIT;
//! - `csv:FILE` — columns `t` and one value (or four, FL FR RL RR, for torque), linearly
//!   interpolated and held beyond the ends; a header row is allowed.
//!
//! A scalar torque profile applies the same torque to all four wheels.

use std::path::Path;

/// The largest profile CSV read (a row per sample: hours at 100 Hz fit).
const MAX_PROFILE_BYTES: u64 = 256 << 20;

/// Why a profile spec could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error(
        "profile `{spec}`: {reason} (forms: const:V, step:V[@T0], sine:AMP:FREQ_HZ[@T0], ramp:RATE[:LIMIT][@T0], csv:FILE)"
    )]
    Syntax { spec: String, reason: String },
    #[error("{file}: {reason}")]
    Csv { file: String, reason: String },
}

/// A time profile of one value or of four per-wheel values.
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    Const(f64),
    Step {
        value: f64,
        t0: f64,
    },
    Sine {
        amplitude: f64,
        freq_hz: f64,
        t0: f64,
    },
    Ramp {
        rate: f64,
        limit: f64,
        t0: f64,
    },
    /// Rows of [t, v_FL, v_FR, v_RL, v_RR] sorted by t.
    Table(Vec<[f64; 5]>),
}

impl Profile {
    /// Parse a spec string (see the module doc).
    pub fn parse(spec: &str) -> Result<Self, ProfileError> {
        let err = |reason: &str| ProfileError::Syntax {
            spec: spec.to_string(),
            reason: reason.to_string(),
        };
        let (kind, rest) = spec.split_once(':').ok_or_else(|| err("missing `kind:`"))?;
        if kind == "csv" {
            return Self::from_csv(Path::new(rest));
        }
        let (body, t0) = match rest.split_once('@') {
            Some((b, t)) => (
                b,
                t.parse::<f64>()
                    .map_err(|_| err("start time after @ is not a number"))?,
            ),
            None => (rest, 0.0),
        };
        let nums: Vec<f64> = body
            .split(':')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| err("values must be numbers"))?;
        if nums.iter().any(|v| !v.is_finite()) || !t0.is_finite() || t0 < 0.0 {
            return Err(err("values must be finite and T0 >= 0"));
        }
        let p = match (kind, nums.as_slice()) {
            ("const", [v]) => Profile::Const(*v),
            ("step", [v]) => Profile::Step { value: *v, t0 },
            ("sine", [a, f]) if *f > 0.0 => Profile::Sine {
                amplitude: *a,
                freq_hz: *f,
                t0,
            },
            ("sine", [_, _]) => return Err(err("frequency must be > 0")),
            ("ramp", [r]) => Profile::Ramp {
                rate: *r,
                limit: f64::INFINITY,
                t0,
            },
            ("ramp", [r, l]) if *l > 0.0 => Profile::Ramp {
                rate: *r,
                limit: *l,
                t0,
            },
            ("const" | "step" | "sine" | "ramp", _) => return Err(err("wrong number of values")),
            _ => return Err(err("unknown kind")),
        };
        Ok(p)
    }

    fn from_csv(file: &Path) -> Result<Self, ProfileError> {
        let name = file.display().to_string();
        let fail = |reason: String| ProfileError::Csv {
            file: name.clone(),
            reason,
        };
        let text = ddev_vehicle::config::bounded::read_text(file, MAX_PROFILE_BYTES)
            .map_err(|e| fail(e.to_string()))?;
        let mut rows: Vec<[f64; 5]> = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let cells: Result<Vec<f64>, _> =
                line.split(',').map(|c| c.trim().parse::<f64>()).collect();
            let cells = match cells {
                Ok(c) => c,
                Err(_) if rows.is_empty() && i == 0 => continue, // header row
                Err(_) => return Err(fail(format!("line {}: not a number", i + 1))),
            };
            let row = match cells.as_slice() {
                [t, v] => [*t, *v, *v, *v, *v],
                [t, a, b, c, d] => [*t, *a, *b, *c, *d],
                _ => {
                    return Err(fail(format!(
                        "line {}: expected t,value or t,FL,FR,RL,RR",
                        i + 1
                    )));
                }
            };
            if row.iter().any(|v| !v.is_finite()) {
                return Err(fail(format!("line {}: values must be finite", i + 1)));
            }
            if rows.last().is_some_and(|last| row[0] <= last[0]) {
                return Err(fail(format!("line {}: t must increase", i + 1)));
            }
            rows.push(row);
        }
        if rows.is_empty() {
            return Err(fail("no data rows".into()));
        }
        Ok(Profile::Table(rows))
    }

    /// The four values at time `t` (scalar profiles broadcast).
    pub fn at(&self, t: f64) -> [f64; 4] {
        let v = match self {
            Profile::Const(v) => *v,
            Profile::Step { value, t0 } => {
                if t >= *t0 {
                    *value
                } else {
                    0.0
                }
            }
            Profile::Sine {
                amplitude,
                freq_hz,
                t0,
            } => {
                if t >= *t0 {
                    amplitude * (2.0 * std::f64::consts::PI * freq_hz * (t - t0)).sin()
                } else {
                    0.0
                }
            }
            Profile::Ramp { rate, limit, t0 } => (rate * (t - t0).max(0.0)).clamp(-limit, *limit),
            Profile::Table(rows) => return table_at(rows, t),
        };
        [v; 4]
    }
}

fn table_at(rows: &[[f64; 5]], t: f64) -> [f64; 4] {
    let pick = |r: &[f64; 5]| [r[1], r[2], r[3], r[4]];
    let i = rows.partition_point(|r| r[0] <= t);
    match (i.checked_sub(1).and_then(|k| rows.get(k)), rows.get(i)) {
        (Some(a), Some(b)) => {
            let w = (t - a[0]) / (b[0] - a[0]);
            let (pa, pb) = (pick(a), pick(b));
            [0, 1, 2, 3].map(|k| pa[k] + w * (pb[k] - pa[k]))
        }
        (Some(a), None) => pick(a),
        (None, Some(b)) => pick(b),
        (None, None) => [0.0; 4],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_evaluate() {
        assert_eq!(Profile::parse("const:2.5").unwrap().at(9.0), [2.5; 4]);
        let s = Profile::parse("step:0.01@1.0").unwrap();
        assert_eq!(s.at(0.99)[0], 0.0);
        assert_eq!(s.at(1.0)[0], 0.01);
        let sine = Profile::parse("sine:0.02:0.5@2").unwrap();
        assert_eq!(sine.at(1.0)[0], 0.0);
        assert!((sine.at(2.5)[0] - 0.02).abs() < 1e-15);
        let ramp = Profile::parse("ramp:100:250").unwrap();
        assert_eq!(ramp.at(1.0)[0], 100.0);
        assert_eq!(ramp.at(10.0)[0], 250.0);
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        for (spec, want) in [
            ("steer", "missing `kind:`"),
            ("wobble:1", "unknown kind"),
            ("step:abc", "numbers"),
            ("sine:0.1", "wrong number"),
            ("sine:0.1:0", "frequency"),
            ("step:1@-2", "T0 >= 0"),
            ("const:NaN", "finite"),
        ] {
            let e = Profile::parse(spec).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains(spec), "{spec}: {e}");
        }
    }

    #[test]
    fn csv_profiles_interpolate_per_wheel() {
        let dir = std::env::temp_dir().join(format!("ddev-profile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("torque.csv");
        std::fs::write(&f, "t,fl,fr,rl,rr\n0,0,0,0,0\n1,100,200,300,400\n").unwrap();
        let p = Profile::parse(&format!("csv:{}", f.display())).unwrap();
        assert_eq!(p.at(0.5), [50.0, 100.0, 150.0, 200.0]);
        assert_eq!(p.at(5.0), [100.0, 200.0, 300.0, 400.0]);
        std::fs::write(&f, "t,v\n0,1\n0,2\n").unwrap();
        let e = Profile::parse(&format!("csv:{}", f.display()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3") && e.contains("increase"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
