//! Vehicle parameters: Table 1 of the paper plus what the paper leaves open
//! (`configs/vehicle/paper.toml` documents where each value comes from).

use std::path::Path;

use serde::Deserialize;

use crate::config::{ConfigError, FieldError, Validate, check_positive, check_range};

/// Standard gravity used throughout, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    pub chassis: Chassis,
    pub tire: Tire,
    pub motor: Motor,
    pub steering: Steering,
    pub resistance: Resistance,
}

/// Rigid body (Table 1, plus CG height).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chassis {
    pub mass_kg: f64,
    pub yaw_inertia_kg_m2: f64,
    /// a: CG to front axle.
    pub cg_to_front_axle_m: f64,
    /// b: CG to rear axle.
    pub cg_to_rear_axle_m: f64,
    pub track_width_m: f64,
    pub cg_height_m: f64,
    /// Outer dimensions of the body (the footprint ISO 3888 cones are scored against).
    pub body_length_m: f64,
    pub body_width_m: f64,
    /// Front axle to the front of the body.
    pub front_overhang_m: f64,
}

/// Tires and wheels. Cornering stiffness per tire with the paper's sign (negative:
/// F_y = C·α with α = (v_y + a·r)/v_x − δ, eq. 4-5); the axle models use 2·C.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tire {
    pub wheel_radius_m: f64,
    pub cornering_stiffness_front_n_per_rad: f64,
    pub cornering_stiffness_rear_n_per_rad: f64,
    /// C_l of eq. 6 per tire, N per unit slip ratio.
    pub longitudinal_stiffness_n: f64,
    pub wheel_inertia_kg_m2: f64,
    /// Lower bound of the speed that divides the slip ratio (keeps the wheel ODE non-stiff).
    pub slip_speed_floor_mps: f64,
}

/// In-wheel hub motors: first-order torque lag with a symmetric limit.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motor {
    pub peak_torque_nm: f64,
    pub time_constant_s: f64,
}

/// Front steering actuator: first-order lag, rate and angle limits (road-wheel angle).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Steering {
    pub max_angle_rad: f64,
    pub max_rate_radps: f64,
    pub time_constant_s: f64,
}

/// Driving resistances.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resistance {
    /// c_d·A.
    pub drag_area_m2: f64,
    pub air_density_kg_m3: f64,
    pub rolling_resistance_coeff: f64,
}

impl VehicleParams {
    /// The paper's vehicle, compiled in (the same file as `configs/vehicle/paper.toml`).
    pub fn paper() -> Result<Self, ConfigError> {
        let (file, text) = crate::config::embedded::VEHICLE_PAPER;
        crate::config::parse_toml(text, Path::new(file))
    }

    /// Wheelbase L = a + b.
    pub fn wheelbase_m(&self) -> f64 {
        self.chassis.cg_to_front_axle_m + self.chassis.cg_to_rear_axle_m
    }

    /// Static vertical loads FL, FR, RL, RR.
    pub fn static_wheel_loads_n(&self) -> [f64; 4] {
        let c = &self.chassis;
        let w = c.mass_kg * GRAVITY_MPS2;
        let front = w * c.cg_to_rear_axle_m / self.wheelbase_m() / 2.0;
        let rear = w * c.cg_to_front_axle_m / self.wheelbase_m() / 2.0;
        [front, front, rear, rear]
    }

    /// Understeer (stability) factor K of r/δ = v/(L(1 + K v²)), s²/m², linear tires.
    pub fn stability_factor(&self) -> f64 {
        let c = &self.chassis;
        let l = self.wheelbase_m();
        let cf = 2.0 * self.tire.cornering_stiffness_front_n_per_rad.abs();
        let cr = 2.0 * self.tire.cornering_stiffness_rear_n_per_rad.abs();
        c.mass_kg / (l * l) * (c.cg_to_rear_axle_m / cf - c.cg_to_front_axle_m / cr)
    }
}

impl Validate for VehicleParams {
    fn validate(&self) -> Result<(), FieldError> {
        let c = &self.chassis;
        (|| {
            check_positive("mass_kg", c.mass_kg, 1.0e5)?;
            check_positive("yaw_inertia_kg_m2", c.yaw_inertia_kg_m2, 1.0e6)?;
            check_positive("cg_to_front_axle_m", c.cg_to_front_axle_m, 10.0)?;
            check_positive("cg_to_rear_axle_m", c.cg_to_rear_axle_m, 10.0)?;
            check_positive("track_width_m", c.track_width_m, 5.0)?;
            check_positive("cg_height_m", c.cg_height_m, 3.0)?;
            check_range("body_width_m", c.body_width_m, c.track_width_m, 5.0)?;
            check_positive("front_overhang_m", c.front_overhang_m, 5.0)?;
            let wheelbase = c.cg_to_front_axle_m + c.cg_to_rear_axle_m;
            check_range(
                "body_length_m",
                c.body_length_m,
                wheelbase + c.front_overhang_m,
                30.0,
            )
        })()
        .map_err(|e| e.within("chassis"))?;
        let t = &self.tire;
        (|| {
            check_positive("wheel_radius_m", t.wheel_radius_m, 2.0)?;
            let neg = |f: &str, v: f64| {
                check_range(f, v, -1.0e7, -1.0).map_err(|e| FieldError {
                    allowed:
                        "allowed: [-1e7, -1] (negative: the paper's sign convention, per tire)"
                            .into(),
                    ..e
                })
            };
            neg(
                "cornering_stiffness_front_n_per_rad",
                t.cornering_stiffness_front_n_per_rad,
            )?;
            neg(
                "cornering_stiffness_rear_n_per_rad",
                t.cornering_stiffness_rear_n_per_rad,
            )?;
            check_positive(
                "longitudinal_stiffness_n",
                t.longitudinal_stiffness_n,
                1.0e7,
            )?;
            check_positive("wheel_inertia_kg_m2", t.wheel_inertia_kg_m2, 100.0)?;
            check_positive("slip_speed_floor_mps", t.slip_speed_floor_mps, 20.0)
        })()
        .map_err(|e| e.within("tire"))?;
        (|| {
            check_positive("peak_torque_nm", self.motor.peak_torque_nm, 1.0e4)?;
            check_positive("time_constant_s", self.motor.time_constant_s, 1.0)
        })()
        .map_err(|e| e.within("motor"))?;
        let s = &self.steering;
        (|| {
            check_positive("max_angle_rad", s.max_angle_rad, 1.0)?;
            check_positive("max_rate_radps", s.max_rate_radps, 10.0)?;
            check_positive("time_constant_s", s.time_constant_s, 1.0)
        })()
        .map_err(|e| e.within("steering"))?;
        let r = &self.resistance;
        (|| {
            check_range("drag_area_m2", r.drag_area_m2, 0.0, 20.0)?;
            check_range("air_density_kg_m3", r.air_density_kg_m3, 0.0, 2.0)?;
            check_range(
                "rolling_resistance_coeff",
                r.rolling_resistance_coeff,
                0.0,
                0.1,
            )
        })()
        .map_err(|e| e.within("resistance"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_toml;

    const PAPER: &str = include_str!("../../../configs/vehicle/paper.toml");

    fn reference() -> serde_json::Value {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/lqr_golden.json"
        ))
        .expect("tests/data/lqr_golden.json of this crate");
        serde_json::from_str(&text).unwrap()
    }

    #[test]
    fn paper_file_holds_table_1() {
        let p = VehicleParams::paper().unwrap();
        let r = &reference()["params"];
        assert_eq!(p.chassis.mass_kg, r["m"].as_f64().unwrap());
        assert_eq!(p.chassis.yaw_inertia_kg_m2, r["Iz"].as_f64().unwrap());
        assert_eq!(p.chassis.cg_to_front_axle_m, r["a"].as_f64().unwrap());
        assert_eq!(p.chassis.cg_to_rear_axle_m, r["b"].as_f64().unwrap());
        assert_eq!(
            p.tire.cornering_stiffness_front_n_per_rad,
            r["Cf_per_tire"].as_f64().unwrap()
        );
        assert_eq!(
            p.tire.cornering_stiffness_rear_n_per_rad,
            r["Cr_per_tire"].as_f64().unwrap()
        );
        assert!((p.wheelbase_m() - r["L"].as_f64().unwrap()).abs() < 1e-12);
    }

    #[test]
    fn stability_factor_matches_the_reference() {
        let k = reference()["stability_factor_K"].as_f64().unwrap();
        assert!(
            (VehicleParams::paper().unwrap().stability_factor() - k).abs()
                < 1e-12 * k.abs().max(1.0)
        );
    }

    /// The paper file with the line that sets `key` replaced by `line` (removed when empty).
    fn edit(key: &str, line: &str) -> String {
        let mut found = false;
        let out: Vec<&str> = PAPER
            .lines()
            .filter_map(|l| {
                if l.split('=').next().map(str::trim) == Some(key) && !found {
                    found = true;
                    (!line.is_empty()).then_some(line)
                } else {
                    Some(l)
                }
            })
            .collect();
        assert!(found, "{key}");
        out.join("\n")
    }

    fn load_err(text: &str) -> String {
        parse_toml::<VehicleParams>(text, Path::new("v.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_vehicle_files_are_refused_naming_the_field() {
        let unknown = load_err(&edit("mass_kg", "mass_kg = 1860.0\nmass_lb = 4100.0"));
        assert!(
            unknown.contains("chassis.mass_lb") && unknown.contains("unknown field"),
            "{unknown}"
        );
        let missing = load_err(&edit("mass_kg", ""));
        assert!(
            missing.contains("[chassis]") && missing.contains("missing field `mass_kg`"),
            "{missing}"
        );
        let wrong_type = load_err(&edit("mass_kg", "mass_kg = \"1860\""));
        assert!(
            wrong_type.contains("chassis.mass_kg") && wrong_type.contains("invalid type"),
            "{wrong_type}"
        );
        let negative = load_err(&edit("mass_kg", "mass_kg = -1860.0"));
        assert!(
            negative.contains("chassis.mass_kg = -1860")
                && negative.contains("allowed: (0, 100000]"),
            "{negative}"
        );
        let sign = load_err(&edit(
            "cornering_stiffness_front_n_per_rad",
            "cornering_stiffness_front_n_per_rad = 77223.0",
        ));
        assert!(
            sign.contains("tire.cornering_stiffness_front_n_per_rad") && sign.contains("negative"),
            "{sign}"
        );
        for e in [unknown, missing, wrong_type, negative, sign] {
            assert!(e.starts_with("v.toml") && !e.contains('\n'), "{e}");
        }
    }
}

/// Quasi-static load transfer: vertical wheel loads (FL, FR, RL, RR) from the body-frame
/// accelerations, with the static split by axle. No roll or pitch dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadTransfer {
    static_n: [f64; 4],
    /// ΔF_z per m/s² of a_x, per wheel (front loses, rear gains).
    k_long: f64,
    /// ΔF_z per m/s² of a_y on the front and rear axles (a_y > 0 loads the right wheels).
    k_lat_front: f64,
    k_lat_rear: f64,
}

impl LoadTransfer {
    pub fn new(p: &VehicleParams) -> Self {
        let c = &p.chassis;
        let l = p.wheelbase_m();
        let mh = c.mass_kg * c.cg_height_m;
        Self {
            static_n: p.static_wheel_loads_n(),
            k_long: mh / l / 2.0,
            k_lat_front: mh / c.track_width_m * c.cg_to_rear_axle_m / l,
            k_lat_rear: mh / c.track_width_m * c.cg_to_front_axle_m / l,
        }
    }

    /// Static loads, m g split by axle.
    pub fn static_loads_n(&self) -> [f64; 4] {
        self.static_n
    }

    /// Loads at body accelerations `ax`, `ay` (m/s²), each at least `floor_n`.
    #[inline]
    pub fn loads_n(&self, ax: f64, ay: f64, floor_n: f64) -> [f64; 4] {
        let dl = self.k_long * ax;
        let (df, dr) = (self.k_lat_front * ay, self.k_lat_rear * ay);
        let s = self.static_n;
        [
            (s[0] - dl - df).max(floor_n),
            (s[1] - dl + df).max(floor_n),
            (s[2] + dl - dr).max(floor_n),
            (s[3] + dl + dr).max(floor_n),
        ]
    }
}
