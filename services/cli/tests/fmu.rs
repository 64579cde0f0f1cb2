//! The controller FMU (issue 21) as a user's simulator sees it: `ddev export-fmu` writes it,
//! FMPy validates it and drives it with the plant's recorded state of the 72 km/h double
//! lane change, and its commands equal `ddev sim`'s tick by tick.
//!
//! FMPy comes from PyPI: `DDEV_PYTHON` names a Python that has it (`.ci/run` makes one);
//! otherwise the test makes a venv under the target folder and installs it there.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use ddev_sim::Simulation;

mod common;
use common::fmu_inputs::{input_columns, setup};
use common::{export_fmu, python};

#[test]
fn fmpy_drives_the_exported_controller_to_the_commands_of_ddev_sim() {
    let dir = std::env::temp_dir().join(format!("ddev-fmu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // a folder that does not exist yet is made
    let fmu = dir.join("new/ddev_controller.fmu");
    let printed = export_fmu(&["--dyc"], &fmu);
    assert!(
        printed.contains("FMI 2.0 co-simulation, ampc_dyc"),
        "{printed}"
    );

    // the native run: what the controllers read at each tick, and what they commanded
    let mut sim = Simulation::new(setup()).unwrap();
    let mut csv = String::new();
    let mut expected = Vec::new();
    for k in 0..sim.ticks() {
        let row = sim.step();
        let (s, view) = *sim.controller_input();
        let cols = input_columns(&s, view.available, view.steering_failed);
        if k == 0 {
            let names: Vec<_> = cols.iter().map(|(n, _)| n.as_str()).collect();
            writeln!(csv, "t_s,{}", names.join(",")).unwrap();
        }
        let values: Vec<_> = cols.iter().map(|(_, v)| v.as_str()).collect();
        writeln!(csv, "{:?},{}", s.t_s, values.join(",")).unwrap();
        expected.push(row);
    }
    let inputs = dir.join("inputs.csv");
    let outputs = dir.join("outputs.csv");
    std::fs::write(&inputs, csv).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fmi/examples/fmpy_drive.py");
    let run = Command::new(python())
        .arg(script)
        .args([&fmu, &inputs, &outputs])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "fmpy_drive: {}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );

    let text = std::fs::read_to_string(&outputs).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut worst = 0.0_f64;
    let mut n = 0;
    for (line, row) in lines.zip(&expected) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let mut near = |name: &str, want: f64| {
            let got = v[col(name)];
            let err = (got - want).abs();
            worst = worst.max(err);
            assert!(
                err <= 1e-9,
                "tick {}: {name} = {got}, ddev sim {want}",
                row.tick
            );
        };
        near("delta_cmd_rad", row.ampc.delta_rad);
        for i in 0..4 {
            near(&format!("torque_cmd_nm[{}]", i + 1), row.torque_nm[i]);
        }
        near("fx_n", row.dyc.fx_n);
        near("mz_nm", row.dyc.mz_nm);
        near("yaw_rate_ref_radps", row.dyc.yaw_rate_ref_radps);
        near("target_speed_mps", row.target_speed_mps);
        near("lateral_error_m", row.ampc.lateral_error_m);
        near("ampc_status", f64::from(row.ampc.status as u8));
        near("dyc_active", f64::from(u8::from(row.dyc.active)));
        near("inputs_rejected", 0.0);
        n += 1;
    }
    assert_eq!(n, expected.len(), "FMPy stepped every tick");
    assert!(
        expected
            .iter()
            .any(|r| r.dyc.active && r.dyc.mz_nm.abs() > 100.0),
        "DYC acted"
    );
    println!("{n} ticks: largest difference FMU vs ddev sim {worst:e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// What FMPy's default logger prints of each refused call, and how the calls end.
const ERRORS_PY: &str = r#"
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
d = extract(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
def slave(guid=md.guid):
    return FMU2Slave(guid=guid, unzipDirectory=d, instanceName="errors",
                     modelIdentifier=md.coSimulation.modelIdentifier)
def attempt(what, f):
    try:
        f()
        print("RESULT", what, "accepted", flush=True)
    except Exception:
        print("RESULT", what, "refused", flush=True)
attempt("guid", lambda: slave("{00000000-0000-0000-0000-000000000000}").instantiate())
s = slave(); s.instantiate(); s.setupExperiment(startTime=0)
s.setString([vr["scenario_file"]], ["no_such_scenario.toml"])
s.enterInitializationMode()
attempt("missing file", s.exitInitializationMode)
s.freeInstance()
s = slave(); s.instantiate(); s.setupExperiment(startTime=0)
s.enterInitializationMode(); s.exitInitializationMode()
attempt("step 0.02", lambda: s.doStep(0.0, 0.02))
s.freeInstance()
s = slave(); s.instantiate(); s.setupExperiment(startTime=0)
s.enterInitializationMode(); s.exitInitializationMode()
s.setReal([vr["vx_mps"], vr["mu"]], [20.0, 0.6])
s.setReal([vr["yaw_rate_radps"]], [float("nan")])
s.doStep(0.0, 0.01)
print("RESULT rejected", s.getInteger([vr["inputs_rejected"]])[0],
      s.getReal([vr["torque_cmd_nm[1]"]])[0], flush=True)
attempt("set output", lambda: s.setReal([vr["mz_nm"]], [1.0]))
s.freeInstance()
"#;

#[test]
fn refused_calls_end_with_an_fmi_status_and_one_logged_line_each() {
    let dir = std::env::temp_dir().join(format!("ddev-fmu-err-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fmu = dir.join("c.fmu");
    export_fmu(&[], &fmu);
    let run = Command::new(python())
        .args(["-c", ERRORS_PY])
        .arg(&fmu)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(
        run.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for expected in [
        "RESULT guid refused",
        "GUID differs from this binary's",
        "RESULT missing file refused",
        "no_such_scenario.toml",
        "RESULT step 0.02 refused",
        "communication step 0.02 s",
        "input rejected (yaw_rate_radps is not finite)",
        "RESULT rejected 1 0.0",
        "RESULT set output refused",
        "mz_nm is an output",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in:\n{text}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// FMPy steps our plant exported as an FMU with the commands `ddev sim` held at each tick.
const PLANT_PY: &str = r#"
import csv, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
fmu, inputs, outputs = sys.argv[1:4]
problems = validate_fmu(fmu)
assert not problems, problems
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), instanceName="plant",
              modelIdentifier=md.coSimulation.modelIdentifier)
s.instantiate(); s.setupExperiment(startTime=0.0)
s.enterInitializationMode(); s.exitInitializationMode()
with open(inputs) as f, open(outputs, "w", newline="") as g:
    w = csv.writer(g)
    w.writerow(outs)
    w.writerow([repr(x) for x in s.getReal([vr[n] for n in outs])])
    rows = list(csv.DictReader(f))
    names = [n for n in rows[0] if n != "t_s"]
    for row in rows:
        s.setReal([vr[n] for n in names], [float(row[n]) for n in names])
        s.doStep(float(row["t_s"]), 0.01)
        w.writerow([repr(x) for x in s.getReal([vr[n] for n in outs])])
s.terminate(); s.freeInstance()
"#;

#[test]
fn our_plant_as_an_fmu_driven_by_fmpy_follows_the_native_plant_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("ddev-fmu-plant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fmu = dir.join("ddev_plant.fmu");
    export_fmu(&["--plant"], &fmu);

    let mut sim = Simulation::new(setup()).unwrap();
    let mut csv = String::from(
        "t_s,torque_cmd_nm[1],torque_cmd_nm[2],torque_cmd_nm[3],torque_cmd_nm[4],delta_cmd_rad\n",
    );
    let mut states = Vec::new();
    for _ in 0..sim.ticks() {
        let row = sim.step();
        states.push(row.plant);
        let u = *sim.commands();
        let t = &u.torque_nm;
        writeln!(
            csv,
            "{:?},{:?},{:?},{:?},{:?},{:?}",
            row.plant.state.t_s, t[0], t[1], t[2], t[3], u.delta_rad
        )
        .unwrap();
    }
    // the state after the last tick's commands
    states.push(sim.step().plant);
    let inputs = dir.join("commands.csv");
    let outputs = dir.join("plant.csv");
    std::fs::write(&inputs, csv).unwrap();
    let run = Command::new(python())
        .args(["-c", PLANT_PY])
        .args([&fmu, &inputs, &outputs])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );

    let text = std::fs::read_to_string(&outputs).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut n = 0;
    for (line, o) in lines.zip(&states) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let want = |name: &str| -> f64 {
            let s = &o.state;
            let w = &o.wheels;
            let idx =
                |n: &str| -> usize { n[n.len() - 2..n.len() - 1].parse::<usize>().unwrap() - 1 };
            match name {
                "t_s" => s.t_s,
                "x_m" => s.x_m,
                "y_m" => s.y_m,
                "yaw_rad" => s.yaw_rad,
                "vx_mps" => s.vx_mps,
                "vy_mps" => s.vy_mps,
                "yaw_rate_radps" => s.yaw_rate_radps,
                "beta_rad" => s.beta_rad,
                "beta_rate_radps" => s.beta_rate_radps,
                "ax_mps2" => s.ax_mps2,
                "ay_mps2" => s.ay_mps2,
                "delta_rad" => s.delta_rad,
                "mu" => s.mu,
                "distance_m" => s.distance_m,
                n if n.starts_with("wheel_speed_radps[") => s.wheel_speed_radps[idx(n)],
                n if n.starts_with("wheel_load_n[") => s.wheel_load_n[idx(n)],
                n if n.starts_with("motor_torque_nm[") => w.motor_torque_nm[idx(n)],
                n if n.starts_with("slip_ratio[") => w.slip_ratio[idx(n)],
                n if n.starts_with("slip_angle_rad[") => w.slip_angle_rad[idx(n)],
                n if n.starts_with("tire_fx_n[") => w.fx_n[idx(n)],
                n if n.starts_with("tire_fy_n[") => w.fy_n[idx(n)],
                n if n.starts_with("wheel_mu[") => w.mu[idx(n)],
                n => panic!("unexpected output {n}"),
            }
        };
        for (name, got) in header.iter().zip(&v) {
            assert_eq!(
                got.to_bits(),
                want(name).to_bits(),
                "tick {n}: {name} = {got}, native {}",
                want(name)
            );
        }
        n += 1;
    }
    assert_eq!(n, states.len());
    assert_eq!(header.len(), 46, "every Real output compared");
    std::fs::remove_dir_all(&dir).ok();
}
