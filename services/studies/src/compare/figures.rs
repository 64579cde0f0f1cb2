//! Figures like the paper's Figs. 5-12, from one table of chart definitions ([`CHARTS`]):
//! every variant's trace of one quantity over X (or t), with the reference where the paper
//! draws one (the path, eq. 24's yaw rate, the target speed), the DYC's thresholds of eq. 19
//! where they apply, the course's cones with each variant's strikes; then the DYC's
//! intervention lanes, the β–β̇ phase plane with its stability boundary, and the four wheel
//! torques of every variant with the DYC. Each as PNG and SVG; titles name the experiment
//! (manoeuvre, speed, μ).

use std::path::Path;

use ddev_sim::SimRow;

use super::abscissa::Abscissa;
use super::experiment::Experiment;
use super::{Outcome, dyc_figures};
use ddev_plot::{Figure, Marks, Series, draw as draw_figure};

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

/// Draws every chart the outcomes call for into `out`; returns (file name, caption) each.
pub fn draw(
    exp: &Experiment,
    outcomes: &[Outcome],
    out: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let x = Abscissa {
        over_t: exp.plot_over_time,
        label: if exp.plot_over_time { "t (s)" } else { "X (m)" },
    };
    let any_dyc = outcomes.iter().any(|o| o.variant.dyc);
    let any_estimate = outcomes.iter().any(|o| o.summary.estimation.is_some());
    let any_friction = outcomes.iter().any(|o| o.summary.friction.is_some());
    let intervention = outcomes.iter().find_map(|o| o.intervention);
    let labels: Vec<String> = outcomes.iter().map(strike_label).collect();
    // a path is Y over X whatever the experiment's abscissa
    let over_x = Abscissa {
        over_t: false,
        label: "X (m)",
    };
    let mut made = Vec::new();
    for c in CHARTS {
        let is_path = c.file == "path.png";
        let x = if is_path { &over_x } else { &x };
        let wanted = match c.when {
            When::Always => true,
            When::AnyDyc => any_dyc,
            When::AnyEstimate => any_estimate,
            When::AnyFriction => any_friction,
        };
        if !wanted {
            continue;
        }
        let mut series: Vec<Series<'_>> = Vec::new();
        let reference_owner = match c.reference {
            Reference::None => None,
            Reference::YawRateRef => outcomes.iter().find(|o| o.variant.dyc),
            _ => outcomes.first(),
        };
        if let Some(first) = reference_owner {
            series.push(Series {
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
        for (o, label) in outcomes.iter().zip(&labels) {
            series.push(Series {
                label: if is_path { label } else { &o.variant.label },
                points: o.rows.iter().map(|r| (x.of(r), (c.y)(r))).collect(),
                reference: false,
            });
        }
        let title = format!("{} — {}", c.caption, exp.title);
        let mut fig = Figure::new(title, x.label, c.y_label, series);
        if let Some(i) = intervention {
            fig.thresholds = thresholds(c.thresholds, &i);
        }
        if is_path {
            fig.marks = cones(outcomes);
        }
        draw_figure(&out.join(c.file), &fig)?;
        made.push((c.file.to_string(), c.caption.to_string()));
    }
    if any_dyc {
        made.push(dyc_figures::lanes(exp, outcomes, &x, out)?);
    }
    if let Some(i) = intervention {
        made.push(dyc_figures::phase_plane(exp, outcomes, &i, out)?);
    }
    made.extend(dyc_figures::wheel_torques(exp, outcomes, &x, out)?);
    Ok(made)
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
