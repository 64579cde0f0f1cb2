//! `ddev open-loop`: the plant driven by time profiles, for checking it against other models.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use ddev_plant::open_loop::Profile;
use ddev_plant::{Commands, Plant, PlantOutputs, Scenario};
use ddev_vehicle::GRAVITY_MPS2;
use ddev_vehicle::columns::{
    AX_MPS2, AY_MPS2, BETA_RAD, DELTA_RAD, StateColumn, T_S, VX_MPS, VY_MPS, X_M, Y_M, YAW_RAD,
    YAW_RATE_RADPS,
};

const DEFAULT_SCENARIO: (&str, &str) = ddev_vehicle::config::embedded::SCENARIO_OPEN_LOOP;

#[derive(Clone)]
pub struct OpenLoopOptions {
    /// Scenario TOML (path, speed, friction, initial state, duration); default: embedded
    /// straight road at 72 km/h on mu = 0.9.
    pub scenario: Option<PathBuf>,
    /// Road-wheel steering profile, rad: const:V | step:V[@T0] | sine:AMP:FREQ_HZ[@T0] |
    /// ramp:RATE[:LIMIT][@T0] | csv:FILE (t,delta).
    pub steer: String,
    /// Hub-motor torque profile per wheel, N m (same forms; csv may give t,FL,FR,RL,RR).
    /// The default balances drag and rolling resistance near 72 km/h.
    pub torque: String,
    /// Write the time series here (its columns: docs/open-loop.md).
    pub csv: Option<PathBuf>,
    /// Sample period of the CSV, ms (the plant integrates at 1 ms).
    pub sample_ms: u32,
    /// Override the scenario's duration, s.
    pub duration: Option<f64>,
    /// Vehicle parameter file; default: the paper's vehicle (configs/vehicle/paper.toml).
    pub vehicle: Option<PathBuf>,
}

/// The state's columns of the CSV, in file order; the wheels' follow, four of each.
const STATE: [StateColumn; 11] = [
    T_S,
    X_M,
    Y_M,
    YAW_RAD,
    VX_MPS,
    VY_MPS,
    YAW_RATE_RADPS,
    BETA_RAD,
    AX_MPS2,
    AY_MPS2,
    DELTA_RAD,
];

/// Column names of the CSV, with units.
pub fn csv_header() -> Vec<String> {
    let mut h: Vec<String> = STATE.iter().map(|c| c.name.to_string()).collect();
    for (prefix, unit) in [
        ("wheel_speed", "radps"),
        ("fz", "n"),
        ("slip_ratio", ""),
        ("slip_angle", "rad"),
        ("motor_torque", "nm"),
    ] {
        for w in ["fl", "fr", "rl", "rr"] {
            h.push(if unit.is_empty() {
                format!("{prefix}_{w}")
            } else {
                format!("{prefix}_{w}_{unit}")
            });
        }
    }
    h
}

fn csv_row(o: &PlantOutputs) -> Vec<f64> {
    let mut r: Vec<f64> = STATE.iter().map(|c| (c.get)(&o.state)).collect();
    for a in [
        o.state.wheel_speed_radps,
        o.state.wheel_load_n,
        o.wheels.slip_ratio,
        o.wheels.slip_angle_rad,
        o.wheels.motor_torque_nm,
    ] {
        r.extend_from_slice(&a);
    }
    r
}

pub fn run(args: &OpenLoopOptions) -> anyhow::Result<()> {
    let scenario = ddev_variant::load_scenario(args.scenario.as_ref(), DEFAULT_SCENARIO)?;
    let params = ddev_variant::load_vehicle(args.vehicle.as_ref())?;
    let steer = Profile::parse(&args.steer)?;
    let torque = Profile::parse(&args.torque)?;
    let duration = args.duration.unwrap_or(scenario.duration_s);
    anyhow::ensure!(
        duration.is_finite() && duration > 0.0 && duration <= 3600.0,
        "--duration {duration}: allowed (0, 3600] s"
    );
    anyhow::ensure!(args.sample_ms >= 1, "--sample-ms must be at least 1");

    let writer = match &args.csv {
        Some(p) => {
            let mut w = csv::Writer::from_path(p)
                .with_context(|| format!("{}: cannot create", p.display()))?;
            w.write_record(csv_header())?;
            Some(w)
        }
        None => None,
    };

    let mut plant = Plant::for_scenario(&params, &scenario);
    let wall = Instant::now();
    let (stats, rows) = simulate(
        &mut plant,
        &steer,
        &torque,
        duration,
        args.sample_ms,
        writer,
    )?;
    let elapsed = wall.elapsed().as_secs_f64();
    print_result(args, &scenario, &plant, &stats, duration, elapsed);
    if let Some(p) = &args.csv {
        ddev_runtime::outln!(
            "  csv        {} ({rows} rows x {} columns, every {} ms)",
            p.display(),
            csv_header().len(),
            args.sample_ms
        );
    }
    Ok(())
}

/// The open-loop run: the profiles applied every plant step, a sample every `sample_ms`
/// (and the last) into the stats and the CSV. Returns the stats and the rows written.
fn simulate(
    plant: &mut Plant,
    steer: &Profile,
    torque: &Profile,
    duration: f64,
    sample_ms: u32,
    mut writer: Option<csv::Writer<std::fs::File>>,
) -> anyhow::Result<(Stats, usize)> {
    let every = plant.steps_per(f64::from(sample_ms) / 1000.0);
    let steps = (duration / plant.dt()).round() as usize;
    let mut stats = Stats::default();
    let mut rows = 0usize;
    for k in 0..=steps {
        let t = plant.time_s();
        let tq = torque.at(t);
        let u = Commands {
            torque_nm: tq,
            delta_rad: steer.at(t)[0],
        };
        if k % every == 0 || k == steps {
            let o = plant.outputs(&u);
            stats.add(&o);
            if let Some(w) = writer.as_mut() {
                w.serialize(csv_row(&o))?;
                rows += 1;
            }
        }
        if k < steps {
            plant.advance(&u, 1);
        }
    }
    if let Some(mut w) = writer {
        w.flush()?;
    }
    Ok((stats, rows))
}

fn print_result(
    args: &OpenLoopOptions,
    scenario: &Scenario,
    plant: &Plant,
    stats: &Stats,
    duration: f64,
    elapsed: f64,
) {
    let last = plant.outputs(&Commands::default());
    ddev_runtime::outln!(
        "ddev open-loop: {} ({}), {:.1} s simulated in {:.1} ms ({:.0}x real time incl. output)",
        scenario.name,
        scenario.description,
        duration,
        elapsed * 1e3,
        duration / elapsed.max(1e-9)
    );
    ddev_runtime::outln!(
        "  steer {}   torque {}   friction {:?}",
        args.steer,
        args.torque,
        scenario.friction
    );
    ddev_runtime::outln!(
        "  final      X = {:.2} m   Y = {:.3} m   yaw = {:.4} rad   vx = {:.3} m/s ({:.1} km/h)",
        last.state.x_m,
        last.state.y_m,
        last.state.yaw_rad,
        last.state.vx_mps,
        last.state.vx_mps * 3.6
    );
    ddev_runtime::outln!(
        "  peak       |ay| = {:.3} m/s^2 ({:.3} g)   |yaw rate| = {:.4} rad/s   |beta| = {:.3} deg   |slip angle| = {:.3} deg",
        stats.ay,
        stats.ay / GRAVITY_MPS2,
        stats.r,
        stats.beta.to_degrees(),
        stats.alpha.to_degrees()
    );
    ddev_runtime::outln!(
        "  end        yaw rate = {:.4} rad/s   ay = {:.3} m/s^2   delta = {:.4} rad   r/delta = {}",
        last.state.yaw_rate_radps,
        last.state.ay_mps2,
        last.state.delta_rad,
        if last.state.delta_rad.abs() > 1e-6 {
            format!(
                "{:.3} 1/s",
                last.state.yaw_rate_radps / last.state.delta_rad
            )
        } else {
            "n/a".into()
        }
    );
}

#[derive(Default)]
struct Stats {
    ay: f64,
    r: f64,
    beta: f64,
    alpha: f64,
}

impl Stats {
    fn add(&mut self, o: &PlantOutputs) {
        self.ay = self.ay.max(o.state.ay_mps2.abs());
        self.r = self.r.max(o.state.yaw_rate_radps.abs());
        self.beta = self.beta.max(o.state.beta_rad.abs());
        self.alpha = o
            .wheels
            .slip_angle_rad
            .iter()
            .fold(self.alpha, |m, a| m.max(a.abs()));
    }
}
