//! A run's summary as JSON.

use ddev_sim::Summary;

/// `ddev sim --json`: the summary's figures under their names, with units in the names.
pub fn summary_json(
    scenario: &str,
    label: &str,
    period_ms: u32,
    s: &Summary,
    wall_s: f64,
    ticks: u64,
) -> serde_json::Value {
    let est = s.estimation.as_ref().map(|e| {
        serde_json::json!({
            "rms_beta_deg": e.rms_beta_deg, "max_abs_beta_deg": e.max_abs_beta_deg,
            "rms_beta_rate_degps": e.rms_beta_rate_degps, "rms_vx_mps": e.rms_vx_mps,
            "rms_yaw_rate_degps": e.rms_yaw_rate_degps, "rms_yaw_deg": e.rms_yaw_deg,
            "rms_position_m": e.rms_position_m, "invalid_ticks": e.invalid_ticks,
        })
    });
    serde_json::json!({
        "scenario": scenario, "variant": label, "ticks": ticks, "period_ms": period_ms,
        "simulated_s": s.duration_s, "wall_s": wall_s,
        "rms_lateral_error_m": s.rms_lateral_error_m,
        "max_abs_lateral_error_m": s.max_abs_lateral_error_m,
        "rms_yaw_rate_degps": s.rms_yaw_rate_degps,
        "rms_yaw_rate_error_degps": s.rms_yaw_rate_error_degps,
        "rms_beta_deg": s.rms_beta_deg, "max_abs_beta_deg": s.max_abs_beta_deg,
        "dyc_active_s": s.time_dyc_active_s, "solver_failures": s.solver_failures,
        "fallbacks": s.fallbacks, "final_x_m": s.final_x_m, "final_speed_mps": s.final_speed_mps,
        "steering_fallback_from_s": s.steering_fallback_from_s,
        "steering_fallback_s": s.steering_fallback_s,
        "estimation": est,
    })
}

