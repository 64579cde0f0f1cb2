//! A control step allocates nothing after start-up (counting allocator).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_allocator::{AllocationInput, Allocator, AllocatorConfig};
use ddev_dyc::{Dyc, DycConfig, DycInput, PathErrors};
use ddev_plant::{Commands, Plant, Scenario};
use ddev_system_tests::{CountingAlloc, allocations_during};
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
