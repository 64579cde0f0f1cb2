//! `configs/experiments/<name>.toml`: the variants of one scenario, the paper's columns and
//! ΔRMS rows, checked on load; and each variant's closed-loop set-up.

use std::path::{Path, PathBuf};

use ddev_ampc::Schedule;
use ddev_sim::{SimSetup, Summary};
use ddev_vehicle::config::{FieldError, Validate, check_range};
use serde::Deserialize;

/// A metric of [`Summary`] as the paper's tables name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    LateralError,
    YawRate,
    Sideslip,
    YawRateError,
}

impl Metric {
    pub fn value(self, s: &Summary) -> f64 {
        match self {
            Metric::LateralError => s.rms_lateral_error_m,
            Metric::YawRate => s.rms_yaw_rate_degps,
            Metric::Sideslip => s.rms_beta_deg,
            Metric::YawRateError => s.rms_yaw_rate_error_degps,
        }
    }
    pub fn header(self) -> &'static str {
        match self {
            Metric::LateralError => "lateral error ΔY (m)",
            Metric::YawRate => "yaw rate (deg/s)",
            Metric::Sideslip => "sideslip (deg)",
            Metric::YawRateError => "yaw-rate error (deg/s)",
        }
    }
}

/// `[[variant]]`: one controller configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub label: String,
    /// MPC config, relative to the experiment file.
    pub mpc: PathBuf,
    #[serde(default)]
    pub dyc: bool,
    /// Overrides of a fixed-parameter MPC (the section 4.1 sweeps).
    pub np: Option<usize>,
    pub q_y: Option<f64>,
    pub r_delta: Option<f64>,
    /// The paper's RMS values for this variant, in the order of `columns`.
    pub paper: Option<Vec<f64>>,
    /// Allocator config, relative to the experiment file (default: the embedded one).
    pub allocator: Option<PathBuf>,
    /// Actuator faults of this variant, added to the scenario's (`[[variant.faults]]`).
    #[serde(default)]
    pub faults: Vec<ddev_plant::FaultSpec>,
    /// The controllers' state: `plant` (ground truth, default) or `estimator`.
    #[serde(default)]
    pub state: ddev_vehicle::StateSource,
    /// Whether the steering-failure fallback may engage (default: as configs/controllers/
    /// dyc.toml says; `false` shows what the vehicle does without it).
    pub steering_fallback: Option<bool>,
    /// A plant unlike the controllers' model (the robustness table): its mass, yaw inertia
    /// and cornering stiffness as multiples of `configs/vehicle/paper.toml`'s, in [0.5, 2].
    pub plant_mass_scale: Option<f64>,
    pub plant_yaw_inertia_scale: Option<f64>,
    pub plant_cornering_scale: Option<f64>,
    /// The road of this variant (default: the scenario's), e.g. `{ kind = "uniform", mu = 0.45 }`.
    pub road: Option<ddev_plant::Friction>,
    /// The road μ the controllers assume (default: the road's own).
    pub assumed_mu: Option<f64>,
    /// The controllers' μ from the friction filter, starting at the assumed μ (default: no).
    #[serde(default)]
    pub estimate_mu: bool,
}

/// `[[delta]]`: a ΔRMS row, (RMS_other − RMS_first)/RMS_other·100 (positive: `first` better).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Delta {
    pub first: String,
    pub other: String,
    /// The paper's ΔRMS %, in the order of `columns`.
    pub paper: Option<Vec<f64>>,
}

/// `configs/experiments/<name>.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: String,
    pub title: String,
    /// Scenario, relative to the experiment file.
    pub scenario: PathBuf,
    pub columns: Vec<Metric>,
    pub variant: Vec<Variant>,
    #[serde(default)]
    pub delta: Vec<Delta>,
    /// "x_m" (default) or "t_s": the abscissa of the figures.
    #[serde(default)]
    pub plot_over_time: bool,
}

impl Validate for Experiment {
    fn validate(&self) -> Result<(), FieldError> {
        if self.variant.is_empty() {
            return Err(FieldError::new(
                "variant",
                "[]",
                "allowed: at least one [[variant]]",
            ));
        }
        let labels: Vec<&str> = self.variant.iter().map(|v| v.label.as_str()).collect();
        for (i, v) in self.variant.iter().enumerate() {
            // a label names the variant's files under --out: nothing that leaves the folder
            let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
            if v.label.is_empty() || v.label.len() > 64 || !v.label.chars().all(ok) {
                return Err(FieldError::new(
                    "variant.label",
                    format!("{:?}", v.label),
                    "allowed: 1 to 64 characters of A-Z a-z 0-9 _ - (it names files under --out)",
                ));
            }
            for (field, value, lo, hi) in [
                ("plant_mass_scale", v.plant_mass_scale, 0.5, 2.0),
                (
                    "plant_yaw_inertia_scale",
                    v.plant_yaw_inertia_scale,
                    0.5,
                    2.0,
                ),
                ("plant_cornering_scale", v.plant_cornering_scale, 0.5, 2.0),
                ("assumed_mu", v.assumed_mu, 0.05, 1.5),
            ] {
                if let Some(x) = value {
                    check_range(field, x, lo, hi).map_err(|e| e.within(&v.label))?;
                }
            }
            if let Some(road) = &v.road {
                road.validate()
                    .map_err(|e| e.within(&format!("{}.road", v.label)))?;
            }
            if labels[..i].contains(&v.label.as_str()) {
                return Err(FieldError::new(
                    "variant.label",
                    &v.label,
                    "allowed: unique labels",
                ));
            }
            if let Some(p) = &v.paper
                && p.len() != self.columns.len()
            {
                return Err(FieldError::new(
                    "variant.paper",
                    format!("{} values", p.len()),
                    format!("allowed: {} values (one per column)", self.columns.len()),
                ));
            }
        }
        for d in &self.delta {
            for l in [&d.first, &d.other] {
                if !labels.contains(&l.as_str()) {
                    return Err(FieldError::new(
                        "delta",
                        l,
                        format!("allowed: one of {labels:?}"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The plant-model mismatch of variant `v` (its numbers checked by [`Experiment`]'s
/// validation when the file loads).
fn mismatch(v: &Variant) -> ddev_sim::Mismatch {
    ddev_sim::Mismatch {
        mass_scale: v.plant_mass_scale,
        yaw_inertia_scale: v.plant_yaw_inertia_scale,
        cornering_scale: v.plant_cornering_scale,
        assumed_mu: v.assumed_mu,
        estimate_mu: v.estimate_mu,
    }
}

/// The closed-loop set-up of variant `v` (paths relative to the experiment's folder).
pub fn setup_for(exp_dir: &Path, exp: &Experiment, v: &Variant) -> anyhow::Result<SimSetup> {
    let scenario = exp_dir.join(&exp.scenario);
    let mut base = ddev_variant::Variant {
        dyc: v.dyc,
        mpc_config: Some(exp_dir.join(&v.mpc)),
        allocator_config: v.allocator.as_ref().map(|p| exp_dir.join(p)),
        ..Default::default()
    }
    .setup(Some(&scenario))?;
    base.state_source = v.state;
    if let Some(on) = v.steering_fallback {
        base.dyc.fallback.enabled = on;
    }
    if let Some(road) = &v.road {
        base.scenario.friction = road.clone();
    }
    base.mismatch = mismatch(v);
    base.scenario.faults.extend(v.faults.iter().copied());
    ddev_vehicle::config::Validate::validate(&base.scenario)
        .map_err(|e| anyhow::anyhow!("variant {}: {e}", v.label))?;
    if v.np.is_some() || v.q_y.is_some() || v.r_delta.is_some() {
        let Schedule::Fixed { np, q_y, r_delta } = base.mpc.schedule else {
            anyhow::bail!(
                "variant {}: np/q_y/r_delta overrides need a fixed-parameter MPC",
                v.label
            );
        };
        base.mpc.schedule = Schedule::Fixed {
            np: v.np.unwrap_or(np),
            q_y: v.q_y.unwrap_or(q_y),
            r_delta: v.r_delta.unwrap_or(r_delta),
        };
        ddev_vehicle::config::Validate::validate(&base.mpc)
            .map_err(|e| anyhow::anyhow!("variant {}: {e}", v.label))?;
    }
    Ok(base)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddev_vehicle::config::parse_toml;

    const BASE: &str = "name = \"x\"\ntitle = \"t\"\nscenario = \"s.toml\"\ncolumns = \
                        [\"lateral_error\"]\n\n[[variant]]\nlabel = \"a\"\nmpc = \"m.toml\"\n";

    fn load(extra: &str) -> Result<Experiment, String> {
        parse_toml::<Experiment>(&format!("{BASE}{extra}"), Path::new("e.toml"))
            .map_err(|e| e.to_string())
    }

    /// Every experiment under configs/experiments loads (the robustness and steering-failure
    /// ones use the variant fields below).
    #[test]
    fn every_experiment_in_configs_loads() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/experiments");
        let mut n = 0;
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let text = std::fs::read_to_string(&p).unwrap();
            parse_toml::<Experiment>(&text, &p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
        assert!(n >= 12, "{n}");
    }

    #[test]
    fn a_mismatch_out_of_range_is_refused_with_its_variant_and_field() {
        let e = load("plant_mass_scale = 5.0\n").unwrap_err();
        assert!(
            e.contains("a.plant_mass_scale = 5: allowed: [0.5, 2]"),
            "{e}"
        );
        let e = load("assumed_mu = nan\n").unwrap_err();
        assert!(e.contains("a.assumed_mu"), "{e}");
        let e = load("road = { kind = \"uniform\", mu = 9.0 }\n").unwrap_err();
        assert!(e.contains("a.road.mu = 9"), "{e}");
        let ok = load("plant_cornering_scale = 0.8\nassumed_mu = 0.6\n").unwrap();
        let m = mismatch(&ok.variant[0]);
        assert_eq!((m.cornering_scale, m.assumed_mu), (Some(0.8), Some(0.6)));
    }
}
