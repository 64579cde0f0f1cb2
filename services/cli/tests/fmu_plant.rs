//! A vehicle FMU as the plant (issue 21): our plant exported with `ddev export-fmu --plant`
//! and loaded back through a scenario's `[plant] fmu` reproduces the native run's CSV byte
//! for byte, in `ddev sim` and in `ddev run` lockstep; a bad FMU gives one error line before
//! anything starts, and an FMU failing mid-run ends the run with its own message.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{root, text};

fn ddev(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddev-fmu-plant-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The 72 km/h double lane change with `plant` appended.
fn scenario(d: &Path, plant: &str) -> PathBuf {
    let base = std::fs::read_to_string(root().join("configs/scenarios/dlc_72kmh.toml")).unwrap();
    let p = d.join("scenario.toml");
    std::fs::write(&p, format!("{base}\n[plant]\n{plant}\n")).unwrap();
    p
}

fn export_plant(d: &Path) -> PathBuf {
    let fmu = d.join("ddev_plant.fmu");
    common::export_fmu(&["--plant"], &fmu);
    fmu
}

fn only_csv(d: &Path) -> Vec<u8> {
    let csv: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv") && !p.ends_with("plant_trace.csv"))
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("dlc_72kmh")
        })
        .collect();
    assert_eq!(csv.len(), 1, "{csv:?}");
    std::fs::read(&csv[0]).unwrap()
}

#[test]
fn our_plant_as_an_fmu_reproduces_the_native_csv_in_sim_and_in_lockstep_run() {
    let d = dir("same");
    let fmu = export_plant(&d);
    let with_fmu = scenario(&d, &format!("fmu = {:?}", fmu.display().to_string()));
    let native = root().join("configs/scenarios/dlc_72kmh.toml");
    let (a, b, c) = (d.join("native"), d.join("sim_fmu"), d.join("run_fmu"));
    let o = ddev(
        &[
            "sim",
            native.to_str().unwrap(),
            "--dyc",
            "--out",
            a.to_str().unwrap(),
        ],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = ddev(
        &[
            "sim",
            with_fmu.to_str().unwrap(),
            "--dyc",
            "--out",
            b.to_str().unwrap(),
        ],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("plant       FMU"), "{}", text(&o));
    assert!(
        only_csv(&a) == only_csv(&b),
        "ddev sim: FMU plant CSV differs from the native one"
    );
    let prefix = format!("ddevtest_fmuplant_{}_", std::process::id());
    let o = ddev(
        &[
            "run",
            "--scenario",
            with_fmu.to_str().unwrap(),
            "--dyc",
            "--out",
            c.to_str().unwrap(),
            "--prefix",
            &prefix,
        ],
        &d,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        only_csv(&a) == only_csv(&c),
        "ddev run lockstep: FMU plant CSV differs"
    );
    std::fs::remove_dir_all(&d).ok();
}

/// A modelDescription for the C fixture (value references as in failing_vehicle.c).
fn fixture_description(version: &str) -> String {
    let mut vars = String::new();
    let mut add = |name: &str, vr: usize, causality: &str| {
        let start = if causality == "input" {
            r#" start="0""#
        } else {
            ""
        };
        let var = if causality == "input" {
            "continuous"
        } else {
            "discrete"
        };
        vars += &format!(
            "<ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\" variability=\"{var}\"><Real{start}/></ScalarVariable>\n"
        );
    };
    let inputs = [
        "torque_cmd_nm[1]",
        "torque_cmd_nm[2]",
        "torque_cmd_nm[3]",
        "torque_cmd_nm[4]",
        "delta_cmd_rad",
    ];
    let outputs = [
        "x_m",
        "y_m",
        "yaw_rad",
        "vx_mps",
        "vy_mps",
        "yaw_rate_radps",
        "beta_rad",
        "beta_rate_radps",
        "ax_mps2",
        "ay_mps2",
        "delta_rad",
        "distance_m",
        "wheel_speed_radps[1]",
        "wheel_speed_radps[2]",
        "wheel_speed_radps[3]",
        "wheel_speed_radps[4]",
        "wheel_load_n[1]",
        "wheel_load_n[2]",
        "wheel_load_n[3]",
        "wheel_load_n[4]",
    ];
    for (i, n) in inputs.iter().enumerate() {
        add(n, i, "input");
    }
    for (i, n) in outputs.iter().enumerate() {
        add(n, i + 5, "output");
    }
    format!(
        "<?xml version=\"1.0\"?>\n<fmiModelDescription fmiVersion=\"{version}\" modelName=\"failing\" guid=\"{{f}}\">\n<CoSimulation modelIdentifier=\"ddev_fmu\"/>\n<ModelVariables>\n{vars}</ModelVariables>\n</fmiModelDescription>\n"
    )
}

/// The C fixture, failing from step `fail_after` on, as an FMU of FMI `version`.
fn failing_fmu(d: &Path, fail_after: u32, version: &str) -> PathBuf {
    let so = d.join(format!("failing_{fail_after}.so"));
    let c = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/failing_vehicle.c");
    let ok = Command::new("cc")
        .args([
            "-shared",
            "-fPIC",
            "-O1",
            &format!("-DFAIL_AFTER={fail_after}"),
            "-o",
        ])
        .arg(&so)
        .arg(&c)
        .status()
        .unwrap();
    assert!(ok.success(), "cc failed");
    let fmu = d.join(format!("failing_{fail_after}_{version}.fmu"));
    // an FMU is a zip: the description and the library under binaries/linux64 (written here,
    // not by ddev-fmu: a test that links the cdylib crate would build it a second time)
    let mut z = zip::ZipWriter::new(std::fs::File::create(&fmu).unwrap());
    let opts = zip::write::SimpleFileOptions::default();
    z.start_file("modelDescription.xml", opts).unwrap();
    z.write_all(fixture_description(version).as_bytes())
        .unwrap();
    z.start_file("binaries/linux64/ddev_fmu.so", opts.unix_permissions(0o755))
        .unwrap();
    z.write_all(&std::fs::read(&so).unwrap()).unwrap();
    z.finish().unwrap();
    fmu
}

fn sim(d: &Path, plant: &str) -> Output {
    let s = scenario(d, plant);
    ddev(
        &[
            "sim",
            s.to_str().unwrap(),
            "--dyc",
            "--out",
            d.join("out").to_str().unwrap(),
        ],
        d,
    )
}

#[test]
fn a_bad_plant_fmu_is_refused_with_one_line_before_anything_starts() {
    let d = dir("bad");
    let ours = export_plant(&d);
    let not_zip = d.join("not.fmu");
    std::fs::write(&not_zip, "plain text").unwrap();
    let v3 = failing_fmu(&d, 1000, "3.0");
    let q = |p: &Path| format!("fmu = {:?}", p.display().to_string());
    for (plant, expected) in [
        (
            "fmu = \"no/such.fmu\"".to_string(),
            "no/such.fmu: no such file",
        ),
        (q(&not_zip), "not a zip archive"),
        (
            q(&v3),
            "FMI version 3.0: ddev loads FMI 2.0 co-simulation FMUs",
        ),
        (
            format!("{}\n[plant.variables]\nx_m = \"Vehicle.X\"", q(&ours)),
            "the FMU has no variable \"Vehicle.X\" (our x_m)",
        ),
        (
            format!("{}\n[plant.variables]\nspeed = \"v\"", q(&ours)),
            "speed is not one of our plant variables",
        ),
    ] {
        let o = sim(&d, &plant);
        let t = text(&o);
        assert!(!o.status.success(), "{plant}: accepted\n{t}");
        assert!(
            t.contains(expected),
            "{plant}: expected {expected:?} in\n{t}"
        );
        assert_eq!(
            t.lines().filter(|l| l.starts_with("error:")).count(),
            1,
            "{t}"
        );
        assert!(!t.contains("ddev sim:"), "no run started: {t}");
        // ddev run refuses it before any process starts
        let out = d.join("run");
        let s = scenario(&d, &plant);
        let o = ddev(
            &[
                "run",
                "--scenario",
                s.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &d,
        );
        assert!(
            !o.status.success() && text(&o).contains(expected),
            "{}",
            text(&o)
        );
        assert!(!out.join("plant.log").exists(), "no node was started");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_plant_fmu_failing_mid_run_ends_the_run_with_its_message_and_keeps_the_rows() {
    let d = dir("mid");
    let fmu = failing_fmu(&d, 120, "2.0");
    let o = sim(&d, &format!("fmu = {:?}", fmu.display().to_string()));
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("fmi2DoStep failed (fmi2Error): [error] tyre model diverged at step 120"),
        "{t}"
    );
    assert!(
        t.contains("run ended after 120 of 800 ticks (the CSV holds them)"),
        "{t}"
    );
    let csv = std::fs::read_to_string(d.join("out/dlc_72kmh_ampc_dyc.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 120,
        "header + the ticks before the failure"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_plant_fmu_failing_in_a_realtime_run_leaves_the_bridge_sending_zero_torque() {
    let d = dir("rt");
    let fmu = failing_fmu(&d, 100, "2.0");
    let s = scenario(&d, &format!("fmu = {:?}", fmu.display().to_string()));
    let out = d.join("run");
    let prefix = format!("ddevtest_fmurt_{}_", std::process::id());
    let topology = root().join("configs/deploy/realtime.toml");
    let o = ddev(
        &[
            "run",
            topology.to_str().unwrap(),
            "--scenario",
            s.to_str().unwrap(),
            "--dyc",
            "--duration",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--prefix",
            &prefix,
        ],
        &d,
    );
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    // the restarted plant refuses to continue an FMU from a checkpoint, with that reason
    assert!(
        t.contains("a plant FMU cannot continue from a checkpoint"),
        "{t}"
    );
    let codec = ddev_can::VehicleCodec::ddev().unwrap();
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    let torques: Vec<f64> = log
        .lines()
        .enumerate()
        .filter_map(|(i, l)| ddev_can::candump::parse_line(l, i + 1).ok())
        .filter_map(|(_, _, f)| match codec.decode_cmd(&f) {
            Some((ddev_can::CommandKind::Torque(_), v, _)) => Some(v),
            _ => None,
        })
        .collect();
    assert!(
        torques.iter().take(200).any(|v| v.abs() > 1.0),
        "torque before the failure"
    );
    let last = &torques[torques.len().saturating_sub(40)..];
    assert!(
        last.len() == 40 && last.iter().all(|v| *v == 0.0),
        "safe state: {last:?}"
    );
    std::fs::remove_dir_all(&d).ok();
}
