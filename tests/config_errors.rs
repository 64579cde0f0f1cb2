//! Every malformed configuration gives one line naming the file, the field and what is
//! allowed — one row per case, over every kind of file the stack reads: unknown
//! key, wrong type, out of range, missing file, and inconsistent topologies (an input
//! deadline not longer than its period, a cycle deadline longer than the period, a node
//! listed twice, a topic with no publisher).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use std::path::Path;

use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_can::BridgeFile;
use ddev_dyc::DycConfig;
use ddev_estimator::EstimatorConfig;
use ddev_plant::Scenario;
use ddev_stack::Topology;
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::{ConfigError, Validate, load_toml, parse_toml};
use serde::de::DeserializeOwned;

/// `configs/<file>` with `from` replaced by `to` (which must change it), parsed as `T`.
fn edited<T: DeserializeOwned + Validate>(file: &str, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(support::configs().join(file)).unwrap();
    assert!(text.contains(from), "{file} has no {from:?}");
    let name = Path::new(file).file_name().unwrap();
    match parse_toml::<T>(&text.replacen(from, to, 1), Path::new(name)) {
        Ok(_) => panic!("{file}: {from:?} -> {to:?} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_malformed_case_is_one_line_naming_file_field_and_allowed_range() {
    let topology = "deploy/realtime.toml";
    let nodes = r#"nodes = ["can-bridge", "allocator", "dyc", "ampc", "plant"]"#;
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown key (scenario)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "duration_s = 9.0",
                "duration_s = 9.0\ndurtion = 1",
            ),
            "dlc_62kmh.toml:5: durtion: unknown field `durtion`, expected one of",
        ),
        (
            "unknown key (topology)",
            edited::<Topology>(topology, "[can]\n", "[can]\nbitrate = 500000\n"),
            "realtime.toml:17: can.bitrate: unknown field `bitrate`",
        ),
        (
            "wrong type (vehicle)",
            edited::<VehicleParams>(
                "vehicle/paper.toml",
                "mass_kg = 1860.0",
                "mass_kg = \"heavy\"",
            ),
            "paper.toml:5: chassis.mass_kg: invalid type: string \"heavy\", expected f64",
        ),
        (
            "wrong type (bridge)",
            edited::<BridgeFile>("can/bridge.toml", "stale_ticks = 3", "stale_ticks = 2.5"),
            "bridge.toml:4: stale_ticks: invalid type: floating point `2.5`, expected u32",
        ),
        (
            "out of range (vehicle)",
            edited::<VehicleParams>("vehicle/paper.toml", "mass_kg = 1860.0", "mass_kg = -5.0"),
            "paper.toml: chassis.mass_kg = -5: allowed:",
        ),
        (
            "out of range (MPC)",
            edited::<MpcConfig>("controllers/ampc.toml", "max_iter = ", "max_iter = 1 #"),
            "ampc.toml: max_iter = 1: allowed: [5, 1000]",
        ),
        (
            "out of range (DYC)",
            edited::<DycConfig>(
                "controllers/dyc.toml",
                "yaw_rate_limit_factor = 0.85",
                "yaw_rate_limit_factor = 9.0",
            ),
            "dyc.toml: yaw_rate_limit_factor = 9: allowed:",
        ),
        (
            "out of range (allocator)",
            edited::<AllocatorConfig>(
                "controllers/allocator.toml",
                "min_load_fraction = 0.05",
                "min_load_fraction = 1.5",
            ),
            "allocator.toml: min_load_fraction = 1.5: allowed: [0, 1]",
        ),
        (
            "out of range (bridge)",
            edited::<BridgeFile>("can/bridge.toml", "stale_ticks = 3", "stale_ticks = 0"),
            "bridge.toml: stale_ticks = 0: allowed: [1, 100]",
        ),
        (
            "out of range (scenario fault)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[[faults]]\nkind = \"motor\"\nwheel = \"RL\"\nat_s = 99.0\n\n[path]",
            ),
            "dlc_62kmh.toml: faults[0].at_s = 99: allowed: [0, 9]",
        ),
        (
            "unknown wheel (scenario fault)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[[faults]]\nkind = \"motor\"\nwheel = \"XL\"\nat_s = 1.0\n\n[path]",
            ),
            "dlc_62kmh.toml:8: faults.wheel: unknown variant `XL`, expected one of `FL`, `FR`, `RL`, `RR`",
        ),
        (
            "inverter fault without its wheel (scenario fault)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[[faults]]\nkind = \"motor\"\nat_s = 1.0\n\n[path]",
            ),
            "dlc_62kmh.toml: faults[0].wheel = (none): allowed: FL, FR, RL or RR",
        ),
        (
            "steering fault with a wheel (scenario fault)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[[faults]]\nkind = \"steering_stuck\"\nwheel = \"FL\"\nat_s = 1.0\n\n[path]",
            ),
            "dlc_62kmh.toml: faults[0].wheel = FL: allowed: none",
        ),
        (
            "unknown key (estimator)",
            edited::<EstimatorConfig>(
                "controllers/estimator.toml",
                "[gate]\n",
                "[gate]\nsigmas = 3\n",
            ),
            "estimator.toml:",
        ),
        (
            "out of range (estimator)",
            edited::<EstimatorConfig>("controllers/estimator.toml", "sigma = 5.0", "sigma = -1.0"),
            "estimator.toml: gate.sigma = -1: allowed:",
        ),
        (
            "out of range (scenario sensors)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[sensors.gnss]\nlatency_s = 2.0\n\n[path]",
            ),
            "dlc_62kmh.toml: sensors.gnss.latency_s = 2: allowed: [0, 0.5]",
        ),
        (
            "unknown sensor (scenario sensor fault)",
            edited::<Scenario>(
                "scenarios/dlc_62kmh.toml",
                "[path]",
                "[[sensor_faults]]\nsensor = \"lidar\"\nkind = \"stop\"\nat_s = 1.0\n\n[path]",
            ),
            "dlc_62kmh.toml:7: sensor_faults.sensor: unknown variant `lidar`, expected one of `imu`",
        ),
        (
            "estimator state source without the estimator node",
            edited::<Topology>(
                topology,
                "state_source = \"plant\"",
                "state_source = \"estimator\"",
            ),
            "realtime.toml: state_source = estimator: allowed: \"estimator\" exactly when the estimator is in nodes",
        ),
        (
            "missing file",
            load_toml::<Scenario>(Path::new("no/such/scenario.toml"))
                .unwrap_err()
                .to_string(),
            "no/such/scenario.toml: cannot read: No such file or directory",
        ),
        (
            "input deadline not longer than the period",
            edited::<Topology>(
                topology,
                "deadline_tolerance_ms = 2.0",
                "deadline_tolerance_ms = -3.0",
            ),
            "realtime.toml: deadline_tolerance_ms = -3: allowed: (0, 1000] (an input's deadline, the period plus this, must be longer than its period)",
        ),
        (
            "cycle deadline longer than the period",
            {
                let t: Topology = load_toml(&support::configs().join(topology)).unwrap();
                let t = Topology {
                    budgets: ddev_stack::spec::Budgets {
                        end_to_end_us: 15_000.0,
                        ..t.budgets
                    },
                    ..t
                };
                let cause = t.check_period(10).unwrap_err();
                ConfigError::Invalid {
                    file: "realtime.toml".into(),
                    cause,
                }
                .to_string()
            },
            "realtime.toml: budgets.end_to_end_us = 15000: allowed: at most the control period, 10000 µs",
        ),
        (
            "node listed twice",
            edited::<Topology>(
                topology,
                nodes,
                r#"nodes = ["can-bridge", "allocator", "dyc", "dyc", "ampc", "plant"]"#,
            ),
            "realtime.toml: nodes = dyc: allowed: each node once (it is listed twice)",
        ),
        (
            "topic with no publisher",
            edited::<Topology>(
                topology,
                nodes,
                r#"nodes = ["can-bridge", "allocator", "ampc", "plant"]"#,
            ),
            "realtime.toml: nodes = [can-bridge, allocator, ampc, plant]: allowed: a topology where every topic read has its publisher; ddev/dyc/chassis_demand (read by allocator) needs dyc",
        ),
        (
            "unknown node",
            edited::<Topology>(
                topology,
                nodes,
                r#"nodes = ["can-bridge", "brakes", "plant"]"#,
            ),
            "realtime.toml:11: nodes: \"brakes\": not a node (allowed: one of can-bridge, allocator, dyc, ampc, estimator, gnss, plant)",
        ),
        (
            "a gnss node where the plant publishes the fix",
            edited::<Topology>(
                topology,
                nodes,
                r#"nodes = ["can-bridge", "allocator", "dyc", "ampc", "gnss", "plant"]"#,
            ),
            "realtime.toml: nodes = [can-bridge, allocator, dyc, ampc, gnss, plant]: allowed: the gnss node exactly with the sensors on the vehicle's lines",
        ),
        (
            "a huge GNSS age",
            edited::<Topology>("deploy/hil.toml", "max_age_s = 0.2", "max_age_s = 1e300"),
            "hil.toml: gnss.max_age_s = 1e300: allowed: (0, 10]",
        ),
        (
            "a line speed no UART has",
            edited::<Topology>("deploy/hil.toml", "baud = 115200", "baud = 115201"),
            "hil.toml: gnss.baud = 115201: allowed: one of [4800, 9600",
        ),
    ];
    let mut failed = Vec::new();
    for (case, got, want) in &cases {
        if !got.starts_with(want) || got.contains('\n') {
            failed.push(format!("{case}:\n   got  {got:?}\n   want {want:?}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
