//! Figures like the paper's Figs. 5-12, from one table of chart definitions ([`CHARTS`]):
//! every variant's trace of one quantity over X (or t), with the reference where the paper
//! draws one; then the DYC's intervention lanes and the four wheel torques.

use std::path::Path;

use ddev_sim::SimRow;

use super::Outcome;
use super::experiment::Experiment;
use crate::plot::{Series, line_chart};

/// Which runs a chart needs.
#[derive(Clone, Copy, PartialEq, Eq)]
enum When {
    Always,
    /// A variant with DYC.
    AnyDyc,
    /// A variant on the estimated state.
    AnyEstimate,
}

/// The reference line of a chart, drawn from the first variant's rows.
#[derive(Clone, Copy)]
enum Reference {
    None,
    /// The path: Y_ref over X_ref (or over t).
    Path,
    /// The target speed, km/h.
    TargetSpeed,
}

/// One chart: its file, caption, axis label and the quantity of a row.
struct Chart {
    file: &'static str,
    caption: &'static str,
    y_label: &'static str,
    y: fn(&SimRow) -> f64,
    reference: Reference,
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
        when: When::Always,
    },
    Chart {
        file: "lateral_error.png",
        caption: "Lateral error",
        y_label: "ΔY (m)",
        y: |r| r.ampc.lateral_error_m,
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_rate.png",
        caption: "Yaw rate",
        y_label: "yaw rate (deg/s)",
        y: |r| r.plant.state.yaw_rate_radps.to_degrees(),
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "sideslip.png",
        caption: "Sideslip angle",
        y_label: "β (deg)",
        y: |r| r.plant.state.beta_rad.to_degrees(),
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_rate_error.png",
        caption: "Yaw-rate error",
        y_label: "φ̇ − φ̇_ref (deg/s)",
        y: |r| r.yaw_rate_error_radps().to_degrees(),
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "front_wheel_angle.png",
        caption: "Front wheel angle",
        y_label: "δ_f (deg)",
        y: |r| r.plant.state.delta_rad.to_degrees(),
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "yaw_moment.png",
        caption: "Direct yaw moment",
        y_label: "M_z (N m)",
        y: |r| r.dyc.mz_nm,
        reference: Reference::None,
        when: When::AnyDyc,
    },
    Chart {
        file: "phase_plane.png",
        caption: "Stability index |B1 β̇ + B2 β| of eq. 19 (the DYC may act above 1)",
        y_label: "index",
        y: |r| r.dyc.phase_plane,
        reference: Reference::None,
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
        when: When::AnyEstimate,
    },
    Chart {
        file: "ampc_np.png",
        caption: "Prediction horizon",
        y_label: "N_p",
        y: |r| r.ampc.params.np as f64,
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "ampc_qy.png",
        caption: "Weight Q_y",
        y_label: "Q_y",
        y: |r| r.ampc.params.q_y,
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "ampc_r.png",
        caption: "Weight R_Δδ",
        y_label: "R_Δδ",
        y: |r| r.ampc.params.r_delta,
        reference: Reference::None,
        when: When::Always,
    },
    Chart {
        file: "speed.png",
        caption: "Longitudinal speed",
        y_label: "v_x (km/h)",
        y: |r| r.plant.state.vx_mps * 3.6,
        reference: Reference::TargetSpeed,
        when: When::Always,
    },
];

/// The abscissa of the figures.
struct Abscissa {
    over_t: bool,
    label: &'static str,
}

impl Abscissa {
    fn of(&self, r: &SimRow) -> f64 {
        match self.over_t {
            true => r.plant.state.t_s,
            false => r.plant.state.x_m,
        }
    }

    /// The reference's point of a row.
    fn reference(&self, kind: Reference, r: &SimRow) -> Option<(f64, f64)> {
        match kind {
            Reference::None => None,
            Reference::Path if self.over_t => Some((r.plant.state.t_s, r.y_ref_m)),
            Reference::Path => Some((r.x_ref_m, r.y_ref_m)),
            Reference::TargetSpeed => Some((self.of(r), r.target_speed_mps * 3.6)),
        }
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
    let mut made = Vec::new();
    for c in CHARTS {
        let wanted = match c.when {
            When::Always => true,
            When::AnyDyc => any_dyc,
            When::AnyEstimate => any_estimate,
        };
        if !wanted {
            continue;
        }
        let mut series: Vec<Series<'_>> = Vec::new();
        if let (Reference::Path | Reference::TargetSpeed, Some(first)) =
            (c.reference, outcomes.first())
        {
            series.push(Series {
                label: "reference",
                points: first
                    .rows
                    .iter()
                    .filter_map(|r| x.reference(c.reference, r))
                    .collect(),
                reference: true,
            });
        }
        for o in outcomes {
            series.push(Series {
                label: &o.variant.label,
                points: o.rows.iter().map(|r| (x.of(r), (c.y)(r))).collect(),
                reference: false,
            });
        }
        let title = format!("{} — {}", c.caption, exp.name);
        line_chart(&out.join(c.file), &title, x.label, c.y_label, &series)?;
        made.push((c.file.to_string(), c.caption.to_string()));
    }
    if any_dyc {
        made.push(dyc_lanes(exp, outcomes, &x, out)?);
    }
    if let Some(fig) = wheel_torques(exp, outcomes, &x, out)? {
        made.push(fig);
    }
    Ok(made)
}

/// One 0/1 lane per variant with DYC, stacked so that overlapping signals stay readable.
fn dyc_lanes(
    exp: &Experiment,
    outcomes: &[Outcome],
    x: &Abscissa,
    out: &Path,
) -> anyhow::Result<(String, String)> {
    let series: Vec<Series<'_>> = outcomes
        .iter()
        .filter(|o| o.variant.dyc)
        .enumerate()
        .map(|(k, o)| Series {
            label: &o.variant.label,
            points: o
                .rows
                .iter()
                .map(|r| (x.of(r), 1.5 * k as f64 + f64::from(u8::from(r.dyc.active))))
                .collect(),
            reference: false,
        })
        .collect();
    line_chart(
        &out.join("dyc_intervention.png"),
        &format!("Intervention signal of DYC — {}", exp.name),
        x.label,
        "active (0/1), one lane per variant",
        &series,
    )?;
    Ok((
        "dyc_intervention.png".into(),
        "Intervention signal of DYC".into(),
    ))
}

/// The four wheel torques of the last variant with DYC (else of the last variant).
fn wheel_torques(
    exp: &Experiment,
    outcomes: &[Outcome],
    x: &Abscissa,
    out: &Path,
) -> anyhow::Result<Option<(String, String)>> {
    let owner = outcomes
        .iter()
        .rev()
        .find(|o| o.variant.dyc)
        .or(outcomes.last());
    let Some(o) = owner else {
        return Ok(None);
    };
    let names = ["FL", "FR", "RL", "RR"];
    let series: Vec<Series<'_>> = (0..4)
        .map(|w| Series {
            label: names[w],
            points: o.rows.iter().map(|r| (x.of(r), r.torque_nm[w])).collect(),
            reference: false,
        })
        .collect();
    line_chart(
        &out.join("wheel_torques.png"),
        &format!("Four-wheel torque, {} — {}", o.variant.label, exp.name),
        x.label,
        "T (N m)",
        &series,
    )?;
    Ok(Some((
        "wheel_torques.png".into(),
        format!("Four-wheel torque ({})", o.variant.label),
    )))
}
