//! The vehicle state's columns as one table: each real quantity of [`State`] that a file or
//! an FMU carries, with its name (the field's, its SI unit as suffix; a wheel's value as the
//! field with FMI's 1-based index, FL FR RL RR), its unit as FMI's `UnitDefinitions` write it,
//! what it is, and how it is read and written. The CSV of `ddev sim`, the plant's state trace,
//! `ddev open-loop`'s CSV and the variables of both FMUs take their state columns from here,
//! so a name, a unit or an accessor is written once.

use crate::State;

/// One real quantity of [`State`].
#[derive(Clone, Copy)]
pub struct StateColumn {
    pub name: &'static str,
    /// SI unit ("" for none).
    pub unit: &'static str,
    pub description: &'static str,
    pub get: fn(&State) -> f64,
    pub place: fn(&mut State) -> &mut f64,
}

impl std::fmt::Debug for StateColumn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StateColumn({})", self.name)
    }
}

macro_rules! column {
    ($name:literal, $unit:literal, $field:ident [$i:literal], $desc:literal) => {
        StateColumn {
            name: $name,
            unit: $unit,
            description: $desc,
            get: |s| s.$field[$i],
            place: |s| &mut s.$field[$i],
        }
    };
    ($name:literal, $unit:literal, $field:ident, $desc:literal) => {
        StateColumn {
            name: $name,
            unit: $unit,
            description: $desc,
            get: |s| s.$field,
            place: |s| &mut s.$field,
        }
    };
}

#[rustfmt::skip]
mod table {
    use super::StateColumn;

    pub const T_S: StateColumn = column!("t_s", "s", t_s, "time");
    pub const X_M: StateColumn = column!("x_m", "m", x_m, "CG position, map frame");
    pub const Y_M: StateColumn = column!("y_m", "m", y_m, "CG position, map frame");
    pub const YAW_RAD: StateColumn = column!("yaw_rad", "rad", yaw_rad, "yaw angle");
    pub const VX_MPS: StateColumn = column!("vx_mps", "m/s", vx_mps,
        "longitudinal speed at the CG, body frame");
    pub const VY_MPS: StateColumn = column!("vy_mps", "m/s", vy_mps,
        "lateral speed at the CG, body frame");
    pub const YAW_RATE_RADPS: StateColumn = column!("yaw_rate_radps", "rad/s", yaw_rate_radps,
        "yaw rate");
    pub const BETA_RAD: StateColumn = column!("beta_rad", "rad", beta_rad, "sideslip at the CG");
    pub const BETA_RATE_RADPS: StateColumn = column!("beta_rate_radps", "rad/s", beta_rate_radps,
        "sideslip rate");
    pub const AX_MPS2: StateColumn = column!("ax_mps2", "m/s2", ax_mps2,
        "longitudinal acceleration at the CG, body frame");
    pub const AY_MPS2: StateColumn = column!("ay_mps2", "m/s2", ay_mps2,
        "lateral acceleration at the CG, body frame");
    pub const DELTA_RAD: StateColumn = column!("delta_rad", "rad", delta_rad,
        "actual front road-wheel angle");
    pub const MU: StateColumn = column!("mu", "", mu,
        "mean road friction coefficient under the wheels");
    pub const DISTANCE_M: StateColumn = column!("distance_m", "m", distance_m,
        "distance travelled");
    pub const WHEEL_SPEED_RADPS: [StateColumn; 4] = [
        column!("wheel_speed_radps[1]", "rad/s", wheel_speed_radps[0], "wheel speed, front left"),
        column!("wheel_speed_radps[2]", "rad/s", wheel_speed_radps[1], "wheel speed, front right"),
        column!("wheel_speed_radps[3]", "rad/s", wheel_speed_radps[2], "wheel speed, rear left"),
        column!("wheel_speed_radps[4]", "rad/s", wheel_speed_radps[3], "wheel speed, rear right"),
    ];
    pub const WHEEL_LOAD_N: [StateColumn; 4] = [
        column!("wheel_load_n[1]", "N", wheel_load_n[0], "vertical wheel load, front left"),
        column!("wheel_load_n[2]", "N", wheel_load_n[1], "vertical wheel load, front right"),
        column!("wheel_load_n[3]", "N", wheel_load_n[2], "vertical wheel load, rear left"),
        column!("wheel_load_n[4]", "N", wheel_load_n[3], "vertical wheel load, rear right"),
    ];
    pub const VX_STD_MPS: StateColumn = column!("vx_std_mps", "m/s", vx_std_mps,
        "1-sigma of vx (0: ground truth)");
    pub const BETA_STD_RAD: StateColumn = column!("beta_std_rad", "rad", beta_std_rad,
        "1-sigma of beta (0: ground truth)");
    pub const YAW_STD_RAD: StateColumn = column!("yaw_std_rad", "rad", yaw_std_rad,
        "1-sigma of yaw (0: ground truth)");
    pub const POSITION_STD_M: StateColumn = column!("position_std_m", "m", position_std_m,
        "1-sigma of each position axis (0: ground truth)");
}

pub use table::*;

/// Every column, in the order of [`State`]'s fields.
pub const ALL: [StateColumn; 26] = [
    T_S,
    X_M,
    Y_M,
    YAW_RAD,
    VX_MPS,
    VY_MPS,
    YAW_RATE_RADPS,
    BETA_RAD,
    BETA_RATE_RADPS,
    AX_MPS2,
    AY_MPS2,
    DELTA_RAD,
    WHEEL_SPEED_RADPS[0],
    WHEEL_SPEED_RADPS[1],
    WHEEL_SPEED_RADPS[2],
    WHEEL_SPEED_RADPS[3],
    WHEEL_LOAD_N[0],
    WHEEL_LOAD_N[1],
    WHEEL_LOAD_N[2],
    WHEEL_LOAD_N[3],
    MU,
    DISTANCE_M,
    VX_STD_MPS,
    BETA_STD_RAD,
    YAW_STD_RAD,
    POSITION_STD_M,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_column_reads_and_writes_its_own_field() {
        let mut s = State::default();
        for (i, c) in ALL.iter().enumerate() {
            *(c.place)(&mut s) = i as f64 + 1.0;
        }
        for (i, c) in ALL.iter().enumerate() {
            assert_eq!((c.get)(&s), i as f64 + 1.0, "{}", c.name);
        }
        assert_eq!(s.yaw_rate_radps, 7.0);
        assert_eq!(s.wheel_load_n[3], 20.0);
        assert_eq!(s.position_std_m, 26.0);
    }

    #[test]
    fn names_are_unique_and_end_in_their_unit() {
        for (i, c) in ALL.iter().enumerate() {
            assert!(
                !ALL[..i].iter().any(|o| o.name == c.name),
                "{} twice",
                c.name
            );
            let base = c.name.split('[').next().unwrap_or(c.name);
            let suffix = match c.unit {
                "s" => "_s",
                "m" => "_m",
                "rad" => "_rad",
                "m/s" => "_mps",
                "rad/s" => "_radps",
                "m/s2" => "_mps2",
                "N" => "_n",
                "" => "",
                u => panic!("{}: unit {u} has no suffix rule", c.name),
            };
            assert!(base.ends_with(suffix), "{} vs {}", c.name, c.unit);
        }
    }
}
