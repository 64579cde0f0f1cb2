//! The CSV of `ddev sim`, `ddev run` and `ddev compare` as one table: each column's name,
//! unit, the stage whose message fills it, and how a row's value is read. Header, record and
//! a realtime run's blanking all come from [`COLUMNS`].

use ddev_sim::SimRow;
use ddev_vehicle::State;
use ddev_vehicle::columns::{
    BETA_RAD, BETA_RATE_RADPS, BETA_STD_RAD, DELTA_RAD, POSITION_STD_M, StateColumn, T_S, VX_MPS,
    VX_STD_MPS, VY_MPS, X_M, Y_M, YAW_RAD, YAW_RATE_RADPS, YAW_STD_RAD,
};

/// The stage whose message fills a column: a realtime run leaves a stage's cells blank on a
/// tick whose message did not come (an outage shows as blank cells, not as made-up values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Plant,
    Ampc,
    Dyc,
    Allocator,
    Bridge,
    Estimator,
}

/// How a cell is read and written.
enum Cell {
    /// A number, `{:.6e}`.
    Num(fn(&SimRow) -> f64),
    /// A number of the plant's state, `{:.6e}`.
    Truth(fn(&State) -> f64),
    /// Simulated time, `{:.3}`.
    Time,
    /// An integer, a flag, a name or a bit string.
    Text(fn(&SimRow) -> String),
    /// A number of the estimate (blank on ground truth).
    Est(fn(&State) -> f64),
    /// A bit string of the estimate.
    EstText(fn(&State) -> String),
}

pub struct Column {
    pub name: &'static str,
    /// The unit ("1" for a count, a flag or a name).
    pub unit: &'static str,
    pub source: Source,
    cell: Cell,
}

const fn col(name: &'static str, unit: &'static str, source: Source, cell: Cell) -> Column {
    Column {
        name,
        unit,
        source,
        cell,
    }
}

/// A column of the plant's state (the ground truth), as [`ddev_vehicle::columns`] names it.
const fn truth(c: StateColumn) -> Column {
    col(c.name, c.unit, Plant, Truth(c.get))
}

/// A column of the estimate: the state's column `c` under the name `est_` + its own (a
/// test holds the two names together).
const fn est(name: &'static str, c: StateColumn) -> Column {
    col(name, c.unit, Estimator, Est(c.get))
}

use Cell::{Est, EstText, Num, Text, Time, Truth};
use Source::{Allocator, Ampc, Bridge, Dyc, Estimator, Plant};

/// Every column, in file order.
pub const COLUMNS: &[Column] = &[
    col(T_S.name, T_S.unit, Plant, Time),
    col("s_m", "m", Ampc, Num(|r| r.ampc.s_m)),
    truth(X_M),
    truth(Y_M),
    col("y_ref_m", "m", Ampc, Num(|r| r.y_ref_m)),
    col("lateral_error_m", "m", Ampc, Num(|r| r.lateral_error_m)),
    col(
        "heading_error_rad",
        "rad",
        Ampc,
        Num(|r| r.ampc.heading_error_rad),
    ),
    truth(VX_MPS),
    col(
        "target_speed_mps",
        "m/s",
        Plant,
        Num(|r| r.target_speed_mps),
    ),
    truth(YAW_RATE_RADPS),
    col(
        "yaw_rate_ref_radps",
        "rad/s",
        Dyc,
        Num(|r| r.dyc.yaw_rate_ref_radps),
    ),
    col(
        "yaw_rate_error_radps",
        "rad/s",
        Dyc,
        Num(|r| r.yaw_rate_error_radps()),
    ),
    truth(BETA_RAD),
    truth(DELTA_RAD),
    col("delta_cmd_rad", "rad", Ampc, Num(|r| r.ampc.delta_rad)),
    col("np", "1", Ampc, Text(|r| r.ampc.params.np.to_string())),
    col("q_y", "1", Ampc, Num(|r| r.ampc.params.q_y)),
    col("r_delta", "1", Ampc, Num(|r| r.ampc.params.r_delta)),
    col(
        "dyc_active",
        "1",
        Dyc,
        Text(|r| u8::from(r.dyc.active).to_string()),
    ),
    col(
        "steering_fallback",
        "1",
        Dyc,
        Text(|r| u8::from(r.dyc.steering_fallback).to_string()),
    ),
    col("mz_nm", "N m", Dyc, Num(|r| r.dyc.mz_nm)),
    col("fx_n", "N", Dyc, Num(|r| r.dyc.fx_n)),
    col("torque_fl_nm", "N m", Allocator, Num(|r| r.torque_nm[0])),
    col("torque_fr_nm", "N m", Allocator, Num(|r| r.torque_nm[1])),
    col("torque_rl_nm", "N m", Allocator, Num(|r| r.torque_nm[2])),
    col("torque_rr_nm", "N m", Allocator, Num(|r| r.torque_nm[3])),
    col(
        "wheels_available",
        "1",
        Allocator,
        Text(|r| wheels_text(r.available_mask)),
    ),
    col(
        "bridge_safe_state",
        "1",
        Bridge,
        Text(|r| u8::from(r.bridge_safe_state).to_string()),
    ),
    col(
        "solver_status",
        "1",
        Ampc,
        Text(|r| r.ampc.status.name().into()),
    ),
    col(
        "solver_iterations",
        "1",
        Ampc,
        Text(|r| r.ampc.iterations.to_string()),
    ),
    col(
        "fallback",
        "1",
        Ampc,
        Text(|r| r.ampc.fallback.name().into()),
    ),
    truth(YAW_RAD),
    truth(VY_MPS),
    truth(BETA_RATE_RADPS),
    est("est_x_m", X_M),
    est("est_y_m", Y_M),
    est("est_yaw_rad", YAW_RAD),
    est("est_vx_mps", VX_MPS),
    est("est_vy_mps", VY_MPS),
    est("est_yaw_rate_radps", YAW_RATE_RADPS),
    est("est_beta_rad", BETA_RAD),
    est("est_beta_rate_radps", BETA_RATE_RADPS),
    // speed, lateral, yaw, position
    col(
        "est_valid",
        "1",
        Estimator,
        EstText(|e| bits_text(e.validity.0, 4)),
    ),
    // IMU, wheel speed, steering, GNSS, torque feedback
    col(
        "est_sensors_lost",
        "1",
        Estimator,
        EstText(|e| bits_text(e.sensors_lost, 5)),
    ),
    est("est_vx_std_mps", VX_STD_MPS),
    est("est_beta_std_rad", BETA_STD_RAD),
    est("est_yaw_std_rad", YAW_STD_RAD),
    est("est_position_std_m", POSITION_STD_M),
];

/// The CSV header.
pub fn header() -> impl Iterator<Item = &'static str> {
    COLUMNS.iter().map(|c| c.name)
}

/// A row as the CSV's cells; the estimate's cells are blank on ground truth.
pub fn record(r: &SimRow) -> Vec<String> {
    let f = |v: f64| format!("{v:.6e}");
    COLUMNS
        .iter()
        .map(|c| match (&c.cell, &r.estimate) {
            (Time, _) => format!("{:.3}", r.plant.state.t_s),
            (Num(get), _) => f(get(r)),
            (Truth(get), _) => f(get(&r.plant.state)),
            (Text(get), _) => get(r),
            (Est(get), Some(e)) => f(get(e)),
            (EstText(get), Some(e)) => get(e),
            (Est(_) | EstText(_), None) => String::new(),
        })
        .collect()
}

/// Blank the cells `source` fills in a record of [`header`].
pub fn blank(record: &mut [String], source: Source) {
    for (cell, c) in record.iter_mut().zip(COLUMNS) {
        if c.source == source {
            cell.clear();
        }
    }
}

/// The columns as a table (`ddev sim --columns`): name, unit, the stage that fills it.
pub fn describe() -> String {
    let mut t = format!("{:<22} {:<6} filled by\n", "column", "unit");
    for c in COLUMNS {
        t.push_str(&format!("{:<22} {:<6} {:?}\n", c.name, c.unit, c.source));
    }
    t
}

/// The low `n` bits of `mask`, bit 0 first.
pub fn bits_text(mask: u8, n: usize) -> String {
    (0..n)
        .map(|i| if mask & (1 << i) != 0 { '1' } else { '0' })
        .collect()
}

/// A wheel mask (bit i = wheel i) as four digits in the order FL FR RL RR, e.g. `1101`.
pub fn wheels_text(mask: u8) -> String {
    bits_text(mask, 4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddev_vehicle::columns;

    #[test]
    fn every_column_name_ends_in_its_unit_and_names_are_unique() {
        for (i, c) in COLUMNS.iter().enumerate() {
            let suffix = match c.unit {
                "s" => "_s",
                "m" => "_m",
                "rad" => "_rad",
                "m/s" => "_mps",
                "rad/s" => "_radps",
                "N m" => "_nm",
                "N" => "_n",
                "1" => "",
                u => panic!("{}: unit {u} has no suffix rule", c.name),
            };
            assert!(c.name.ends_with(suffix), "{} vs {}", c.name, c.unit);
            assert!(
                !COLUMNS[..i].iter().any(|o| o.name == c.name),
                "{} twice",
                c.name
            );
        }
    }

    #[test]
    fn an_estimate_column_is_its_state_column_under_est() {
        let mut s = State::default();
        for (i, c) in columns::ALL.iter().enumerate() {
            *(c.place)(&mut s) = i as f64;
        }
        for c in COLUMNS {
            let Cell::Est(get) = c.cell else { continue };
            let name = c.name.strip_prefix("est_").expect(c.name);
            let state = columns::ALL.iter().find(|s| s.name == name).expect(name);
            assert_eq!(get(&s), (state.get)(&s), "{}", c.name);
            assert_eq!(c.unit, state.unit, "{}", c.name);
        }
    }

    #[test]
    fn bits_are_written_bit_zero_first() {
        assert_eq!(wheels_text(0b1011), "1101");
        assert_eq!(bits_text(0b10000, 5), "00001");
    }
}
