//! Wire ↔ core, in one place.

use ddev_dyc::{DycOutput, DycStatus, LqrGains};
use ddev_types::ChassisDemand;

/// What the chassis demand carries of the step's output (gains and the unlimited φ̇_d
/// stay in the process; they are zero here).
pub fn from_wire(d: &ChassisDemand) -> DycOutput {
    DycOutput {
        fx_n: d.fx_n,
        mz_nm: d.mz_nm,
        mz_lqr_nm: 0.0,
        active: d.dyc_active == 1,
        ramp: 0.0,
        yaw_rate_ref_radps: d.yaw_rate_ref_radps,
        yaw_rate_d_radps: 0.0,
        yaw_rate_max_radps: 0.0,
        yaw_rate_error_radps: 0.0,
        phase_plane: d.phase_plane,
        gains: LqrGains {
            k: [0.0; 2],
            g_ref: [0.0; 2],
            g_delta: 0.0,
        },
        k_ff: 0.0,
        status: DycStatus::Ok,
        steering_fallback: d.steering_fallback == 1,
    }
}
