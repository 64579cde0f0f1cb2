//! `ddev sim`: the closed loop in one process, a CSV time series and a summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use ddev_sim::{SimRow, SimSetup, Simulation, Summary};

use ddev_variant::plant_fmu;
use ddev_variant::{print_cones, print_summary, summary_json};

#[derive(Clone)]
pub struct SimOptions {
    /// Scenario TOML; default: the embedded 72 km/h double lane change on mu = 0.6.
    pub scenario: Option<PathBuf>,
    pub variant: ddev_variant::Variant,
    /// Write `<scenario>_<controller>[_dyc].csv` and its `.mcap` recording into this folder.
    pub out: Option<PathBuf>,
    /// With --out: no MCAP recording (the CSV only).
    pub no_mcap: bool,
    /// Print the CSV's columns (name, unit, the stage that fills it) and exit.
    pub columns: bool,
    /// Print the summary as one JSON object (stdout) instead of the text lines.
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

/// One `ddev sim` run, done: what its report prints.
struct Done {
    name: String,
    label: String,
    params: ddev_vehicle::VehicleParams,
    course: ddev_vehicle::PathSpec,
    plant_fmu: Option<PathBuf>,
    summary: Summary,
    rows: Vec<SimRow>,
    elapsed: f64,
    csv: Option<PathBuf>,
    /// The MCAP recording's line, or why it is incomplete (None: not recorded).
    mcap: Option<Result<String, String>>,
}

pub fn run(args: &SimOptions) -> anyhow::Result<()> {
    if args.columns {
        ddev_runtime::out!("{}", ddev_record::csv_schema::describe());
        return Ok(());
    }
    if let Some(f) = args.variant.faults.iter().find(|f| f.needs_processes()) {
        anyhow::bail!("--fault {f:?}: a process fault needs `ddev run` (separate processes)");
    }
    let done = simulate(args)?;
    if args.json {
        print_json(args, &done);
    } else {
        print_text(args, &done);
    }
    match done.mcap {
        Some(Err(e)) => anyhow::bail!("the MCAP recording is incomplete: {e}"),
        _ => Ok(()),
    }
}

/// The run, its CSV and (unless `no_mcap`) its MCAP recording beside it.
fn simulate(args: &SimOptions) -> anyhow::Result<Done> {
    let variant = &args.variant;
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
    Ok(Done {
        name,
        label,
        params,
        course,
        plant_fmu,
        summary,
        rows,
        elapsed,
        csv,
        mcap,
    })
}

/// `--json`: the summary as one object, with the cones and the files written.
fn print_json(args: &SimOptions, d: &Done) {
    let score = ddev_sim::cone_score(&d.params, &d.course, &d.rows);
    let mut j = summary_json(
        &d.name,
        &d.label,
        args.variant.period_ms,
        &d.summary,
        d.elapsed,
        d.rows.len() as u64,
    );
    j["iso_cones_struck"] = score.as_ref().map(|s| s.strikes().len()).into();
    j["iso_passed"] = score.as_ref().map(|s| s.passed()).into();
    j["csv"] = d.csv.as_ref().map(|p| p.display().to_string()).into();
    j["mcap"] = match &d.mcap {
        Some(Ok(_)) => d
            .csv
            .as_ref()
            .map(|p| p.with_extension("mcap").display().to_string()),
        _ => None,
    }
    .into();
    j["plant_fmu"] = d.plant_fmu.as_ref().map(|p| p.display().to_string()).into();
    ddev_runtime::outln!("{j}");
}

/// The text report: the run's line, the summary, cones, faults, lost wheels, the files.
fn print_text(args: &SimOptions, d: &Done) {
    ddev_runtime::outln!(
        "ddev sim: {}, {} ({} ticks of {} ms, {:.1} s simulated in {:.2} s wall, {:.0}x real time)",
        d.name,
        d.label,
        d.rows.len(),
        args.variant.period_ms,
        d.summary.duration_s,
        d.elapsed,
        d.summary.duration_s / d.elapsed.max(1e-9)
    );
    if let Some(fmu) = &d.plant_fmu {
        ddev_runtime::outln!(
            "  plant       FMU {} (FMI 2.0 co-simulation)",
            fmu.display()
        );
    }
    print_summary(&d.label, &d.summary);
    if let Some(score) = ddev_sim::cone_score(&d.params, &d.course, &d.rows) {
        print_cones(&score);
    }
    for f in &args.variant.faults {
        ddev_runtime::outln!("  fault       {f}");
    }
    if let Some(r) = d.rows.iter().find(|r| r.available_mask != 0x0F) {
        ddev_runtime::outln!(
            "  wheels      first lost at t = {:.2} s (available FL FR RL RR: {})",
            r.plant.state.t_s,
            ddev_record::csv_schema::wheels_text(r.available_mask)
        );
    }
    match &d.csv {
        Some(p) => ddev_runtime::outln!("  csv {}", p.display()),
        None => ddev_runtime::outln!(
            "  no files written: --out DIR writes the time series (CSV) and its MCAP recording"
        ),
    }
    if let Some(Ok(line)) = &d.mcap {
        ddev_runtime::outln!("{line}");
    }
}
