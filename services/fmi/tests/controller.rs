//! The controller FMU's life cycle and boundary without the C interface: what a master may
//! do when, what is refused and how, and that a bad input never commands torque.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use ddev_fmi::controller::{Controller, VARS};
use ddev_fmi::instance::{Component, Fmu, FmuError, Phase, Stepped, Value};
use ddev_fmi::table::Causality;

type Ctl = Fmu<Controller>;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// An instance reading the repository's configs (absolute file parameters).
fn controller() -> Ctl {
    let c = configs();
    let mut ctl = Ctl::new(PathBuf::from("/nonexistent"));
    let p = &mut ctl.io.params;
    p.vehicle_file = c.join("vehicle/paper.toml").display().to_string();
    p.mpc_file = c.join("controllers/ampc.toml").display().to_string();
    p.dyc_file = c.join("controllers/dyc.toml").display().to_string();
    p.allocator_file = c.join("controllers/allocator.toml").display().to_string();
    p.scenario_file = c.join("scenarios/dlc_72kmh.toml").display().to_string();
    ctl
}

fn vr(name: &str) -> u32 {
    VARS.iter().position(|v| v.name == name).unwrap() as u32
}

fn set_real(ctl: &mut Ctl, name: &str, x: f64) -> Result<(), FmuError> {
    ctl.set(vr(name), Value::Real(x))
}

/// Initialised, at 20 m/s on the path's start.
fn running() -> Ctl {
    let mut ctl = controller();
    ctl.setup_experiment(0.0).unwrap();
    ctl.enter_initialization().unwrap();
    ctl.exit_initialization().unwrap();
    set_real(&mut ctl, "vx_mps", 20.0).unwrap();
    set_real(&mut ctl, "mu", 0.6).unwrap();
    for i in 1..=4 {
        set_real(&mut ctl, &format!("wheel_load_n[{i}]"), 4000.0).unwrap();
        set_real(&mut ctl, &format!("wheel_speed_radps[{i}]"), 20.0 / 0.3).unwrap();
    }
    ctl
}

#[test]
fn a_step_commands_torque_and_a_rejected_input_commands_none() {
    let mut ctl = running();
    assert_eq!(ctl.do_step(0.0, 0.01).unwrap(), Stepped::Done);
    assert_eq!(ctl.io.out.ampc_status, 1, "AMPC solved");
    assert!(ctl.io.out.torque_cmd_nm.iter().all(|t| t.is_finite()));
    assert!(ctl.io.out.target_speed_mps > 0.0);
    assert!((ctl.time_s() - 0.01).abs() < 1e-15);
    let delta = ctl.io.out.delta_cmd_rad;

    // a NaN yaw rate: zero torque, the angle held, counted
    ctl.io.out.torque_cmd_nm = [55.0; 4];
    set_real(&mut ctl, "yaw_rate_radps", f64::NAN).unwrap();
    match ctl.do_step(0.01, 0.01).unwrap() {
        Stepped::InputRejected(e) => assert!(e.to_string().contains("yaw_rate_radps"), "{e}"),
        s => panic!("{s:?}"),
    }
    assert_eq!(ctl.io.out.torque_cmd_nm, [0.0; 4]);
    assert_eq!(ctl.io.out.delta_cmd_rad, delta);
    assert_eq!(ctl.io.out.inputs_rejected, 1);
    // validity bits out of range are rejected too, and counted
    set_real(&mut ctl, "yaw_rate_radps", 0.0).unwrap();
    ctl.io.validity = 300;
    assert!(matches!(
        ctl.do_step(0.02, 0.01),
        Ok(Stepped::InputRejected(_))
    ));
    assert_eq!(ctl.io.out.inputs_rejected, 2);
    ctl.io.validity = 15;
    assert_eq!(ctl.do_step(0.03, 0.01).unwrap(), Stepped::Done);
}

#[test]
fn the_life_cycle_refuses_calls_out_of_order_and_writes_to_outputs_and_fixed_parameters() {
    let mut ctl = controller();
    assert!(matches!(
        ctl.do_step(0.0, 0.01),
        Err(FmuError::Phase { .. })
    ));
    assert!(matches!(
        ctl.exit_initialization(),
        Err(FmuError::Phase { .. })
    ));
    let out = VARS
        .iter()
        .position(|v| v.causality == Causality::Output)
        .unwrap() as u32;
    assert!(matches!(ctl.writable(out), Err(FmuError::Output(_))));
    assert!(matches!(
        ctl.writable(VARS.len() as u32),
        Err(FmuError::UnknownReference(_))
    ));
    // parameters may change until initialisation ends, then not
    assert!(ctl.writable(vr("dyc_enabled")).is_ok());
    let mut ctl = running();
    assert!(matches!(
        ctl.writable(vr("dyc_enabled")),
        Err(FmuError::Fixed("dyc_enabled"))
    ));
    assert!(ctl.writable(vr("x_m")).is_ok(), "inputs stay writable");
    // a value of the wrong type is refused with the variable named
    let e = ctl
        .set(vr("x_m"), Value::Integer(3))
        .unwrap_err()
        .to_string();
    assert_eq!(e, "x_m is of type Real, not Integer");
    assert!(ctl.get(vr("validity"), &Value::Real(0.0)).is_err());
    // one control tick per step: another step size is refused with both numbers named
    let e = ctl.do_step(0.0, 0.02).unwrap_err().to_string();
    assert!(e.contains("0.02") && e.contains("0.01"), "{e}");
    assert!(ctl.do_step(0.0, f64::NAN).is_err());
    ctl.terminate().unwrap();
    assert_eq!(ctl.phase(), Phase::Terminated);
    assert!(ctl.writable(vr("x_m")).is_err());
    ctl.reset();
    assert_eq!(ctl.phase(), Phase::Instantiated);
    assert_eq!(
        ctl.io.params.vehicle_file, "vehicle.toml",
        "reset restores the start values"
    );
}

#[test]
fn a_missing_or_bad_configuration_is_named_at_initialisation() {
    let mut ctl = controller();
    ctl.io.params.dyc_file = "no_such_dyc.toml".into();
    ctl.enter_initialization().unwrap();
    let e = ctl.exit_initialization().unwrap_err().to_string();
    assert!(e.contains("/nonexistent/no_such_dyc.toml"), "{e}");

    let dir = std::env::temp_dir().join(format!("ddev-fmu-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(configs().join("controllers/allocator.toml")).unwrap();
    let bad = dir.join("allocator.toml");
    std::fs::write(&bad, format!("{text}\nno_such_key = 1\n")).unwrap();
    let mut ctl = controller();
    ctl.io.params.allocator_file = bad.display().to_string();
    ctl.enter_initialization().unwrap();
    let e = ctl.exit_initialization().unwrap_err().to_string();
    assert!(
        e.contains("allocator.toml") && e.contains("no_such_key"),
        "{e}"
    );

    let mut ctl = controller();
    ctl.io.params.period_s = 1.0;
    ctl.enter_initialization().unwrap();
    assert!(matches!(
        ctl.exit_initialization(),
        Err(FmuError::Period(_))
    ));
    std::fs::remove_dir_all(&dir).ok();
}
