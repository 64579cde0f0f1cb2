//! A control step allocates nothing after start-up (counting allocator).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_alloc_count::{CountingAlloc, allocations_during};
use ddev_allocator::{AllocationInput, Allocator, AllocatorConfig};
use ddev_dyc::{Dyc, DycConfig, DycInput, PathErrors};
use ddev_plant::{Commands, Plant, Scenario};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn configs() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

#[test]
fn plant_dyc_and_allocator_steps_do_not_allocate() {
    let params = VehicleParams::paper().unwrap();
    let scenario = Scenario::load(&configs().join("scenarios/dlc_72kmh.toml")).unwrap();
    let mut plant = Plant::for_scenario(&params, &scenario);
    let dyc_cfg = DycConfig::load(&configs().join("controllers/dyc.toml")).unwrap();
    let mut dyc = Dyc::new(&params, dyc_cfg, 0.01).unwrap();
    let alloc_cfg = AllocatorConfig::load(&configs().join("controllers/allocator.toml")).unwrap();
    let allocator = Allocator::new(&params, alloc_cfg);

    let mut u = Commands::default();
    let (_, n) = allocations_during(|| {
        for k in 0..300 {
            let o = plant.outputs(&u);
            let d = dyc.step(&DycInput {
                vx_mps: o.state.vx_mps,
                yaw_rate_radps: o.state.yaw_rate_radps,
                beta_rad: o.state.beta_rad,
                beta_rate_radps: o.state.beta_rate_radps,
                delta_rad: o.state.delta_rad,
                mu: 0.6,
                target_speed_mps: 20.0,
                target_accel_mps2: 0.0,
                coasting: false,
                yaw_control_enabled: true,
                lateral_state_ok: true,
                // the steering fails half way: the fallback's path is counted too
                steering_failed: k >= 150,
                path: PathErrors {
                    lateral_error_m: 0.1,
                    course_error_rad: 0.01,
                },
            });
            let a = allocator.allocate(&AllocationInput {
                fx_n: d.fx_n,
                mz_nm: d.mz_nm,
                wheel_load_n: allocator.wheel_loads_from_accel(o.state.ax_mps2, o.state.ay_mps2),
                mu: [0.6; 4],
                available: [true; 4],
            });
            u = Commands {
                torque_nm: a.torque_nm,
                delta_rad: 0.06 * (f64::from(k) * 0.05).sin(),
            };
            plant.advance(&u, 10);
        }
    });
    assert_eq!(n, 0, "heap allocations in 300 control ticks");
    // the counter works: a Vec allocates
    let (_, m) = allocations_during(|| std::hint::black_box(vec![1u8; 16]));
    assert!(m >= 1);
}

/// The end-to-end protection of a frame (alive counter, CRC-8/SAE-J1850 from the `crc`
/// crate's compile-time table) and its check at the receiver allocate nothing.
#[test]
fn e2e_protection_and_check_do_not_allocate() {
    use ddev_can::e2e::{E2eReceiver, protect};
    let mut rx = E2eReceiver::default();
    let mut frame = [0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC, 0, 0];
    let (accepted, n) = allocations_during(|| {
        let mut accepted = 0;
        for k in 0..1000u32 {
            frame[0] = k as u8;
            protect(0x110, &mut frame, (k % 16) as u8);
            accepted += usize::from(rx.check(0x110, std::hint::black_box(&frame)).is_ok());
        }
        accepted
    });
    assert_eq!(n, 0, "heap allocations in 1000 protected frames");
    assert_eq!(accepted, 1000, "the receiver refused frames it should take");
}

/// The estimator's step (and the sensor model feeding it) allocates nothing, with every
/// sensor arriving, with a GNSS outage and with NaN readings.
#[test]
fn estimator_steps_do_not_allocate() {
    use ddev_estimator::{Estimator, EstimatorConfig};
    use ddev_plant::{SensorFault, SensorFaultKind, SensorKind};
    let params = VehicleParams::paper().unwrap();
    let mut scenario = Scenario::load(&configs().join("scenarios/dlc_72kmh.toml")).unwrap();
    scenario.sensor_faults = vec![
        SensorFault {
            sensor: SensorKind::Gnss,
            kind: SensorFaultKind::Stop,
            at_s: 1.0,
            until_s: Some(1.5),
            offset: 0.0,
        },
        SensorFault {
            sensor: SensorKind::Imu,
            kind: SensorFaultKind::Nan,
            at_s: 2.0,
            until_s: Some(2.1),
            offset: 0.0,
        },
    ];
    let cfg = EstimatorConfig::load(&configs().join("controllers/estimator.toml")).unwrap();
    let mut plant = Plant::for_scenario(&params, &scenario);
    let mut sensors = scenario.sensor_model(0.01);
    let mut est = Estimator::new(&params, cfg, 0.01);
    let u = Commands {
        torque_nm: [40.0; 4],
        delta_rad: 0.02,
    };
    let mut valid = 0;
    let (_, n) = allocations_during(|| {
        for _ in 0..300 {
            let mut f = sensors.sample(&plant.outputs(&u));
            f.torque_nm = Some(u.torque_nm);
            valid += usize::from(est.step(&f, 0.6).validity.steering_ok());
            plant.advance(&u, 10);
        }
    });
    assert_eq!(n, 0, "heap allocations in 300 estimator ticks");
    assert!(valid > 250, "the estimate was usable on {valid} ticks");
}

/// The controller FMU's step through its C interface (fmi2SetReal, fmi2DoStep, fmi2GetReal)
/// allocates nothing after initialisation, a rejected input included (without a logger: a
/// master's logger gets a formatted warning line). It found the AMPC's speed schedule
/// copying its table twice a step.
#[test]
fn the_controller_fmus_c_interface_does_not_allocate_per_step() {
    use ddev_fmi::controller::{Controller, VARS};
    use ddev_fmi::ffi;
    use ddev_fmi::instance::Model;
    let res = std::env::temp_dir().join(format!("ddev-noalloc-fmu-{}", std::process::id()));
    std::fs::create_dir_all(&res).unwrap();
    for (name, from) in [
        ("vehicle.toml", "vehicle/paper.toml"),
        ("mpc.toml", "controllers/ampc.toml"),
        ("dyc.toml", "controllers/dyc.toml"),
        ("allocator.toml", "controllers/allocator.toml"),
        ("scenario.toml", "scenarios/dlc_72kmh.toml"),
    ] {
        std::fs::copy(configs().join(from), res.join(name)).unwrap();
    }
    let vr = |n: &str| VARS.iter().position(|v| v.name == n).unwrap() as u32;
    let guid = std::ffi::CString::new(ddev_fmi::table::guid(Controller::KIND, Controller::vars()))
        .unwrap();
    let uri = std::ffi::CString::new(format!("file://{}", res.display())).unwrap();
    let params = VehicleParams::paper().unwrap();
    let scenario = Scenario::load(&configs().join("scenarios/dlc_72kmh.toml")).unwrap();
    let mut plant = Plant::for_scenario(&params, &scenario);
    let ins: Vec<u32> = [
        "x_m",
        "y_m",
        "yaw_rad",
        "vx_mps",
        "vy_mps",
        "yaw_rate_radps",
        "mu",
    ]
    .iter()
    .map(|n| vr(n))
    .collect();
    let loads: Vec<u32> = (1..=4).map(|i| vr(&format!("wheel_load_n[{i}]"))).collect();
    let outs: Vec<u32> = [
        "delta_cmd_rad",
        "torque_cmd_nm[1]",
        "torque_cmd_nm[2]",
        "torque_cmd_nm[3]",
        "torque_cmd_nm[4]",
    ]
    .iter()
    .map(|n| vr(n))
    .collect();
    // SAFETY (test): the FMI call sequence with valid pointers and lengths
    unsafe {
        let c = ffi::fmi2Instantiate(
            c"t".as_ptr(),
            1,
            guid.as_ptr(),
            uri.as_ptr(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(!c.is_null());
        assert_eq!(ffi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), ffi::OK);
        assert_eq!(ffi::fmi2EnterInitializationMode(c), ffi::OK);
        assert_eq!(ffi::fmi2ExitInitializationMode(c), ffi::OK);
        let mut u = Commands::default();
        let mut cmd = [0.0; 5];
        let mut warnings = 0;
        let (_, n) = allocations_during(|| {
            for k in 0..300u32 {
                let o = plant.outputs(&u);
                let s = &o.state;
                let yaw_rate = if k == 100 { f64::NAN } else { s.yaw_rate_radps };
                let v = [s.x_m, s.y_m, s.yaw_rad, s.vx_mps, s.vy_mps, yaw_rate, 0.6];
                ffi::fmi2SetReal(c, ins.as_ptr(), ins.len(), v.as_ptr());
                ffi::fmi2SetReal(c, loads.as_ptr(), 4, s.wheel_load_n.as_ptr());
                let st = ffi::fmi2DoStep(c, f64::from(k) * 0.01, 0.01, 1);
                warnings += i32::from(st == ffi::WARNING);
                ffi::fmi2GetReal(c, outs.as_ptr(), outs.len(), cmd.as_mut_ptr());
                u = Commands {
                    torque_nm: [cmd[1], cmd[2], cmd[3], cmd[4]],
                    delta_rad: cmd[0],
                };
                plant.advance(&u, 10);
            }
        });
        assert_eq!(n, 0, "heap allocations in 300 FMU steps");
        assert_eq!(warnings, 1, "the NaN step was rejected");
        assert!(plant.outputs(&u).state.x_m > 50.0, "the car drove");
        ffi::fmi2FreeInstance(c);
    }
    std::fs::remove_dir_all(&res).ok();
}
