//! Road friction: uniform, by region along the travelled distance, or split left/right.

use serde::Deserialize;

use crate::config::{FieldError, Validate, check_positive, check_range};

/// Highest friction coefficient accepted (dry racing asphalt is about 1.2).
pub const MU_MAX: f64 = 1.5;

/// `[friction]` of a scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Friction {
    Uniform {
        mu: f64,
    },
    /// `default_mu` everywhere except in `regions` of travelled distance.
    Regions {
        default_mu: f64,
        regions: Vec<FrictionRegion>,
    },
    /// Left wheels (FL, RL) on `left_mu`, right wheels on `right_mu` (μ-split).
    Split {
        left_mu: f64,
        right_mu: f64,
    },
}

/// A stretch [from_m, to_m) of travelled distance with its own μ.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionRegion {
    pub from_m: f64,
    pub to_m: f64,
    pub mu: f64,
}

impl Friction {
    /// μ under each wheel (FL, FR, RL, RR) after `distance_m` travelled.
    pub fn wheel_mu(&self, distance_m: f64) -> [f64; 4] {
        match self {
            Friction::Uniform { mu } => [*mu; 4],
            Friction::Regions {
                default_mu,
                regions,
            } => {
                let mu = regions
                    .iter()
                    .find(|r| distance_m >= r.from_m && distance_m < r.to_m)
                    .map_or(*default_mu, |r| r.mu);
                [mu; 4]
            }
            Friction::Split { left_mu, right_mu } => [*left_mu, *right_mu, *left_mu, *right_mu],
        }
    }

    /// The friction the controllers are told (the paper's controllers know μ): the lowest
    /// under any wheel at `distance_m`.
    pub fn nominal_mu(&self, distance_m: f64) -> f64 {
        self.wheel_mu(distance_m)
            .into_iter()
            .fold(f64::INFINITY, f64::min)
    }
}

impl Validate for Friction {
    fn validate(&self) -> Result<(), FieldError> {
        let mu = |f: &str, v: f64| check_positive(f, v, MU_MAX);
        match self {
            Friction::Uniform { mu: m } => mu("mu", *m),
            Friction::Regions {
                default_mu,
                regions,
            } => {
                mu("default_mu", *default_mu)?;
                for r in regions {
                    mu("regions.mu", r.mu)?;
                    check_range("regions.from_m", r.from_m, 0.0, 1.0e6)?;
                    if r.to_m.partial_cmp(&r.from_m) != Some(std::cmp::Ordering::Greater) {
                        return Err(FieldError::new(
                            "regions.to_m",
                            r.to_m,
                            format!("allowed: > from_m ({})", r.from_m),
                        ));
                    }
                }
                Ok(())
            }
            Friction::Split { left_mu, right_mu } => {
                mu("left_mu", *left_mu)?;
                mu("right_mu", *right_mu)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_by_kind() {
        assert_eq!(Friction::Uniform { mu: 0.6 }.wheel_mu(10.0), [0.6; 4]);
        let r = Friction::Regions {
            default_mu: 0.9,
            regions: vec![FrictionRegion {
                from_m: 50.0,
                to_m: 80.0,
                mu: 0.3,
            }],
        };
        assert_eq!(r.wheel_mu(49.9), [0.9; 4]);
        assert_eq!(r.wheel_mu(50.0), [0.3; 4]);
        assert_eq!(r.wheel_mu(80.0), [0.9; 4]);
        let s = Friction::Split {
            left_mu: 0.8,
            right_mu: 0.2,
        };
        assert_eq!(s.wheel_mu(0.0), [0.8, 0.2, 0.8, 0.2]);
        assert_eq!(s.nominal_mu(0.0), 0.2);
    }

    #[test]
    fn bad_friction_is_refused() {
        assert_eq!(
            Friction::Uniform { mu: 0.0 }.validate().unwrap_err().field,
            "mu"
        );
        assert!(Friction::Uniform { mu: -0.5 }.validate().is_err());
        let r = Friction::Regions {
            default_mu: 0.9,
            regions: vec![FrictionRegion {
                from_m: 50.0,
                to_m: 40.0,
                mu: 0.3,
            }],
        };
        assert_eq!(r.validate().unwrap_err().field, "regions.to_m");
    }
}
