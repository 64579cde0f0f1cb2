//! `ddev sim`: the closed loop in one process, a CSV time series and a summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use ddev_sim::{SimRow, SimSetup, Simulation, Summary};

use ddev_variant::plant_fmu;
use ddev_variant::summary_json;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML; default: the embedded 72 km/h double lane change on mu = 0.6.
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: crate::command::variant_args::VariantArgs,
    /// Write `<scenario>_<controller>[_dyc].csv` and its `.mcap` recording into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --out: no MCAP recording (the CSV only).
    #[arg(long)]
    pub no_mcap: bool,
    /// Print the CSV's columns (name, unit, the stage that fills it) and exit.
    #[arg(long)]
    pub columns: bool,
    /// Print the summary as one JSON object (stdout) instead of the text lines.
    #[arg(long)]
    pub json: bool,
}

/// Run one variant; write its CSV when `csv` is given (after the loop, from the kept rows:
/// the timed loop formats nothing). Returns the summary, the rows and the loop's wall time.
pub fn run_variant(
    setup: SimSetup,
    csv: Option<&std::path::Path>,
) -> anyhow::Result<(Summary, Vec<SimRow>, f64)> {
    let mut sim = match plant_fmu(&setup.scenario)? {
        Some(plant) => Simulation::with_external_plant(setup, Box::new(plant))?,
        None => Simulation::new(setup)?,
    };
    // created before the run: a folder that cannot take it fails now, not after the run
    let writer = match csv {
        Some(p) => Some(csv_writer(p)?),
        None => None,
    };
    let mut rows = Vec::with_capacity(sim.ticks() as usize);
    let wall = Instant::now();
    let summary = sim.run(|r| rows.push(*r));
    let elapsed = wall.elapsed().as_secs_f64();
    if let Some(w) = writer {
        write_rows(w, &rows)?;
    }
    if let Some(f) = sim.failure() {
        anyhow::bail!(
            "{f}: run ended after {} of {} ticks{}",
            rows.len(),
            sim.ticks(),
            if csv.is_some() {
                " (the CSV holds them)"
            } else {
                ""
            }
        );
    }
    Ok((summary, rows, elapsed))
}

/// Write `rows` as the CSV of [`ddev_record::csv_schema`] to `path`.
pub fn write_csv(path: &std::path::Path, rows: &[SimRow]) -> anyhow::Result<()> {
    write_rows(csv_writer(path)?, rows)
}

fn csv_writer(path: &std::path::Path) -> anyhow::Result<csv::Writer<std::fs::File>> {
    let mut w = csv::Writer::from_path(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    w.write_record(ddev_record::csv_schema::header())?;
    Ok(w)
}

fn write_rows(mut w: csv::Writer<std::fs::File>, rows: &[SimRow]) -> anyhow::Result<()> {
    for r in rows {
        w.write_record(ddev_record::csv_schema::record(r))?;
    }
    w.flush()?;
    Ok(())
}

pub fn print_summary(label: &str, s: &Summary) {
    ddev_runtime::outln!("  {label}");
    ddev_runtime::outln!(
        "    lateral error   RMS {:.4} m   max {:.4} m",
        s.rms_lateral_error_m,
        s.max_abs_lateral_error_m
    );
    ddev_runtime::outln!(
        "    yaw rate        RMS {:.3} deg/s   yaw-rate error RMS {:.3} deg/s",
        s.rms_yaw_rate_degps,
        s.rms_yaw_rate_error_degps
    );
    ddev_runtime::outln!(
        "    sideslip        RMS {:.3} deg   max {:.3} deg",
        s.rms_beta_deg,
        s.max_abs_beta_deg
    );
    ddev_runtime::outln!(
        "    DYC active {:.2} s   solver failures {}   fallbacks {}   final X {:.1} m at {:.2} m/s",
        s.time_dyc_active_s,
        s.solver_failures,
        s.fallbacks,
        s.final_x_m,
        s.final_speed_mps
    );
    if let Some(from) = s.steering_fallback_from_s {
        ddev_runtime::outln!(
            "    steering fallback engaged at t = {from:.2} s, {:.2} s in all (path tracked by yaw moment)",
            s.steering_fallback_s
        );
    }
    if let Some(e) = &s.estimation {
        ddev_runtime::outln!(
            "    estimate − truth  RMS: beta {:.3} deg (max {:.3})  beta rate {:.3} deg/s  vx {:.4} m/s  yaw rate {:.3} deg/s  yaw {:.3} deg  position {:.3} m;  {} tick(s) with a part invalid",
            e.rms_beta_deg,
            e.max_abs_beta_deg,
            e.rms_beta_rate_degps,
            e.rms_vx_mps,
            e.rms_yaw_rate_degps,
            e.rms_yaw_deg,
            e.rms_position_m,
            e.invalid_ticks
        );
    }
}

/// The cone line of an ISO 3888 run: passed, or how many cones and which first.
pub fn print_cones(score: &ddev_vehicle::path::cones::ConeScore) {
    let strikes = score.strikes();
    let verdict = if score.passed() { "passed" } else { "failed" };
    match strikes.first() {
        None => ddev_runtime::out!("    cones           none of {} struck", score.cones().len()),
        Some(first) => ddev_runtime::out!(
            "    cones           {} of {} struck (first at t = {:.2} s: {})",
            strikes.len(),
            score.cones().len(),
            first.t_s,
            first.cone
        ),
    }
    let missed = score.missed_gates();
    if !missed.is_empty() {
        ddev_runtime::out!(", gates missed (CG outside the lane) {missed:?}");
    }
    ddev_runtime::outln!(": {verdict}");
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    if args.columns {
        ddev_runtime::out!("{}", ddev_record::csv_schema::describe());
        return Ok(());
    }
    if let Some(f) = args.variant.faults.iter().find(|f| f.needs_processes()) {
        anyhow::bail!("--fault {f:?}: a process fault needs `ddev run` (separate processes)");
    }
    let variant = args.variant.variant();
    let setup = variant.setup(args.scenario.as_ref())?;
    let label = variant.label();
    let name = setup.scenario.name.clone();
    let csv = match &args.out {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
            Some(dir.join(format!("{name}_{label}.csv")))
        }
        None => None,
    };
    let (params, course) = (setup.params.clone(), setup.scenario.path.clone());
    let plant_fmu = setup.scenario.plant.fmu.clone();
    let recorded = (!args.no_mcap).then(|| setup.clone());
    let (summary, rows, elapsed) = run_variant(setup, csv.as_deref())?;
    let mcap = match (&csv, recorded) {
        (Some(p), Some(setup)) => Some(crate::sim_mcap::write(
            &p.with_extension("mcap"),
            &setup,
            &rows,
            &label,
        )),
        _ => None,
    };
    if args.json {
        let score = ddev_sim::cone_score(&params, &course, &rows);
        let mut j = summary_json(
            &name,
            &label,
            args.variant.period_ms,
            &summary,
            elapsed,
            rows.len() as u64,
        );
        j["iso_cones_struck"] = score.as_ref().map(|s| s.strikes().len()).into();
        j["iso_passed"] = score.as_ref().map(|s| s.passed()).into();
        j["csv"] = csv.as_ref().map(|p| p.display().to_string()).into();
        j["mcap"] = match &mcap {
            Some(Ok(_)) => csv
                .as_ref()
                .map(|p| p.with_extension("mcap").display().to_string()),
            _ => None,
        }
        .into();
        j["plant_fmu"] = plant_fmu.as_ref().map(|p| p.display().to_string()).into();
        ddev_runtime::outln!("{j}");
        if let Some(Err(e)) = mcap {
            anyhow::bail!("the MCAP recording is incomplete: {e}");
        }
        return Ok(());
    }
    ddev_runtime::outln!(
        "ddev sim: {name}, {label} ({} ticks of {} ms, {:.1} s simulated in {:.2} s wall, {:.0}x real time)",
        rows.len(),
        args.variant.period_ms,
        summary.duration_s,
        elapsed,
        summary.duration_s / elapsed.max(1e-9)
    );
    if let Some(fmu) = &plant_fmu {
        ddev_runtime::outln!(
            "  plant       FMU {} (FMI 2.0 co-simulation)",
            fmu.display()
        );
    }
    print_summary(&label, &summary);
    if let Some(score) = ddev_sim::cone_score(&params, &course, &rows) {
        print_cones(&score);
    }
    for f in &args.variant.faults {
        ddev_runtime::outln!("  fault       {f}");
    }
    if let Some(r) = rows.iter().find(|r| r.available_mask != 0x0F) {
        ddev_runtime::outln!(
            "  wheels      first lost at t = {:.2} s (available FL FR RL RR: {})",
            r.plant.state.t_s,
            ddev_record::csv_schema::wheels_text(r.available_mask)
        );
    }
    if let Some(p) = csv {
        ddev_runtime::outln!("  csv {}", p.display());
    }
    match mcap {
        Some(Ok(line)) => ddev_runtime::outln!("{line}"),
        Some(Err(e)) => anyhow::bail!("the MCAP recording is incomplete: {e}"),
        None => {}
    }
    Ok(())
}
