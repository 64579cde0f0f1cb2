//! `ddev sim`: the closed loop in one process, a CSV time series and a summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use ddev_fmi::host::FmuPlant;
use ddev_sim::{SimRow, SimSetup, Simulation, Summary};

use crate::embedded;
use crate::fault::Fault;

/// Which upper-layer controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Controller {
    /// LTV MPC with fixed parameters (default file: ltv_mpc_40kmh.toml).
    #[value(name = "ltv_mpc")]
    LtvMpc,
    /// Adaptive MPC: Np, Qy, R_delta from speed (ampc.toml).
    Ampc,
    /// Friction-aware AMPC: Np, Qy, R_delta from speed and the road μ it is told
    /// (ampc_mu.toml).
    #[value(name = "ampc_mu")]
    AmpcMu,
}

impl Controller {
    /// The embedded MPC config of this controller, when `--mpc-config` is not given.
    pub fn default_config(self) -> (&'static str, &'static str) {
        match self {
            Controller::Ampc => embedded::AMPC,
            Controller::AmpcMu => embedded::AMPC_MU,
            Controller::LtvMpc => embedded::LTV_MPC_40,
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML; default: the embedded 72 km/h double lane change on mu = 0.6.
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: VariantArgs,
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

/// The one description of a variant — which controllers, with which configuration files,
/// faults and state source: the flags of `sim`, `run` and `explain`, and what `compare` and
/// `tune-ampc` build from [`Default`] (which equals the flags' defaults; a test holds it).
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct VariantArgs {
    /// Upper-layer steering controller.
    #[arg(long, value_enum, default_value = "ampc")]
    pub controller: Controller,
    /// Add LQR direct yaw moment control (the lower layer's M_z).
    #[arg(long)]
    pub dyc: bool,
    /// MPC config file (overrides the --controller default).
    #[arg(long)]
    pub mpc_config: Option<PathBuf>,
    /// DYC config file (default: the embedded configs/controllers/dyc.toml).
    #[arg(long)]
    pub dyc_config: Option<PathBuf>,
    /// Torque allocator config file (default: the embedded configs/controllers/allocator.toml).
    #[arg(long)]
    pub allocator_config: Option<PathBuf>,
    /// Vehicle parameter file (default: the paper's vehicle, configs/vehicle/paper.toml).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Control period, ms (every stage).
    #[arg(long, default_value_t = 10)]
    pub period_ms: u32,
    #[arg(long = "fault", value_name = "SPEC", help = crate::fault::HELP)]
    pub faults: Vec<Fault>,
    /// Where the controllers' state comes from: the plant's ground truth, or the estimator
    /// on the simulated sensors (the scenario's [sensors]).
    #[arg(long, value_enum, default_value = "plant")]
    pub state: StateArg,
    /// Estimator config file (default: configs/controllers/estimator.toml).
    #[arg(long)]
    pub estimator_config: Option<PathBuf>,
    /// On estimated state, how the sensors reach the estimator: `bus` (their CAN frames
    /// through the bridge's gateway, as on the vehicle; the default) or `direct` (unquantised,
    /// for the figures without the bus). `ddev run`: default the topology's `[can] sensors`.
    #[arg(long, value_enum)]
    pub sensors: Option<SensorArg>,
}

/// `--sensors bus|direct`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SensorArg {
    Bus,
    Direct,
}

impl From<SensorArg> for ddev_vehicle::SensorLink {
    fn from(s: SensorArg) -> Self {
        match s {
            SensorArg::Bus => ddev_vehicle::SensorLink::Bus,
            SensorArg::Direct => ddev_vehicle::SensorLink::Direct,
        }
    }
}

/// `--state plant|estimator`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StateArg {
    Plant,
    Estimator,
}

impl From<StateArg> for ddev_vehicle::StateSource {
    fn from(s: StateArg) -> Self {
        match s {
            StateArg::Plant => ddev_vehicle::StateSource::Plant,
            StateArg::Estimator => ddev_vehicle::StateSource::Estimator,
        }
    }
}

impl Default for VariantArgs {
    fn default() -> Self {
        Self {
            controller: Controller::Ampc,
            dyc: false,
            mpc_config: None,
            dyc_config: None,
            allocator_config: None,
            vehicle: None,
            period_ms: 10,
            faults: Vec::new(),
            state: StateArg::Plant,
            estimator_config: None,
            sensors: None,
        }
    }
}

impl VariantArgs {
    /// The closed-loop set-up for `scenario` (None: the embedded default).
    pub fn setup(&self, scenario: Option<&PathBuf>) -> anyhow::Result<SimSetup> {
        ddev_runtime::spec::check_period_ms("--period-ms", self.period_ms)?;
        let mut setup = SimSetup {
            params: crate::load_vehicle(self.vehicle.as_ref())?,
            scenario: crate::load_scenario(scenario, embedded::SCENARIO_DLC_72)?,
            mpc: embedded::load_or(self.mpc_config.as_ref(), self.controller.default_config())?,
            dyc: embedded::load_or(self.dyc_config.as_ref(), embedded::DYC)?,
            allocator: embedded::load_or(self.allocator_config.as_ref(), embedded::ALLOCATOR)?,
            bridge: embedded::load_or(None, embedded::BRIDGE)?,
            dyc_enabled: self.dyc,
            control_period_s: f64::from(self.period_ms) / 1000.0,
            solver_fault_every: 0,
            state_source: self.state.into(),
            sensor_link: self.sensors.map(Into::into).unwrap_or_default(),
            estimator: embedded::load_or(self.estimator_config.as_ref(), embedded::ESTIMATOR)?,
            mismatch: ddev_sim::Mismatch::default(),
        };
        crate::fault::apply_to_setup(&self.faults, &mut setup);
        ddev_vehicle::config::Validate::validate(&setup.scenario)
            .map_err(|e| anyhow::anyhow!("--fault: {e}"))?;
        Ok(setup)
    }

    /// `ampc`, `ltv_mpc_dyc`, …
    pub fn label(&self) -> String {
        let c = match self.controller {
            Controller::Ampc => "ampc",
            Controller::AmpcMu => "ampc_mu",
            Controller::LtvMpc => "ltv_mpc",
        };
        if self.dyc {
            format!("{c}_dyc")
        } else {
            c.to_string()
        }
    }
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

/// The scenario's `[plant] fmu`, opened and initialised (None: our two-track plant); what
/// it lacks of our outputs is said once.
pub fn plant_fmu(scenario: &ddev_plant::Scenario) -> anyhow::Result<Option<FmuPlant>> {
    let Some(fmu) = &scenario.plant.fmu else {
        return Ok(None);
    };
    let plant = FmuPlant::open(fmu, &scenario.plant.variables)
        .with_context(|| format!("[plant] fmu = {}", fmu.display()))?;
    if !plant.absent.is_empty() {
        ddev_runtime::errln!(
            "note: the plant FMU has no {}: held at 0 (a motor torque: the command)",
            plant.absent.join(", ")
        );
    }
    Ok(Some(plant))
}

/// `ddev sim --json`: the summary's figures under their names, with units in the names.
pub fn summary_json(
    scenario: &str,
    label: &str,
    period_ms: u32,
    s: &Summary,
    wall_s: f64,
    ticks: u64,
) -> serde_json::Value {
    let est = s.estimation.as_ref().map(|e| {
        serde_json::json!({
            "rms_beta_deg": e.rms_beta_deg, "max_abs_beta_deg": e.max_abs_beta_deg,
            "rms_beta_rate_degps": e.rms_beta_rate_degps, "rms_vx_mps": e.rms_vx_mps,
            "rms_yaw_rate_degps": e.rms_yaw_rate_degps, "rms_yaw_deg": e.rms_yaw_deg,
            "rms_position_m": e.rms_position_m, "invalid_ticks": e.invalid_ticks,
        })
    });
    serde_json::json!({
        "scenario": scenario, "variant": label, "ticks": ticks, "period_ms": period_ms,
        "simulated_s": s.duration_s, "wall_s": wall_s,
        "rms_lateral_error_m": s.rms_lateral_error_m,
        "max_abs_lateral_error_m": s.max_abs_lateral_error_m,
        "rms_yaw_rate_degps": s.rms_yaw_rate_degps,
        "rms_yaw_rate_error_degps": s.rms_yaw_rate_error_degps,
        "rms_beta_deg": s.rms_beta_deg, "max_abs_beta_deg": s.max_abs_beta_deg,
        "dyc_active_s": s.time_dyc_active_s, "solver_failures": s.solver_failures,
        "fallbacks": s.fallbacks, "final_x_m": s.final_x_m, "final_speed_mps": s.final_speed_mps,
        "steering_fallback_from_s": s.steering_fallback_from_s,
        "steering_fallback_s": s.steering_fallback_s,
        "estimation": est,
    })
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
    let setup = args.variant.setup(args.scenario.as_ref())?;
    let label = args.variant.label();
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        variant: VariantArgs,
    }

    #[test]
    fn the_default_variant_is_the_flags_defaults() {
        assert_eq!(Flags::parse_from(["ddev"]).variant, VariantArgs::default());
        let v = Flags::parse_from(["ddev", "--dyc", "--controller", "ltv_mpc"]).variant;
        assert_eq!(v.label(), "ltv_mpc_dyc");
        assert_eq!(v.controller.default_config(), embedded::LTV_MPC_40);
    }
}
