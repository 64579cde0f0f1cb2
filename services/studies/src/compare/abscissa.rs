//! The abscissa of the comparison's figures: time or the distance along X.

use ddev_sim::SimRow;

/// Time (`over_t`) or X, with its axis label.
pub(super) struct Abscissa {
    pub over_t: bool,
    pub label: &'static str,
}

impl Abscissa {
    pub fn of(&self, r: &SimRow) -> f64 {
        match self.over_t {
            true => r.plant.state.t_s,
            false => r.plant.state.x_m,
        }
    }
}
