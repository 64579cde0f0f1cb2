//! `ddev compare`: several controller variants on one scenario; the paper's table format
//! beside the paper's own numbers, figures like the paper's, and a markdown report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_ampc::Schedule;
use ddev_sim::{SimRow, SimSetup, Summary};
use ddev_vehicle::config::{FieldError, Validate, load_toml};
use serde::Deserialize;

use crate::plot::{Series, line_chart};
use crate::sim;

#[derive(clap::Args)]
pub struct Args {
    /// Experiment TOML (configs/experiments/*.toml).
    pub experiment: PathBuf,
    /// Output folder for CSVs, figures and report.md (default: out/<experiment>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the variants one after the other instead of in parallel (same results).
    #[arg(long)]
    pub serial: bool,
}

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
    fn value(self, s: &Summary) -> f64 {
        match self {
            Metric::LateralError => s.rms_lateral_error_m,
            Metric::YawRate => s.rms_yaw_rate_degps,
            Metric::Sideslip => s.rms_beta_deg,
            Metric::YawRateError => s.rms_yaw_rate_error_degps,
        }
    }
    fn header(self) -> &'static str {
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

struct Outcome {
    variant: Variant,
    summary: Summary,
    rows: Vec<SimRow>,
}

fn setup_for(exp_dir: &Path, exp: &Experiment, v: &Variant) -> anyhow::Result<SimSetup> {
    let scenario = exp_dir.join(&exp.scenario);
    let mut base = sim::VariantArgs {
        controller: sim::Controller::Ampc,
        dyc: v.dyc,
        mpc_config: Some(exp_dir.join(&v.mpc)),
        dyc_config: None,
        allocator_config: v.allocator.as_ref().map(|p| exp_dir.join(p)),
        vehicle: None,
        period_ms: 10,
        faults: Vec::new(),
        state: sim::StateArg::Plant,
        estimator_config: None,
    }
    .setup(Some(&scenario))?;
    base.state_source = v.state;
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

fn pct(first: f64, other: f64) -> f64 {
    (other - first) / other * 100.0
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let exp: Experiment = load_toml(&args.experiment)?;
    let exp_dir = args.experiment.parent().unwrap_or(Path::new("."));
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&exp.name));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    println!("ddev compare: {} — {}", exp.name, exp.title);
    let bar = indicatif::ProgressBar::new(exp.variant.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  {bar:30} {pos}/{len} variants  {elapsed}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let run_one = |v: &Variant| -> anyhow::Result<(Outcome, f64)> {
        let setup = setup_for(exp_dir, &exp, v)?;
        let csv = out.join(format!("{}.csv", v.label));
        let (summary, rows, wall) = sim::run_variant(setup, Some(&csv))?;
        bar.inc(1);
        bar.set_message(v.label.clone());
        Ok((
            Outcome {
                variant: v.clone(),
                summary,
                rows,
            },
            wall,
        ))
    };
    // independent, deterministic runs: parallel gives the same results as serial
    let results: Vec<anyhow::Result<(Outcome, f64)>> = if args.serial {
        exp.variant.iter().map(run_one).collect()
    } else {
        use rayon::prelude::*;
        exp.variant.par_iter().map(run_one).collect()
    };
    bar.finish_and_clear();
    let mut outcomes = Vec::with_capacity(results.len());
    for (i, r) in results.into_iter().enumerate() {
        let (o, wall) = r?;
        println!(
            "  [{}/{}] {:<14} {:.1} s simulated in {:.2} s ({:.0}x real time)",
            i + 1,
            exp.variant.len(),
            o.variant.label,
            o.summary.duration_s,
            wall,
            o.summary.duration_s / wall.max(1e-9)
        );
        outcomes.push(o);
    }
    let table = table_markdown(&exp, &outcomes);
    println!("\n{table}");
    let figures = figures(&exp, &outcomes, &out)?;
    let mut report = String::new();
    let _ = writeln!(report, "# {} — {}\n", exp.name, exp.title);
    let _ = writeln!(
        report,
        "Produced by `ddev compare {}`. RMS over the whole run; yaw-rate error is φ̇ − φ̇_ref (eq. 24). The paper's numbers are in parentheses; its units are not stated (m and deg/s assumed).\n",
        args.experiment.display()
    );
    let _ = writeln!(report, "{table}\n");
    let _ = writeln!(
        report,
        "| variant | max \\|ΔY\\| (m) | max \\|β\\| (deg) | DYC active (s) | solver failures | fallbacks |\n|---|---|---|---|---|---|"
    );
    for o in &outcomes {
        let s = &o.summary;
        let _ = writeln!(
            report,
            "| {} | {:.4} | {:.3} | {:.2} | {} | {} |",
            o.variant.label,
            s.max_abs_lateral_error_m,
            s.max_abs_beta_deg,
            s.time_dyc_active_s,
            s.solver_failures,
            s.fallbacks
        );
    }
    let _ = writeln!(report);
    if outcomes.iter().any(|o| o.summary.estimation.is_some()) {
        let _ = writeln!(report, "{}", estimation_markdown(&outcomes));
    }
    for (file, caption) in &figures {
        let _ = writeln!(report, "![{caption}]({file})\n");
    }
    let report_path = out.join("report.md");
    std::fs::write(&report_path, report)
        .with_context(|| format!("{}: cannot write", report_path.display()))?;
    println!(
        "  report {} ({} figures, {} CSVs)",
        report_path.display(),
        figures.len(),
        outcomes.len()
    );
    Ok(())
}

/// How far each estimated variant's estimate was from the truth, and how closely its DYC
/// intervened at the ground-truth run's ticks (the variant of the same label without `_est`).
fn estimation_markdown(outcomes: &[Outcome]) -> String {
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

fn table_markdown(exp: &Experiment, outcomes: &[Outcome]) -> String {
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

/// Figures like the paper's Figs. 5-12; returns (file name, caption).
fn figures(
    exp: &Experiment,
    outcomes: &[Outcome],
    out: &Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let over_t = exp.plot_over_time;
    let (x_label, xv): (&str, fn(&SimRow) -> f64) = if over_t {
        ("t (s)", |r| r.plant.state.t_s)
    } else {
        ("X (m)", |r| r.plant.state.x_m)
    };
    let mut made = Vec::new();
    type Pick<'a> = &'a dyn Fn(&SimRow) -> f64;
    let mut chart = |file: &str,
                     caption: &str,
                     y_label: &str,
                     f: Pick<'_>,
                     with_ref: Option<(Pick<'_>, Pick<'_>)>|
     -> anyhow::Result<()> {
        let mut series: Vec<Series<'_>> = Vec::new();
        if let (Some((rx, ry)), Some(first)) = (with_ref, outcomes.first()) {
            series.push(Series {
                label: "reference",
                points: first.rows.iter().map(|row| (rx(row), ry(row))).collect(),
                reference: true,
            });
        }
        for o in outcomes {
            series.push(Series {
                label: &o.variant.label,
                points: o.rows.iter().map(|row| (xv(row), f(row))).collect(),
                reference: false,
            });
        }
        line_chart(
            &out.join(file),
            &format!("{caption} — {}", exp.name),
            x_label,
            y_label,
            &series,
        )?;
        made.push((file.to_string(), caption.to_string()));
        Ok(())
    };
    let path_x: Pick<'_> = if over_t {
        &|r: &SimRow| r.plant.state.t_s
    } else {
        &|r: &SimRow| r.x_ref_m
    };
    chart(
        "path.png",
        "Tracking path",
        "Y (m)",
        &|r| r.plant.state.y_m,
        Some((path_x, &|r| r.y_ref_m)),
    )?;
    chart(
        "lateral_error.png",
        "Lateral error",
        "ΔY (m)",
        &|r| r.ampc.lateral_error_m,
        None,
    )?;
    chart(
        "yaw_rate.png",
        "Yaw rate",
        "yaw rate (deg/s)",
        &|r| r.plant.state.yaw_rate_radps.to_degrees(),
        None,
    )?;
    chart(
        "sideslip.png",
        "Sideslip angle",
        "β (deg)",
        &|r| r.plant.state.beta_rad.to_degrees(),
        None,
    )?;
    chart(
        "yaw_rate_error.png",
        "Yaw-rate error",
        "φ̇ − φ̇_ref (deg/s)",
        &|r| r.yaw_rate_error_radps().to_degrees(),
        None,
    )?;
    chart(
        "front_wheel_angle.png",
        "Front wheel angle",
        "δ_f (deg)",
        &|r| r.plant.state.delta_rad.to_degrees(),
        None,
    )?;
    if outcomes.iter().any(|o| o.variant.dyc) {
        chart(
            "yaw_moment.png",
            "Direct yaw moment",
            "M_z (N m)",
            &|r| r.dyc.mz_nm,
            None,
        )?;
        chart(
            "phase_plane.png",
            "Stability index |B1 β̇ + B2 β| of eq. 19 (the DYC may act above 1)",
            "index",
            &|r| r.dyc.phase_plane,
            None,
        )?;
    }
    if outcomes.iter().any(|o| o.summary.estimation.is_some()) {
        chart(
            "sideslip_estimate_error.png",
            "Sideslip estimate − truth (0 on ground truth)",
            "β error (deg)",
            &|r| {
                r.estimate
                    .map_or(0.0, |e| (e.beta_rad - r.plant.state.beta_rad).to_degrees())
            },
            None,
        )?;
    }
    chart(
        "ampc_np.png",
        "Prediction horizon",
        "N_p",
        &|r| r.ampc.params.np as f64,
        None,
    )?;
    chart(
        "ampc_qy.png",
        "Weight Q_y",
        "Q_y",
        &|r| r.ampc.params.q_y,
        None,
    )?;
    chart(
        "ampc_r.png",
        "Weight R_Δδ",
        "R_Δδ",
        &|r| r.ampc.params.r_delta,
        None,
    )?;
    chart(
        "speed.png",
        "Longitudinal speed",
        "v_x (km/h)",
        &|r| r.plant.state.vx_mps * 3.6,
        Some((&xv, &|r| r.target_speed_mps * 3.6)),
    )?;
    if outcomes.iter().any(|o| o.variant.dyc) {
        // one 0/1 lane per variant with DYC, stacked so that overlapping signals stay readable
        let with_dyc: Vec<&Outcome> = outcomes.iter().filter(|o| o.variant.dyc).collect();
        let series: Vec<Series<'_>> = with_dyc
            .iter()
            .enumerate()
            .map(|(k, o)| Series {
                label: &o.variant.label,
                points: o
                    .rows
                    .iter()
                    .map(|r| (xv(r), 1.5 * k as f64 + f64::from(u8::from(r.dyc.active))))
                    .collect(),
                reference: false,
            })
            .collect();
        line_chart(
            &out.join("dyc_intervention.png"),
            &format!("Intervention signal of DYC — {}", exp.name),
            x_label,
            "active (0/1), one lane per variant",
            &series,
        )?;
        made.push((
            "dyc_intervention.png".into(),
            "Intervention signal of DYC".into(),
        ));
    }
    // four wheel torques of each variant with DYC (else the last variant)
    let torque_owner = outcomes
        .iter()
        .rev()
        .find(|o| o.variant.dyc)
        .or(outcomes.last());
    if let Some(o) = torque_owner {
        let names = ["FL", "FR", "RL", "RR"];
        let series: Vec<Series<'_>> = (0..4)
            .map(|w| Series {
                label: names[w],
                points: o.rows.iter().map(|r| (xv(r), r.torque_nm[w])).collect(),
                reference: false,
            })
            .collect();
        line_chart(
            &out.join("wheel_torques.png"),
            &format!("Four-wheel torque, {} — {}", o.variant.label, exp.name),
            x_label,
            "T (N m)",
            &series,
        )?;
        made.push((
            "wheel_torques.png".into(),
            format!("Four-wheel torque ({})", o.variant.label),
        ));
    }
    Ok(made)
}
