//! Figures like the paper's Figs. 5-12, from one table of chart definitions ([`CHARTS`]):
//! every variant's trace of one quantity over X (or t), with the reference where the paper
//! draws one (the path, eq. 24's yaw rate, the target speed), the DYC's thresholds of eq. 19
//! where they apply, the course's cones with each variant's strikes; then the DYC's
//! intervention lanes, the β–β̇ phase plane with its stability boundary, and the four wheel
//! torques of every variant with the DYC. Each as PNG and SVG; titles name the experiment
//! (manoeuvre, speed, μ). A variant has one style (colour, dash, marker) in all of them,
//! given by its place in the experiment's list ([`palette`]), also in the figures that show
//! only some of the variants.

use std::path::Path;

use ddev_sim::SimRow;

use super::abscissa::Abscissa;
use super::experiment::Experiment;
use super::{Outcome, dyc_figures};
use ddev_plot::{Figure, Marks, Palette, Series, draw as draw_figure};

/// Which runs a chart needs.
#[derive(Clone, Copy, PartialEq, Eq)]
enum When {
    Always,
    /// A variant with DYC.
    AnyDyc,
    /// A variant on the estimated state.
    AnyEstimate,
    /// A variant whose μ comes from the friction filter.
    AnyFriction,
}

/// The reference line of a chart, drawn from the first variant's rows.
#[derive(Clone, Copy)]
enum Reference {
    None,
    /// The path: Y_ref over X_ref (or over t).
    Path,
    /// The target speed, km/h.
    TargetSpeed,
    /// The DYC's yaw-rate reference (eq. 24), deg/s, of the first variant with the DYC.
    YawRateRef,
}

/// The thresholds of eq. 19 a chart draws.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Thresholds {
    None,
    /// ±e_on on the yaw-rate error, deg/s.
    YawRateError,
    /// The stability index's 1.
    StabilityIndex,
}

/// One chart: its file, caption, axis label and the quantity of a row.
struct Chart {
    file: &'static str,
    caption: &'static str,
    y_label: &'static str,
    y: fn(&SimRow) -> f64,
    reference: Reference,
    thresholds: Thresholds,
    when: When,
}

/// The charts, in the order of the report.
const CHARTS: &[Chart] = &[
    Chart {
        file: "path.png",
        caption: "Tracking path",
        y_label: "Y (m)",
        y: |r| r.plant.state.y_m,
        reference: Reference::Path,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "lateral_error.png",
        caption: "Lateral error",
        y_label: "ΔY (m)",
        y: |r| r.ampc.lateral_error_m,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_rate.png",
        caption: "Yaw rate",
        y_label: "yaw rate (deg/s)",
        y: |r| r.plant.state.yaw_rate_radps.to_degrees(),
        reference: Reference::YawRateRef,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "sideslip.png",
        caption: "Sideslip angle",
        y_label: "β (deg)",
        y: |r| r.plant.state.beta_rad.to_degrees(),
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_rate_error.png",
        caption: "Yaw-rate error",
        y_label: "yaw rate − reference (deg/s)",
        y: |r| r.yaw_rate_error_radps().to_degrees(),
        reference: Reference::None,
        thresholds: Thresholds::YawRateError,
        when: When::Always,
    },
    Chart {
        file: "front_wheel_angle.png",
        caption: "Front wheel angle",
        y_label: "δ_f (deg)",
        y: |r| r.plant.state.delta_rad.to_degrees(),
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_moment.png",
        caption: "Direct yaw moment",
        y_label: "M_z (N m)",
        y: |r| r.dyc.mz_nm,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::AnyDyc,
    },
    Chart {
        file: "phase_plane.png",
        caption: "Stability index |B1 dβ/dt + B2 β| of eq. 19 (the DYC may act above 1)",
        y_label: "index",
        y: |r| r.dyc.phase_plane,
        reference: Reference::None,
        thresholds: Thresholds::StabilityIndex,
        when: When::AnyDyc,
    },
    Chart {
        file: "sideslip_estimate_error.png",
        caption: "Sideslip estimate − truth (0 on ground truth)",
        y_label: "β error (deg)",
        y: |r| {
            r.estimate
                .map_or(0.0, |e| (e.beta_rad - r.plant.state.beta_rad).to_degrees())
        },
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::AnyEstimate,
    },
    Chart {
        file: "mu_estimate_error.png",
        caption: "Road friction the controllers use − the road's (friction filter)",
        y_label: "μ error",
        y: |r| r.mu_used - r.plant.state.mu,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::AnyFriction,
    },
    Chart {
        file: "ampc_np.png",
        caption: "Prediction horizon",
        y_label: "N_p",
        y: |r| r.ampc.params.np as f64,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "ampc_qy.png",
        caption: "Weight Q_y",
        y_label: "Q_y",
        y: |r| r.ampc.params.q_y,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "ampc_r.png",
        caption: "Weight R_Δδ",
        y_label: "R_Δδ",
        y: |r| r.ampc.params.r_delta,
        reference: Reference::None,
        thresholds: Thresholds::None,
        when: When::Always,
    },
    Chart {
        file: "speed.png",
        caption: "Longitudinal speed",
        y_label: "v_x (km/h)",
        y: |r| r.plant.state.vx_mps * 3.6,
        reference: Reference::TargetSpeed,
        thresholds: Thresholds::None,
        when: When::Always,
    },
];

/// The reference's point of a row, over the abscissa `x`.
fn reference_point(x: &Abscissa, kind: Reference, r: &SimRow) -> Option<(f64, f64)> {
    match kind {
        Reference::None => None,
        Reference::Path if x.over_t => Some((r.plant.state.t_s, r.y_ref_m)),
        Reference::Path => Some((r.x_ref_m, r.y_ref_m)),
        Reference::TargetSpeed => Some((x.of(r), r.target_speed_mps * 3.6)),
        Reference::YawRateRef => Some((x.of(r), r.dyc.yaw_rate_ref_radps.to_degrees())),
    }
}

/// A figure of the study with its file name and caption.
pub(super) struct Made<'o> {
    pub file: String,
    pub caption: String,
    pub fig: Figure<'o>,
}

/// Draws every chart the outcomes call for into `out`; returns (file name, caption) each.
pub fn draw(
    exp: &Experiment,
    outcomes: &[Outcome],
    out: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let labels: Vec<String> = outcomes.iter().map(strike_label).collect();
    let mut made = Vec::new();
    for m in figures(exp, outcomes, &labels) {
        draw_figure(&out.join(&m.file), &m.fig)?;
        made.push((m.file, m.caption));
    }
    Ok(made)
}

/// The study's palette: each variant's style from its place in the experiment's list, the
/// same in every figure whichever of the variants a figure shows.
pub(super) fn palette(exp: &Experiment) -> Palette {
    Palette::new(exp.variant.iter().map(|v| v.label.as_str()))
}

/// Every figure the outcomes call for, in the order of the report; `labels` are the
/// variants' labels with their cone strikes (the path's legend).
fn figures<'o>(exp: &Experiment, outcomes: &'o [Outcome], labels: &'o [String]) -> Vec<Made<'o>> {
    let palette = palette(exp);
    let x = Abscissa {
        over_t: exp.plot_over_time,
        label: if exp.plot_over_time { "t (s)" } else { "X (m)" },
    };
    let any_dyc = outcomes.iter().any(|o| o.variant.dyc);
    let any_estimate = outcomes.iter().any(|o| o.summary.estimation.is_some());
    let any_friction = outcomes.iter().any(|o| o.summary.friction.is_some());
    let intervention = outcomes.iter().find_map(|o| o.intervention);
    let wanted = |c: &&Chart| match c.when {
        When::Always => true,
        When::AnyDyc => any_dyc,
        When::AnyEstimate => any_estimate,
        When::AnyFriction => any_friction,
    };
    let mut made: Vec<Made<'o>> = CHARTS
        .iter()
        .filter(wanted)
        .map(|c| {
            chart(
                c,
                exp,
                outcomes,
                labels,
                &palette,
                &x,
                intervention.as_ref(),
            )
        })
        .collect();
    if any_dyc {
        made.push(dyc_figures::lanes(exp, outcomes, &palette, &x));
    }
    if let Some(i) = intervention {
        made.push(dyc_figures::phase_plane(exp, outcomes, &palette, &i));
    }
    made.extend(dyc_figures::wheel_torques(exp, outcomes, &x));
    made
}

/// One chart of [`CHARTS`]: the reference, every variant in its style, the thresholds and,
/// on the path, the cones.
fn chart<'o>(
    c: &Chart,
    exp: &Experiment,
    outcomes: &'o [Outcome],
    labels: &'o [String],
    palette: &Palette,
    x: &Abscissa,
    intervention: Option<&ddev_dyc::InterventionConfig>,
) -> Made<'o> {
    let is_path = c.file == "path.png";
    // a path is Y over X whatever the experiment's abscissa
    let over_x = Abscissa {
        over_t: false,
        label: "X (m)",
    };
    let x = if is_path { &over_x } else { x };
    let title = format!("{} — {}", c.caption, exp.title);
    let mut fig = Figure::new(title, x.label, c.y_label, Vec::new());
    let reference_owner = match c.reference {
        Reference::None => None,
        Reference::YawRateRef => outcomes.iter().find(|o| o.variant.dyc),
        _ => outcomes.first(),
    };
    if let Some(first) = reference_owner {
        fig.series.push(Series {
            label: match c.reference {
                Reference::YawRateRef => "reference (eq. 24)",
                _ => "reference",
            },
            points: first
                .rows
                .iter()
                .filter_map(|r| reference_point(x, c.reference, r))
                .collect(),
            reference: true,
        });
    }
    for (o, label) in outcomes.iter().zip(labels) {
        let series = Series {
            label: if is_path { label } else { &o.variant.label },
            points: o.rows.iter().map(|r| (x.of(r), (c.y)(r))).collect(),
            reference: false,
        };
        fig.push_styled(series, palette.style(&o.variant.label));
    }
    if let Some(i) = intervention {
        fig.thresholds = thresholds(c.thresholds, i);
    }
    if is_path {
        fig.marks = cones(outcomes);
    }
    Made {
        file: c.file.to_string(),
        caption: c.caption.to_string(),
        fig,
    }
}

/// A variant's label with its cone strikes, on a course with cones.
fn strike_label(o: &Outcome) -> String {
    match &o.cones {
        Some(c) => match c.missed_gates().len() {
            0 => format!("{} ({} cones struck)", o.variant.label, c.strikes().len()),
            m => format!(
                "{} ({} cones struck, {m} gates missed)",
                o.variant.label,
                c.strikes().len()
            ),
        },
        None => o.variant.label.clone(),
    }
}

/// The course's cones (the same for every variant), if it has any.
fn cones(outcomes: &[Outcome]) -> Vec<Marks> {
    let Some(score) = outcomes.iter().find_map(|o| o.cones.as_ref()) else {
        return Vec::new();
    };
    vec![Marks {
        label: "cones (ISO 3888 gates)".into(),
        points: score.cones().iter().map(|c| (c.x_m, c.y_m)).collect(),
    }]
}

/// The lines of eq. 19 a chart draws, in its units.
fn thresholds(kind: Thresholds, i: &ddev_dyc::InterventionConfig) -> Vec<(f64, String)> {
    let e_on = i.yaw_rate_error_threshold_radps.to_degrees();
    match kind {
        Thresholds::None => Vec::new(),
        Thresholds::YawRateError => vec![
            (
                e_on,
                format!(
                    "±e_on = ±{:.3} rad/s (eq. 19)",
                    i.yaw_rate_error_threshold_radps
                ),
            ),
            (-e_on, String::new()),
        ],
        Thresholds::StabilityIndex => vec![(1.0, "|B1 dβ/dt + B2 β| = 1 (eq. 19)".into())],
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ddev_plot::Style;
    use ddev_vehicle::config::parse_toml;

    /// Three variants, the last two with the DYC: the DYC's lanes show only those two.
    const EXPERIMENT: &str = "name = \"x\"\ntitle = \"t\"\nscenario = \"s.toml\"\n\
        columns = [\"lateral_error\"]\n\n\
        [[variant]]\nlabel = \"ampc\"\nmpc = \"m.toml\"\n\n\
        [[variant]]\nlabel = \"ltv_mpc_dyc\"\nmpc = \"m.toml\"\ndyc = true\n\n\
        [[variant]]\nlabel = \"ampc_dyc\"\nmpc = \"m.toml\"\ndyc = true\n";

    fn outcome(exp: &Experiment, j: usize) -> Outcome {
        let intervention = ddev_dyc::InterventionConfig {
            yaw_rate_error_threshold_radps: 0.035,
            b1_s: 0.1,
            b2_per_rad: 10.0,
            release_fraction: 0.5,
            min_on_time_s: 0.1,
            ramp_time_s: 0.1,
            design_mu: None,
        };
        let variant = exp.variant[j].clone();
        Outcome {
            intervention: variant.dyc.then_some(intervention),
            variant,
            summary: ddev_sim::SummaryBuilder::new(0.01).finish(),
            rows: Vec::new(),
            cones: None,
        }
    }

    #[test]
    fn a_variant_has_one_style_in_every_figure_of_the_study() {
        let exp: Experiment = parse_toml(EXPERIMENT, Path::new("e.toml")).unwrap();
        let names: Vec<&str> = exp.variant.iter().map(|v| v.label.as_str()).collect();
        // the whole study, and a merge of the last two variants' shards alone
        for which in [vec![0, 1, 2], vec![1, 2], vec![2]] {
            let outcomes: Vec<Outcome> = which.iter().map(|&j| outcome(&exp, j)).collect();
            let labels: Vec<String> = outcomes.iter().map(strike_label).collect();
            let made = figures(&exp, &outcomes, &labels);
            let mut seen = vec![0; names.len()];
            for m in &made {
                for (s, style) in m.fig.series.iter().zip(m.fig.styles()) {
                    if let Some(j) = names.iter().position(|n| *n == s.label) {
                        assert_eq!(style, Some(Style::nth(j)), "{} in {}", s.label, m.file);
                        seen[j] += 1;
                    }
                }
            }
            // every variant shown was checked in every figure of variants (the wheels' are
            // not), the DYC's lanes only for the two with the DYC
            let lanes = made
                .iter()
                .find(|m| m.file == "dyc_intervention.png")
                .unwrap();
            assert_eq!(
                lanes.fig.series.len(),
                which.iter().filter(|&&j| j > 0).count()
            );
            let of_variants = made
                .iter()
                .filter(|m| !m.file.starts_with("wheel_torques"))
                .count();
            for &j in &which {
                let want = of_variants - usize::from(!exp.variant[j].dyc);
                assert_eq!(seen[j], want, "{}", names[j]);
            }
        }
    }
}
