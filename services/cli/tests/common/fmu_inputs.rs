//! The 72 km/h double lane change as the controller FMU's tests feed it: `ddev sim --dyc`'s
//! set-up, and the FMU's inputs written from the state the controllers read at each tick.

use ddev_sim::SimSetup;
use ddev_vehicle::State;
use ddev_vehicle::config::embedded::{self, load_or};

/// The native run the FMU's commands are compared with.
pub fn setup() -> SimSetup {
    SimSetup {
        params: ddev_vehicle::VehicleParams::paper().unwrap(),
        scenario: load_or(None, embedded::SCENARIO_DLC_72).unwrap(),
        mpc: load_or(None, embedded::AMPC).unwrap(),
        dyc: load_or(None, embedded::DYC).unwrap(),
        allocator: load_or(None, embedded::ALLOCATOR).unwrap(),
        bridge: load_or(None, embedded::BRIDGE).unwrap(),
        dyc_enabled: true,
        control_period_s: 0.01,
        solver_fault_every: 0,
        state_source: ddev_vehicle::StateSource::Plant,
        sensor_link: ddev_vehicle::SensorLink::Bus,
        estimator: load_or(None, embedded::ESTIMATOR).unwrap(),
        mismatch: ddev_sim::Mismatch::default(),
    }
}

/// The FMU's inputs, written from the state field by field (not through the FMU's own
/// table, so a variable wired to the wrong field shows).
pub fn input_columns(
    s: &State,
    available: [bool; 4],
    steering_failed: bool,
) -> Vec<(String, String)> {
    let mut c: Vec<(String, String)> = [
        ("x_m", s.x_m),
        ("y_m", s.y_m),
        ("yaw_rad", s.yaw_rad),
        ("vx_mps", s.vx_mps),
        ("vy_mps", s.vy_mps),
        ("yaw_rate_radps", s.yaw_rate_radps),
        ("beta_rad", s.beta_rad),
        ("beta_rate_radps", s.beta_rate_radps),
        ("ax_mps2", s.ax_mps2),
        ("ay_mps2", s.ay_mps2),
        ("delta_rad", s.delta_rad),
        ("mu", s.mu),
        ("distance_m", s.distance_m),
        ("vx_std_mps", s.vx_std_mps),
        ("beta_std_rad", s.beta_std_rad),
        ("yaw_std_rad", s.yaw_std_rad),
        ("position_std_m", s.position_std_m),
    ]
    .iter()
    .map(|(n, v)| (n.to_string(), format!("{v:?}")))
    .collect();
    for i in 0..4 {
        c.push((
            format!("wheel_speed_radps[{}]", i + 1),
            format!("{:?}", s.wheel_speed_radps[i]),
        ));
        c.push((
            format!("wheel_load_n[{}]", i + 1),
            format!("{:?}", s.wheel_load_n[i]),
        ));
        c.push((
            format!("wheel_available[{}]", i + 1),
            u8::from(available[i]).to_string(),
        ));
    }
    c.push(("validity".into(), s.validity.0.to_string()));
    c.push(("sensors_lost".into(), s.sensors_lost.to_string()));
    c.push((
        "steering_failed".into(),
        u8::from(steering_failed).to_string(),
    ));
    c
}
