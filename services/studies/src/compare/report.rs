//! The markdown of `ddev compare`: the paper's table (RMS, ΔRMS, the paper's values in
//! parentheses), the estimation table, and `report.md` around them.

use std::fmt::Write as _;
use std::path::Path;

use super::Outcome;
use super::experiment::Experiment;

fn pct(first: f64, other: f64) -> f64 {
    (other - first) / other * 100.0
}

/// How far each estimated variant's estimate was from the truth, and how closely its DYC
/// intervened at the ground-truth run's ticks (the variant of the same label without `_est`).
pub fn estimation_markdown(outcomes: &[Outcome]) -> String {
    let mut t = String::from(
        "| variant (estimated state) | β error RMS (deg) | β error max (deg) | v_x error RMS (m/s) | yaw-rate error RMS (deg/s) | position error RMS (m) | ticks with a part invalid | DYC active (s) | DYC agrees with ground truth (% of ticks) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for o in outcomes {
        let Some(e) = &o.summary.estimation else {
            continue;
        };
        let truth = outcomes.iter().find(|t| {
            t.summary.estimation.is_none()
                && o.variant.label.strip_suffix("_est") == Some(t.variant.label.as_str())
        });
        let agree = truth.map_or("–".to_string(), |t| {
            let same = t
                .rows
                .iter()
                .zip(&o.rows)
                .filter(|(a, b)| a.dyc.active == b.dyc.active)
                .count();
            format!("{:.1}", 100.0 * same as f64 / t.rows.len().max(1) as f64)
        });
        let _ = writeln!(
            t,
            "| {} | {:.3} | {:.3} | {:.4} | {:.3} | {:.3} | {} | {:.2} | {agree} |",
            o.variant.label,
            e.rms_beta_deg,
            e.max_abs_beta_deg,
            e.rms_vx_mps,
            e.rms_yaw_rate_degps,
            e.rms_position_m,
            e.invalid_ticks,
            o.summary.time_dyc_active_s,
        );
    }
    t
}

/// The road μ each variant's controllers used against the road's, and what the friction
/// filter made of it (variants with `estimate_mu`).
pub fn friction_markdown(outcomes: &[Outcome]) -> String {
    let mut t = String::from(
        "| variant | μ used − road's, RMS | filter's μ − road's, RMS | at the end | filter confident from (s) |\n|---|---|---|---|---|\n",
    );
    for o in outcomes {
        let s = &o.summary;
        let _ = write!(t, "| {} | {:.3} |", o.variant.label, s.rms_mu_error);
        match &s.friction {
            Some(f) => {
                let from = f
                    .confident_from_s
                    .map_or("never".to_string(), |t| format!("{t:.2}"));
                let _ = writeln!(
                    t,
                    " {:.3} | {:+.3} | {from} |",
                    f.rms_estimate_error, f.final_estimate_error
                );
            }
            None => t.push_str(" – | – | – |\n"),
        }
    }
    t
}

pub fn table_markdown(exp: &Experiment, outcomes: &[Outcome]) -> String {
    let mut t = String::new();
    let _ = write!(t, "| algorithm |");
    for c in &exp.columns {
        let _ = write!(t, " {} |", c.header());
    }
    let _ = write!(t, "\n|---|");
    for _ in &exp.columns {
        let _ = write!(t, "---|");
    }
    let _ = writeln!(t);
    let find = |l: &str| outcomes.iter().find(|o| o.variant.label == l);
    for o in outcomes {
        let _ = write!(t, "| {} |", o.variant.label);
        for (k, c) in exp.columns.iter().enumerate() {
            let paper = o
                .variant
                .paper
                .as_ref()
                .map(|p| format!(" ({})", p[k]))
                .unwrap_or_default();
            let _ = write!(t, " {:.4}{paper} |", c.value(&o.summary));
        }
        let _ = writeln!(t);
    }
    for d in &exp.delta {
        let (Some(a), Some(b)) = (find(&d.first), find(&d.other)) else {
            continue;
        };
        let _ = write!(t, "| ΔRMS {} vs {} (%) |", d.first, d.other);
        for (k, c) in exp.columns.iter().enumerate() {
            let paper = d
                .paper
                .as_ref()
                .map(|p| format!(" ({:.2})", p[k]))
                .unwrap_or_default();
            let _ = write!(
                t,
                " {:.2}{paper} |",
                pct(c.value(&a.summary), c.value(&b.summary))
            );
        }
        let _ = writeln!(t);
    }
    t
}

/// `report.md`: the title, how it was made, the paper's table, the extremes and counts per
/// variant, the estimation table (when a variant estimates), and the figures.
pub fn report_markdown(
    experiment: &Path,
    exp: &Experiment,
    outcomes: &[Outcome],
    table: &str,
    figures: &[(String, String)],
) -> String {
    let mut report = String::new();
    let _ = writeln!(report, "# {} — {}\n", exp.name, exp.title);
    let _ = writeln!(
        report,
        "Produced by `ddev compare {}`. RMS over the whole run; yaw-rate error is φ̇ − φ̇_ref (eq. 24). The paper's numbers are in parentheses; its units are not stated (m and deg/s assumed).\n",
        experiment.display()
    );
    let _ = writeln!(report, "{table}\n");
    // columns that only some experiments have: cones (an ISO 3888 course), the steering
    // fallback (a variant whose steering fails)
    let cones = outcomes.iter().all(|o| o.cones.is_some());
    let steering = outcomes
        .iter()
        .any(|o| o.summary.steering_fallback_from_s.is_some());
    let mut head = String::from(
        "| variant | max \\|ΔY\\| (m) | max \\|β\\| (deg) | DYC active (s) | solver failures | fallbacks |",
    );
    let mut rule = String::from("|---|---|---|---|---|---|");
    if cones {
        head.push_str(" cones struck | gates missed | ISO 3888 |");
        rule.push_str("---|---|---|");
    }
    if steering {
        head.push_str(" steering fallback from (s) | final speed (m/s) |");
        rule.push_str("---|---|");
    }
    let _ = writeln!(report, "{head}\n{rule}");
    for o in outcomes {
        let s = &o.summary;
        let _ = write!(
            report,
            "| {} | {:.4} | {:.3} | {:.2} | {} | {} |",
            o.variant.label,
            s.max_abs_lateral_error_m,
            s.max_abs_beta_deg,
            s.time_dyc_active_s,
            s.solver_failures,
            s.fallbacks
        );
        if let (true, Some(c)) = (cones, &o.cones) {
            let verdict = if c.passed() { "passed" } else { "failed" };
            let _ = write!(
                report,
                " {} of {} | {} | {verdict} |",
                c.strikes().len(),
                c.cones().len(),
                c.missed_gates().len()
            );
        }
        if steering {
            match s.steering_fallback_from_s {
                Some(t) => {
                    let _ = write!(report, " {t:.2} |");
                }
                None => report.push_str(" – |"),
            }
            let _ = write!(report, " {:.2} |", s.final_speed_mps);
        }
        report.push('\n');
    }
    let _ = writeln!(report);
    if outcomes.iter().any(|o| o.summary.estimation.is_some()) {
        let _ = writeln!(report, "{}", estimation_markdown(outcomes));
    }
    if outcomes.iter().any(|o| o.summary.friction.is_some()) {
        let _ = writeln!(report, "{}", friction_markdown(outcomes));
    }
    for (file, caption) in figures {
        let _ = writeln!(report, "![{caption}]({file})\n");
    }
    report
}
