//! The plant's trajectory on the 72 km/h double lane change stays the stored reference: a
//! speed-up of the plant may change floating-point rounding, never the motion. Two runs,
//! each against a reference trajectory in `tests/data/` written by the plant as it was
//! before it was optimised for speed:
//! - the closed loop (AMPC + DYC with the AMPC table of the reference run,
//!   `ampc_table_7b37767.toml`, ground-truth state), every 10 ms tick;
//! - the plant alone, open loop (a sine steer and uneven torques, as `determinism.rs`), so
//!   that a change in the plant cannot hide behind the controllers' feedback.
//!
//! Positions must agree to 1e-9 m, angles to 1e-9 rad, speeds to 1e-9 m/s and rad/s.
//! `DDEV_BLESS_TRAJECTORY=1` writes the files anew: do that only when the model's physics is
//! meant to change, and say why in the commit.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_plant::open_loop::Profile;
use ddev_plant::{Commands, Plant, PlantOutputs, Scenario};
use ddev_sim::Simulation;
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;

const COLUMNS: [&str; 8] = [
    "t_s",
    "x_m",
    "y_m",
    "yaw_rad",
    "vx_mps",
    "vy_mps",
    "yaw_rate_radps",
    "delta_rad",
];
const TOLERANCE: f64 = 1e-9;

fn row(o: &PlantOutputs) -> [f64; 8] {
    let s = &o.state;
    [
        s.t_s,
        s.x_m,
        s.y_m,
        s.yaw_rad,
        s.vx_mps,
        s.vy_mps,
        s.yaw_rate_radps,
        s.delta_rad,
    ]
}

fn closed_loop() -> Vec<[f64; 8]> {
    let mut rows = Vec::new();
    // the controllers of the reference run: the AMPC table it was written with
    let mut setup = support::setup("dlc_72kmh.toml", "ampc.toml", true);
    setup.mpc = ddev_ampc::MpcConfig::load(&file("ampc_table_7b37767.toml")).unwrap();
    Simulation::new(setup)
        .unwrap()
        .run(|r| rows.push(row(&r.plant)));
    rows
}

fn open_loop() -> Vec<[f64; 8]> {
    let params = VehicleParams::paper().unwrap();
    let scenario = Scenario::load(&support::configs().join("scenarios/dlc_72kmh.toml")).unwrap();
    let mut plant = Plant::for_scenario(&params, &scenario);
    let steer = Profile::parse("sine:0.04:0.7@0.5").unwrap();
    let mut rows = Vec::new();
    for _ in 0..600 {
        let u = Commands {
            torque_nm: [60.0, 40.0, 55.0, 35.0],
            delta_rad: steer.at(plant.time_s())[0],
        };
        rows.push(row(&plant.outputs(&u)));
        plant.advance(&u, 10);
    }
    rows
}

fn file(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

fn compare(name: &str, got: &[[f64; 8]]) {
    let path = file(name);
    if std::env::var_os("DDEV_BLESS_TRAJECTORY").is_some() {
        let mut text = COLUMNS.join(",") + "\n";
        for r in got {
            let cells: Vec<String> = r.iter().map(f64::to_string).collect();
            text += &(cells.join(",") + "\n");
        }
        std::fs::write(&path, text).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(COLUMNS.join(",").as_str()),
        "{name}: header"
    );
    let stored: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(stored.len(), got.len(), "{name}: number of ticks");
    let mut worst = [0.0f64; 8];
    for (k, (want, have)) in stored.iter().zip(got).enumerate() {
        assert_eq!(want.len(), 8, "{name}: row {k}");
        for c in 0..8 {
            let d = (want[c] - have[c]).abs();
            worst[c] = worst[c].max(d);
            assert!(
                d <= TOLERANCE,
                "{name}: t = {} s, {}: {} stored, {} now (|diff| {d:e} > {TOLERANCE:e})",
                want[0],
                COLUMNS[c],
                want[c],
                have[c]
            );
        }
    }
    let report: Vec<String> = COLUMNS
        .iter()
        .zip(worst)
        .map(|(c, w)| format!("{c} {w:.1e}"))
        .collect();
    eprintln!(
        "{name}: {} ticks, worst |diff|: {}",
        got.len(),
        report.join(", ")
    );
}

#[test]
fn closed_loop_72kmh_dlc_follows_the_stored_trajectory() {
    compare("dlc_72kmh_closed_loop_trajectory.csv", &closed_loop());
}

#[test]
fn open_loop_plant_on_the_72kmh_road_follows_the_stored_trajectory() {
    compare("dlc_72kmh_open_loop_trajectory.csv", &open_loop());
}
