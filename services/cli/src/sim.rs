//! `ddev sim`: the closed loop in one process, a CSV time series and a summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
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
}

impl Controller {
    /// The embedded MPC config of this controller, when `--mpc-config` is not given.
    pub fn default_config(self) -> (&'static str, &'static str) {
        match self {
            Controller::Ampc => embedded::AMPC,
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
    /// Write `<scenario>_<controller>[_dyc].csv` into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Which controllers, with which configuration files.
#[derive(clap::Args, Clone)]
pub struct VariantArgs {
    #[arg(long, value_enum, default_value = "ampc")]
    pub controller: Controller,
    /// Add LQR direct yaw moment control (the lower layer's M_z).
    #[arg(long)]
    pub dyc: bool,
    /// MPC config file (overrides the --controller default).
    #[arg(long)]
    pub mpc_config: Option<PathBuf>,
    #[arg(long)]
    pub dyc_config: Option<PathBuf>,
    #[arg(long)]
    pub allocator_config: Option<PathBuf>,
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Control period, ms (every stage).
    #[arg(long, default_value_t = 10)]
    pub period_ms: u32,
    /// Inject a fault (repeatable): motor:RL@1.0[..2.5], silent:FR@1.0, solver:every=10;
    /// with `ddev run` also kill:NODE@T, stop:NODE@T+D, crash:NODE@TICK, delay:NODE=MS@every N.
    #[arg(long = "fault", value_name = "SPEC")]
    pub faults: Vec<Fault>,
    /// Where the controllers' state comes from: the plant's ground truth, or the estimator
    /// on the simulated sensors (the scenario's [sensors]).
    #[arg(long, value_enum, default_value = "plant")]
    pub state: StateArg,
    /// Estimator config file (default: configs/controllers/estimator.toml).
    #[arg(long)]
    pub estimator_config: Option<PathBuf>,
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
            estimator: embedded::load_or(self.estimator_config.as_ref(), embedded::ESTIMATOR)?,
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
            Controller::LtvMpc => "ltv_mpc",
        };
        if self.dyc {
            format!("{c}_dyc")
        } else {
            c.to_string()
        }
    }
}

/// The CSV's columns before the estimate's (units in the names).
const STATE_COLUMNS: &[&str] = &[
    "t_s",
    "s_m",
    "x_m",
    "y_m",
    "y_ref_m",
    "lateral_error_m",
    "heading_error_rad",
    "vx_mps",
    "target_speed_mps",
    "yaw_rate_radps",
    "yaw_rate_ref_radps",
    "yaw_rate_error_radps",
    "beta_rad",
    "delta_rad",
    "delta_cmd_rad",
    "np",
    "q_y",
    "r_delta",
    "dyc_active",
    "mz_nm",
    "fx_n",
    "torque_fl_nm",
    "torque_fr_nm",
    "torque_rl_nm",
    "torque_rr_nm",
    "wheels_available",
    "bridge_safe_state",
    "solver_status",
    "solver_iterations",
    "fallback",
    "yaw_rad",
    "vy_mps",
    "beta_rate_radps",
];

/// The CSV header: the run's columns, then the estimate's ([`ESTIMATOR_COLUMNS`]).
pub fn csv_header() -> impl Iterator<Item = &'static str> {
    STATE_COLUMNS.iter().chain(ESTIMATOR_COLUMNS).copied()
}

pub fn csv_record(r: &SimRow) -> Vec<String> {
    let f = |v: f64| format!("{v:.6e}");
    let p = &r.plant;
    let mut v = vec![
        format!("{:.3}", p.state.t_s),
        f(r.ampc.s_m),
        f(p.state.x_m),
        f(p.state.y_m),
        f(r.y_ref_m),
        f(r.lateral_error_m),
        f(r.ampc.heading_error_rad),
        f(p.state.vx_mps),
        f(r.target_speed_mps),
        f(p.state.yaw_rate_radps),
        f(r.dyc.yaw_rate_ref_radps),
        f(r.yaw_rate_error_radps()),
        f(p.state.beta_rad),
        f(p.state.delta_rad),
        f(r.ampc.delta_rad),
        r.ampc.params.np.to_string(),
        f(r.ampc.params.q_y),
        f(r.ampc.params.r_delta),
        u8::from(r.dyc.active).to_string(),
        f(r.dyc.mz_nm),
        f(r.dyc.fx_n),
    ];
    v.extend(r.torque_nm.iter().map(|t| f(*t)));
    v.push(wheels_text(r.available_mask));
    v.push(u8::from(r.bridge_safe_state).to_string());
    v.push(r.ampc.status.name().into());
    v.push(r.ampc.iterations.to_string());
    v.push(r.ampc.fallback.name().into());
    v.extend([p.state.yaw_rad, p.state.vy_mps, p.state.beta_rate_radps].map(f));
    match &r.estimate {
        Some(e) => {
            v.extend(
                [
                    e.x_m,
                    e.y_m,
                    e.yaw_rad,
                    e.vx_mps,
                    e.vy_mps,
                    e.yaw_rate_radps,
                    e.beta_rad,
                    e.beta_rate_radps,
                ]
                .map(f),
            );
            v.push(bits_text(e.validity.0, 4));
            v.push(bits_text(e.sensors_lost, 5));
            v.extend(
                [
                    e.vx_std_mps,
                    e.beta_std_rad,
                    e.yaw_std_rad,
                    e.position_std_m,
                ]
                .map(f),
            );
        }
        None => v.extend(ESTIMATOR_COLUMNS.iter().map(|_| String::new())),
    }
    v
}

/// The low `n` bits of `mask`, bit 0 first: `est_valid` is speed, lateral, yaw, position;
/// `est_sensors_lost` is IMU, wheel speed, steering, GNSS, torque feedback.
pub fn bits_text(mask: u8, n: usize) -> String {
    (0..n)
        .map(|i| if mask & (1 << i) != 0 { '1' } else { '0' })
        .collect()
}

/// A wheel mask (bit i = wheel i) as four digits in the order FL FR RL RR, e.g. `1101`.
pub fn wheels_text(mask: u8) -> String {
    bits_text(mask, 4)
}

/// The columns each stage's message fills (a realtime run leaves them empty on a tick whose
/// message did not come: an outage shows as blank cells, not as made-up values).
pub const AMPC_COLUMNS: &[&str] = &[
    "s_m",
    "y_ref_m",
    "lateral_error_m",
    "heading_error_rad",
    "delta_cmd_rad",
    "np",
    "q_y",
    "r_delta",
    "solver_status",
    "solver_iterations",
    "fallback",
];
pub const DYC_COLUMNS: &[&str] = &[
    "yaw_rate_ref_radps",
    "yaw_rate_error_radps",
    "dyc_active",
    "mz_nm",
    "fx_n",
];
pub const ESTIMATOR_COLUMNS: &[&str] = &[
    "est_x_m",
    "est_y_m",
    "est_yaw_rad",
    "est_vx_mps",
    "est_vy_mps",
    "est_yaw_rate_radps",
    "est_beta_rad",
    "est_beta_rate_radps",
    "est_valid",
    "est_sensors_lost",
    "est_vx_std_mps",
    "est_beta_std_rad",
    "est_yaw_std_rad",
    "est_position_std_m",
];
pub const ALLOCATOR_COLUMNS: &[&str] = &[
    "torque_fl_nm",
    "torque_fr_nm",
    "torque_rl_nm",
    "torque_rr_nm",
    "wheels_available",
];

/// Blank the cells of `columns` in a record of [`csv_header`].
pub fn blank(record: &mut [String], columns: &[&str]) {
    for (cell, name) in record.iter_mut().zip(csv_header()) {
        if columns.contains(&name) {
            cell.clear();
        }
    }
}

/// Run one variant; write its CSV when `csv` is given. Returns the summary and the rows.
pub fn run_variant(
    setup: SimSetup,
    csv: Option<&std::path::Path>,
) -> anyhow::Result<(Summary, Vec<SimRow>, f64)> {
    let mut sim = Simulation::new(setup)?;
    let mut writer = match csv {
        Some(p) => {
            let mut w = csv::Writer::from_path(p)
                .with_context(|| format!("{}: cannot create", p.display()))?;
            w.write_record(csv_header())?;
            Some(w)
        }
        None => None,
    };
    let mut rows = Vec::with_capacity(sim.ticks() as usize);
    let mut err = None;
    let wall = Instant::now();
    let summary = sim.run(|r| {
        rows.push(*r);
        if let Some(w) = writer.as_mut()
            && let Err(e) = w.write_record(csv_record(r))
        {
            err.get_or_insert(e);
        }
    });
    let elapsed = wall.elapsed().as_secs_f64();
    if let Some(e) = err {
        return Err(e.into());
    }
    if let Some(mut w) = writer {
        w.flush()?;
    }
    Ok((summary, rows, elapsed))
}

pub fn print_summary(label: &str, s: &Summary) {
    println!("  {label}");
    println!(
        "    lateral error   RMS {:.4} m   max {:.4} m",
        s.rms_lateral_error_m, s.max_abs_lateral_error_m
    );
    println!(
        "    yaw rate        RMS {:.3} deg/s   yaw-rate error RMS {:.3} deg/s",
        s.rms_yaw_rate_degps, s.rms_yaw_rate_error_degps
    );
    println!(
        "    sideslip        RMS {:.3} deg   max {:.3} deg",
        s.rms_beta_deg, s.max_abs_beta_deg
    );
    println!(
        "    DYC active {:.2} s   solver failures {}   fallbacks {}   final X {:.1} m at {:.2} m/s",
        s.time_dyc_active_s, s.solver_failures, s.fallbacks, s.final_x_m, s.final_speed_mps
    );
    if let Some(e) = &s.estimation {
        println!(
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

pub fn run(args: &Args) -> anyhow::Result<()> {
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
    let (summary, rows, elapsed) = run_variant(setup, csv.as_deref())?;
    println!(
        "ddev sim: {name}, {label} ({} ticks of {} ms, {:.1} s simulated in {:.2} s wall, {:.0}x real time)",
        rows.len(),
        args.variant.period_ms,
        summary.duration_s,
        elapsed,
        summary.duration_s / elapsed.max(1e-9)
    );
    print_summary(&label, &summary);
    for f in &args.variant.faults {
        println!("  fault       {f}");
    }
    if let Some(r) = rows.iter().find(|r| r.available_mask != 0x0F) {
        println!(
            "  wheels      first lost at t = {:.2} s (available FL FR RL RR: {})",
            r.plant.state.t_s,
            wheels_text(r.available_mask)
        );
    }
    if let Some(p) = csv {
        println!("  csv {}", p.display());
    }
    Ok(())
}
