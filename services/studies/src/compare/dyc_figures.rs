//! The DYC's own figures: its intervention lanes, the β–β̇ phase plane of every variant with
//! the stability boundary of eq. 19, |B₁β̇ + B₂β| = 1 — the two lines β̇ = (±1 − B₂β)/B₁
//! between which the DYC leaves the vehicle alone (outside, it may act) — and the four
//! wheel torques of every variant with the DYC. Built here, drawn by the figures module; a
//! variant's line takes its style from the study's palette.

use super::Outcome;
use super::abscissa::Abscissa;
use super::experiment::Experiment;
use super::figures::Made;
use ddev_plot::{Figure, Palette, Series};

const FILE: &str = "beta_phase_plane.png";

/// The β–β̇ phase plane with the stability boundary.
pub(super) fn phase_plane<'o>(
    exp: &Experiment,
    outcomes: &'o [Outcome],
    palette: &Palette,
    i: &ddev_dyc::InterventionConfig,
) -> Made<'o> {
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
    let series = vec![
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
    let mut fig = Figure::new(
        format!("β–dβ/dt phase plane — {}", exp.title),
        "β (deg)",
        "dβ/dt (deg/s)",
        series,
    );
    for o in outcomes {
        let series = Series {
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
        };
        fig.push_styled(series, palette.style(&o.variant.label));
    }
    Made {
        file: FILE.into(),
        caption: "β–dβ/dt phase plane with the stability boundary".into(),
        fig,
    }
}

/// One 0/1 lane per variant with DYC, stacked so that overlapping signals stay readable,
/// each lane named beside it.
pub(super) fn lanes<'o>(
    exp: &Experiment,
    outcomes: &'o [Outcome],
    palette: &Palette,
    x: &Abscissa,
) -> Made<'o> {
    let with_dyc: Vec<&'o Outcome> = outcomes.iter().filter(|o| o.variant.dyc).collect();
    let x0 = with_dyc
        .first()
        .and_then(|o| o.rows.first())
        .map_or(0.0, |r| x.of(r));
    let mut fig = Figure::new(
        format!("Intervention signal of DYC — {}", exp.title),
        x.label,
        "active (0/1), one lane per variant",
        Vec::new(),
    );
    for (k, o) in with_dyc.iter().enumerate() {
        let series = Series {
            label: &o.variant.label,
            points: o
                .rows
                .iter()
                .map(|r| (x.of(r), 1.5 * k as f64 + f64::from(u8::from(r.dyc.active))))
                .collect(),
            reference: false,
        };
        fig.push_styled(series, palette.style(&o.variant.label));
    }
    fig.notes = with_dyc
        .iter()
        .enumerate()
        .map(|(k, o)| (x0, 1.5 * k as f64 + 0.45, o.variant.label.clone()))
        .collect();
    Made {
        file: "dyc_intervention.png".into(),
        caption: "Intervention signal of DYC".into(),
        fig,
    }
}

/// The four wheel torques of every variant with the DYC (else of the last variant):
/// `wheel_torques.png` is the last one's, `wheel_torques_<label>.png` each other's. The
/// lines are the wheels, not variants: they take the styles of their place in the figure.
pub(super) fn wheel_torques<'o>(
    exp: &Experiment,
    outcomes: &'o [Outcome],
    x: &Abscissa,
) -> Vec<Made<'o>> {
    let mut owners: Vec<&Outcome> = outcomes.iter().filter(|o| o.variant.dyc).collect();
    if owners.is_empty() {
        owners.extend(outcomes.last());
    }
    let names = ["FL", "FR", "RL", "RR"];
    let mut made = Vec::new();
    for (k, o) in owners.iter().enumerate() {
        let series: Vec<Series<'o>> = (0..4)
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
        let caption = format!("Four-wheel torque ({})", o.variant.label);
        made.push(Made { file, caption, fig });
    }
    made
}
