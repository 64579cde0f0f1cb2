//! The DYC's own figures: its intervention lanes, the β–β̇ phase plane of every variant with
//! the stability boundary of eq. 19, |B₁β̇ + B₂β| = 1 — the two lines β̇ = (±1 − B₂β)/B₁
//! between which the DYC leaves the vehicle alone (outside, it may act) — and the four
//! wheel torques of every variant with the DYC.

use std::path::Path;

use super::Outcome;
use super::abscissa::Abscissa;
use super::experiment::Experiment;
use ddev_plot::{Figure, Series, draw as draw_figure};

const FILE: &str = "beta_phase_plane.png";

/// The β–β̇ phase plane with the stability boundary.
pub fn phase_plane(
    exp: &Experiment,
    outcomes: &[Outcome],
    i: &ddev_dyc::InterventionConfig,
    out: &Path,
) -> anyhow::Result<(String, String)> {
    let deg = f64::to_degrees;
    let (lo, hi) = outcomes
        .iter()
        .flat_map(|o| &o.rows)
        .map(|r| r.plant.state.beta_rad)
        .fold((-0.01_f64, 0.01_f64), |(a, b), v| (a.min(v), b.max(v)));
    // the boundary over the β the runs reach (a little beyond, both sides)
    let (lo, hi) = (1.2 * lo, 1.2 * hi);
    let boundary = |sign: f64| -> Vec<(f64, f64)> {
        (0..=40)
            .map(|k| lo + (hi - lo) * f64::from(k) / 40.0)
            .map(|b| (deg(b), deg((sign - i.b2_per_rad * b) / i.b1_s)))
            .collect()
    };
    let mut series = vec![
        Series {
            label: "|B1 dβ/dt + B2 β| = 1 (eq. 19)",
            points: boundary(1.0),
            reference: true,
        },
        Series {
            label: "",
            points: boundary(-1.0),
            reference: true,
        },
    ];
    for o in outcomes {
        series.push(Series {
            label: &o.variant.label,
            points: o
                .rows
                .iter()
                .map(|r| {
                    (
                        deg(r.plant.state.beta_rad),
                        deg(r.plant.state.beta_rate_radps),
                    )
                })
                .collect(),
            reference: false,
        });
    }
    let fig = Figure::new(
        format!("β–dβ/dt phase plane — {}", exp.title),
        "β (deg)",
        "dβ/dt (deg/s)",
        series,
    );
    draw_figure(&out.join(FILE), &fig)?;
    Ok((
        FILE.into(),
        "β–dβ/dt phase plane with the stability boundary".into(),
    ))
}

/// One 0/1 lane per variant with DYC, stacked so that overlapping signals stay readable,
/// each lane named beside it.
pub fn lanes(
    exp: &Experiment,
    outcomes: &[Outcome],
    x: &Abscissa,
    out: &Path,
) -> anyhow::Result<(String, String)> {
    let with_dyc: Vec<&Outcome> = outcomes.iter().filter(|o| o.variant.dyc).collect();
    let series: Vec<Series<'_>> = with_dyc
        .iter()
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
    let x0 = with_dyc
        .first()
        .and_then(|o| o.rows.first())
        .map_or(0.0, |r| x.of(r));
    let mut fig = Figure::new(
        format!("Intervention signal of DYC — {}", exp.title),
        x.label,
        "active (0/1), one lane per variant",
        series,
    );
    fig.notes = with_dyc
        .iter()
        .enumerate()
        .map(|(k, o)| (x0, 1.5 * k as f64 + 0.45, o.variant.label.clone()))
        .collect();
    draw_figure(&out.join("dyc_intervention.png"), &fig)?;
    Ok((
        "dyc_intervention.png".into(),
        "Intervention signal of DYC".into(),
    ))
}

/// The four wheel torques of every variant with the DYC (else of the last variant):
/// `wheel_torques.png` is the last one's, `wheel_torques_<label>.png` each other's.
pub fn wheel_torques(
    exp: &Experiment,
    outcomes: &[Outcome],
    x: &Abscissa,
    out: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let mut owners: Vec<&Outcome> = outcomes.iter().filter(|o| o.variant.dyc).collect();
    if owners.is_empty() {
        owners.extend(outcomes.last());
    }
    let names = ["FL", "FR", "RL", "RR"];
    let mut made = Vec::new();
    for (k, o) in owners.iter().enumerate() {
        let series: Vec<Series<'_>> = (0..4)
            .map(|w| Series {
                label: names[w],
                points: o.rows.iter().map(|r| (x.of(r), r.torque_nm[w])).collect(),
                reference: false,
            })
            .collect();
        let file = match k + 1 == owners.len() {
            true => "wheel_torques.png".to_string(),
            false => format!("wheel_torques_{}.png", o.variant.label),
        };
        let fig = Figure::new(
            format!("Four-wheel torque, {} — {}", o.variant.label, exp.title),
            x.label,
            "T (N m)",
            series,
        );
        draw_figure(&out.join(&file), &fig)?;
        made.push((file, format!("Four-wheel torque ({})", o.variant.label)));
    }
    Ok(made)
}
