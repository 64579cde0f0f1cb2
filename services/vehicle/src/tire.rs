//! Brush tire lateral force (eq. 3) and the effective cornering stiffness AMPC uses to
//! correct C (text after eq. 6).
//!
//! Sign convention of the paper: F_y = C·α with C < 0, α = (v_y + a·r)/v_x − δ (eq. 4-5);
//! the brush force opposes the slip angle. `ca` below is the positive magnitude |C|.

/// Full-sliding slip angle α_sl = atan(3 μ F_z / C_α).
pub fn sliding_angle(ca: f64, mu: f64, fz: f64) -> f64 {
    (3.0 * mu * fz / ca).atan()
}

/// The brush tire of eq. 3 at one (C_α, μ, F_z), with the constants of its cubic
/// precomputed so that a force costs no division (the plant evaluates it 16 times a ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrushTire {
    ca: f64,
    /// μ F_z, the sliding force.
    f_max: f64,
    /// tan α_sl = 3 μ F_z / C_α.
    tan_sl: f64,
    inv_3f: f64,
    inv_27f2: f64,
}

impl BrushTire {
    /// `ca` > 0 per tire, `mu` ≥ 0, `fz` ≥ 0.
    #[inline(always)]
    pub fn new(ca: f64, mu: f64, fz: f64) -> Self {
        let f_max = mu * fz;
        // one division: 1/(27 f²) = (1/(3f))² / 3
        let inv_3f = if f_max > 0.0 {
            1.0 / (3.0 * f_max)
        } else {
            0.0
        };
        let inv_27f2 = inv_3f * inv_3f * (1.0 / 3.0);
        Self {
            ca,
            f_max,
            tan_sl: 3.0 * f_max / ca,
            inv_3f,
            inv_27f2,
        }
    }

    /// μ F_z.
    #[inline(always)]
    pub fn f_max(&self) -> f64 {
        self.f_max
    }

    /// Lateral force of eq. 3 from tan(α): the plant has the velocity ratio, so no
    /// trigonometry is needed.
    #[inline(always)]
    pub fn force_tan(&self, tan_alpha: f64) -> f64 {
        let t = tan_alpha;
        let z = self.ca * t;
        // both branches computed, one picked (no jump): four wheels can go side by side
        let adhesion = -z + z * z.abs() * self.inv_3f - z * z * z * self.inv_27f2;
        let sliding = -self.f_max * t.signum();
        if t.abs() < self.tan_sl {
            adhesion
        } else {
            sliding
        }
    }
}

/// `[f(0), f(1), f(2), f(3)]`: four values side by side (the wheels FL, FR, RL, RR, or the
/// plant's four RK4 stages), written out so that it is always inlined (`array::map` and `from_fn` may stay calls, which keeps the plant's
/// AVX2 build from compiling them for AVX2).
#[inline(always)]
pub fn four<T>(mut f: impl FnMut(usize) -> T) -> [T; 4] {
    [f(0), f(1), f(2), f(3)]
}

/// Four [`BrushTire`]s side by side (FL, FR, RL, RR), field by field: the layout in which
/// the plant evaluates its four wheels in paired lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrushTires {
    ca: [f64; 4],
    f_max: [f64; 4],
    tan_sl: [f64; 4],
    inv_3f: [f64; 4],
    inv_27f2: [f64; 4],
}

impl BrushTires {
    /// The tires at `ca`, `mu`, `fz` per wheel (see [`BrushTire::new`]).
    #[inline(always)]
    pub fn new(ca: &[f64; 4], mu: &[f64; 4], fz: &[f64; 4]) -> Self {
        let t = four(|i| BrushTire::new(ca[i], mu[i], fz[i]));
        Self {
            ca: four(|i| t[i].ca),
            f_max: four(|i| t[i].f_max),
            tan_sl: four(|i| t[i].tan_sl),
            inv_3f: four(|i| t[i].inv_3f),
            inv_27f2: four(|i| t[i].inv_27f2),
        }
    }

    /// Wheel `i` as one tire.
    #[inline(always)]
    pub fn tire(&self, i: usize) -> BrushTire {
        BrushTire {
            ca: self.ca[i],
            f_max: self.f_max[i],
            tan_sl: self.tan_sl[i],
            inv_3f: self.inv_3f[i],
            inv_27f2: self.inv_27f2[i],
        }
    }

    /// μ F_z per wheel.
    #[inline(always)]
    pub fn f_max(&self) -> [f64; 4] {
        self.f_max
    }

    /// [`BrushTire::force_tan`] of each wheel.
    #[inline(always)]
    pub fn force_tan(&self, tan_alpha: &[f64; 4]) -> [f64; 4] {
        four(|i| self.tire(i).force_tan(tan_alpha[i]))
    }
}

/// Whether (F_x, F_y) lies on or inside the friction ellipse of radius `f_max`, where
/// [`friction_ellipse`] leaves it unchanged.
#[inline(always)]
pub fn inside_friction_ellipse(fx0: f64, fy0: f64, f_max: f64) -> bool {
    fx0 * fx0 + fy0 * fy0 <= f_max * f_max
}

/// Combined slip: (F_x, F_y) scaled back onto the friction ellipse of radius `f_max` = μ F_z
/// when it lies outside (the plant's tires and the estimator's model).
#[inline(always)]
pub fn friction_ellipse(fx0: f64, fy0: f64, f_max: f64) -> (f64, f64) {
    if inside_friction_ellipse(fx0, fy0, f_max) {
        return (fx0, fy0);
    }
    let k = f_max / (fx0 * fx0 + fy0 * fy0).sqrt();
    (fx0 * k, fy0 * k)
}

/// Brush lateral force of eq. 3 from tan(α). `ca` > 0 per tire, `fz` ≥ 0.
pub fn brush_lateral_force_tan(ca: f64, mu: f64, fz: f64, tan_alpha: f64) -> f64 {
    BrushTire::new(ca, mu, fz).force_tan(tan_alpha)
}

/// Brush lateral force of eq. 3 at slip angle `alpha` (rad).
pub fn brush_lateral_force(ca: f64, mu: f64, fz: f64, alpha: f64) -> f64 {
    brush_lateral_force_tan(ca, mu, fz, alpha.tan())
}

/// Effective (secant) cornering stiffness at `alpha`: the C with C·α = F_y,brush(α), in the
/// paper's sign (negative). Tends to −`ca` as α → 0 and falls in magnitude as the tire
/// saturates, which is how AMPC corrects its linear model to the current operating point.
pub fn effective_cornering_stiffness(ca: f64, mu: f64, fz: f64, alpha: f64) -> f64 {
    if alpha.abs() < 1e-6 {
        return -ca;
    }
    brush_lateral_force(ca, mu, fz, alpha) / alpha
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brush_force_matches_the_golden_file() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/brush_tire_golden.json"
        ))
        .unwrap();
        let g: serde_json::Value = serde_json::from_str(&text).unwrap();
        let case = &g["cases"][0];
        let (ca, fz, mu) = (
            case["Ca"].as_f64().unwrap(),
            case["Fz"].as_f64().unwrap(),
            case["mu"].as_f64().unwrap(),
        );
        let a_sl = case["alpha_sl_rad"].as_f64().unwrap();
        assert!((sliding_angle(ca, mu, fz) - a_sl).abs() < 1e-12);
        let mut n = 0;
        for (key, want) in case["Fy"].as_object().unwrap() {
            let alpha = match key.as_str() {
                "a_sl" => a_sl,
                "a_sl*0.999" => a_sl * 0.999,
                k => k.parse().unwrap(),
            };
            let got = brush_lateral_force(ca, mu, fz, alpha);
            let want = want.as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-6 * want.abs().max(1.0),
                "{key}: {got} vs {want}"
            );
            n += 1;
        }
        assert!(n >= 8);
    }

    #[test]
    fn effective_stiffness_is_linear_at_zero_and_falls_with_slip() {
        let (ca, mu, fz) = (77223.0, 0.6, 4960.0);
        assert_eq!(effective_cornering_stiffness(ca, mu, fz, 0.0), -ca);
        let small = effective_cornering_stiffness(ca, mu, fz, 1e-4);
        assert!((small + ca).abs() / ca < 1e-3);
        let mut last = -ca;
        for i in 1..20 {
            let c = effective_cornering_stiffness(ca, mu, fz, 0.01 * f64::from(i));
            assert!(c < 0.0 && c > last, "magnitude decreases monotonically");
            last = c;
        }
        // symmetric in α
        assert_eq!(
            effective_cornering_stiffness(ca, mu, fz, 0.05),
            effective_cornering_stiffness(ca, mu, fz, -0.05)
        );
    }
}
