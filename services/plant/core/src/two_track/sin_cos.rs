//! sin and cos of the yaw and road-wheel angles without a libm call per stage: a series
//! around anchor angles, libm only when an angle crosses to the next anchor.

use ddev_vehicle::tire::four;

/// Spacing of the angles at which [`SinCos`] calls libm, rad (a power of two, so that its
/// multiples are exact).
const ANCHOR_STEP_RAD: f64 = 1.0 / 64.0;

/// Largest increment for which [`SinCos::near`] uses its series instead of libm: an anchor
/// step plus a stage's motion. The first terms the series drops, ε⁹/9! and ε¹⁰/10!,
/// stay below 6e-18 there, far under an ulp of the result.
const SERIES_MAX_RAD: f64 = 0.05;

/// sin and cos at an anchor angle, and of angles near it without a libm call. Anchors sit
/// on multiples of [`ANCHOR_STEP_RAD`], so the sin/cos of any angle is a function of that
/// angle alone (a restored plant computes the same), while libm is called only when the yaw
/// or the road-wheel angle crosses to the next anchor.
#[derive(Debug, Clone, Copy)]
pub(super) struct SinCos {
    at: f64,
    sin: f64,
    cos: f64,
}

impl Default for SinCos {
    fn default() -> Self {
        Self::of(0.0)
    }
}

impl SinCos {
    pub(super) fn of(at: f64) -> Self {
        let (sin, cos) = at.sin_cos();
        Self { at, sin, cos }
    }

    /// The anchor of `a`, the multiple of [`ANCHOR_STEP_RAD`] next to it toward zero (so
    /// |a − anchor| < one step): this one when it is, else libm at the new one.
    #[inline(always)]
    pub(super) fn anchor_for(self, a: f64) -> Self {
        // truncation toward zero (a plain conversion, no libm round); NaN and the
        // unreachable |a| > 1e17 land on some anchor, from which `near` gives NaN or libm
        let at = ((a * (1.0 / ANCHOR_STEP_RAD)) as i64) as f64 * ANCHOR_STEP_RAD;
        if at == self.at { self } else { Self::of(at) }
    }

    /// (sin a, cos a) by the addition theorem with the Taylor series of ε = a − at (to ε⁸);
    /// libm's sin_cos when |ε| > [`SERIES_MAX_RAD`].
    #[inline(always)]
    pub(super) fn near(&self, a: f64) -> (f64, f64) {
        let e = a - self.at;
        if e.abs() > SERIES_MAX_RAD {
            return a.sin_cos();
        }
        self.series(e)
    }

    /// [`SinCos::near`] of four angles, side by side when all are within reach.
    #[inline(always)]
    pub(super) fn near4(&self, a: [f64; 4]) -> ([f64; 4], [f64; 4]) {
        let e = four(|i| a[i] - self.at);
        let sc = if e.iter().all(|e| e.abs() <= SERIES_MAX_RAD) {
            four(|i| self.series(e[i]))
        } else {
            four(|i| self.near(a[i]))
        };
        (four(|i| sc[i].0), four(|i| sc[i].1))
    }

    #[inline(always)]
    fn series(&self, e: f64) -> (f64, f64) {
        let e2 = e * e;
        // sin ε = ε − ε³/3! + ε⁵/5! − ε⁷/7!;  1 − cos ε = ε²/2! − ε⁴/4! + ε⁶/6! − ε⁸/8!
        let sin_e =
            e - e * e2 * (1.0 / 6.0) * (1.0 - e2 * (1.0 / 20.0) * (1.0 - e2 * (1.0 / 42.0)));
        let one_minus_cos_e = e2
            * 0.5
            * (1.0 - e2 * (1.0 / 12.0) * (1.0 - e2 * (1.0 / 30.0) * (1.0 - e2 * (1.0 / 56.0))));
        (
            self.sin + (self.cos * sin_e - self.sin * one_minus_cos_e),
            self.cos - (self.sin * sin_e + self.cos * one_minus_cos_e),
        )
    }
}
