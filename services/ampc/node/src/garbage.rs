//! Fault injection (`--fault garbage:ampc@T..T2`).

use ddev_types::SteeringCmd;

/// The command of tick k made garbage of one of five kinds in turn — every one the DYC must
/// reject and count.
pub fn garbage(mut c: SteeringCmd) -> SteeringCmd {
    match c.header.seq % 5 {
        0 => c.delta_rad = f64::NAN,
        1 => c.delta_rad = f64::INFINITY,
        2 => c.delta_rad = 1e300,
        3 => c.status = 200,
        _ => c.header.seq = c.header.seq.saturating_sub(1), // a repeated seq
    }
    c
}
