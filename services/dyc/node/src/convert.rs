//! Wire ↔ core, in one place.

use ddev_dyc::{DycOutput, DycStatus, LqrGains};
use ddev_types::{ChassisDemand, Header};

/// The chassis demand the DYC node sends for a step's output, with the AMPC's δ passed on.
pub fn to_wire(header: Header, o: &DycOutput, delta_rad: f64) -> ChassisDemand {
    ChassisDemand {
        header,
        fx_n: o.fx_n,
        mz_nm: o.mz_nm,
        delta_rad,
        yaw_rate_ref_radps: o.yaw_rate_ref_radps,
        phase_plane: o.phase_plane,
        dyc_active: u8::from(o.active),
        steering_fallback: u8::from(o.steering_fallback),
        _pad: [0; 6],
    }
}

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
