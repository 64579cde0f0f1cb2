//! A run's summary: as JSON, and as the lines `ddev sim` and `ddev run` print.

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

/// The summary's lines under the variant's label.
pub fn print_summary(label: &str, s: &Summary) {
    ddev_runtime::outln!("  {label}");
    ddev_runtime::outln!(
        "    lateral error   RMS {:.4} m   max {:.4} m",
        s.rms_lateral_error_m,
        s.max_abs_lateral_error_m
    );
    ddev_runtime::outln!(
        "    yaw rate        RMS {:.3} deg/s   yaw-rate error RMS {:.3} deg/s",
        s.rms_yaw_rate_degps,
        s.rms_yaw_rate_error_degps
    );
    ddev_runtime::outln!(
        "    sideslip        RMS {:.3} deg   max {:.3} deg",
        s.rms_beta_deg,
        s.max_abs_beta_deg
    );
    ddev_runtime::outln!(
        "    DYC active {:.2} s   solver failures {}   fallbacks {}   final X {:.1} m at {:.2} m/s",
        s.time_dyc_active_s,
        s.solver_failures,
        s.fallbacks,
        s.final_x_m,
        s.final_speed_mps
    );
    if let Some(from) = s.steering_fallback_from_s {
        ddev_runtime::outln!(
            "    steering fallback engaged at t = {from:.2} s, {:.2} s in all (path tracked by yaw moment)",
            s.steering_fallback_s
        );
    }
    if let Some(e) = &s.estimation {
        ddev_runtime::outln!(
            "    estimate − truth  RMS: beta {:.3} deg (max {:.3})  beta rate {:.3} deg/s  vx {:.4} m/s  yaw rate {:.3} deg/s  yaw {:.3} deg  position {:.3} m;  {} tick(s) with a part invalid",
            e.rms_beta_deg,
            e.max_abs_beta_deg,
            e.rms_beta_rate_degps,
            e.rms_vx_mps,
            e.rms_yaw_rate_degps,
            e.rms_yaw_deg,
            e.rms_position_m,
            e.invalid_ticks
        );
    }
}

/// The cone line of an ISO 3888 run: passed, or how many cones and which first.
pub fn print_cones(score: &ddev_vehicle::path::cones::ConeScore) {
    let strikes = score.strikes();
    let verdict = if score.passed() { "passed" } else { "failed" };
    match strikes.first() {
        None => ddev_runtime::out!("    cones           none of {} struck", score.cones().len()),
        Some(first) => ddev_runtime::out!(
            "    cones           {} of {} struck (first at t = {:.2} s: {})",
            strikes.len(),
            score.cones().len(),
            first.t_s,
            first.cone
        ),
    }
    let missed = score.missed_gates();
    if !missed.is_empty() {
        ddev_runtime::out!(", gates missed (CG outside the lane) {missed:?}");
    }
    ddev_runtime::outln!(": {verdict}");
}
