//! The closed loop in one process, as `ddev sim` runs it: the embedded 72 km/h double lane
//! change on mu = 0.6 with AMPC steering alone and with LQR direct yaw moment control (DYC)
//! added. Prints each variant's RMS lateral error, yaw-rate error and sideslip.
//!
//! Run: `cargo run -p ddev-examples --example closed_loop`

use ddev_sim::Simulation;
use ddev_variant::Variant;

fn main() -> anyhow::Result<()> {
    for dyc in [false, true] {
        let variant = Variant {
            dyc,
            ..Variant::default()
        };
        // None: the embedded scenario (configs/scenarios/dlc_72kmh.toml)
        let setup = variant.setup(None)?;
        let scenario = setup.scenario.name.clone();
        let mut sim = Simulation::new(setup)?;
        let mut ticks = 0u64;
        let s = sim.run(|_row| ticks += 1);
        println!(
            "{scenario}, {}: {ticks} ticks, {:.1} s",
            variant.label(),
            s.duration_s
        );
        println!(
            "  RMS lateral error {:.3} m (max {:.3}), RMS yaw-rate error {:.2} deg/s, \
             RMS sideslip {:.2} deg (max {:.2})",
            s.rms_lateral_error_m,
            s.max_abs_lateral_error_m,
            s.rms_yaw_rate_error_degps,
            s.rms_beta_deg,
            s.max_abs_beta_deg
        );
    }
    Ok(())
}
