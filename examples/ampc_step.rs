//! One step of the adaptive MPC (AMPC) steering controller on a hand-made vehicle state: the
//! paper's vehicle, the embedded AMPC config and the path of the embedded 72 km/h double lane
//! change, with the car at 72 km/h, 0.3 m left of the path. Prints the steering command, the
//! solver's outcome and the lateral error the controller saw.
//!
//! Run: `cargo run -p ddev-examples --example ampc_step`

use ddev_ampc::{Ampc, MpcConfig};
use ddev_plant::Scenario;
use ddev_vehicle::config::embedded;
use ddev_vehicle::{State, VehicleParams};

fn main() -> anyhow::Result<()> {
    let params = VehicleParams::paper()?;
    let cfg: MpcConfig = embedded::load_or(None, embedded::AMPC)?;
    let scenario: Scenario = embedded::load_or(None, embedded::SCENARIO_DLC_72)?;
    let path = scenario.build_path();
    // the controller runs every 10 ms, as in `ddev sim`
    let mut ampc = Ampc::new(&params, cfg, path, 0.01)?;

    // 50 m along the path, 0.3 m to its left (along the left normal), heading with the path
    let p = ampc.path().at(50.0);
    let (x, y) = (p.x - 0.3 * p.heading.sin(), p.y + 0.3 * p.heading.cos());
    let state = State {
        mu: scenario.friction.nominal_mu(50.0),
        distance_m: 50.0,
        ..State::at(x, y, p.heading, 72.0 / 3.6, 0.0, 0.0)
    };

    let out = ampc.step(&state);
    println!(
        "state: x = {x:.2} m, y = {y:.2} m, v_x = {:.1} km/h, mu = {}",
        state.vx_mps * 3.6,
        state.mu
    );
    println!(
        "AMPC parameters at this speed: Np = {}, Qy = {}, R_delta = {}",
        out.params.np, out.params.q_y, out.params.r_delta
    );
    println!(
        "delta = {:.4} rad ({:.2} deg)",
        out.delta_rad,
        out.delta_rad.to_degrees()
    );
    println!(
        "solver: {} in {} iterations (fallback: {}, slack {:.2e})",
        out.status.name(),
        out.iterations,
        out.fallback.name(),
        out.slack
    );
    println!(
        "lateral error {:+.3} m at s = {:.2} m, heading error {:+.4} rad",
        out.lateral_error_m, out.s_m, out.heading_error_rad
    );
    Ok(())
}
