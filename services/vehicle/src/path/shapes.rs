//! The centre lines the paths are built from: the tanh double lane change and the lane
//! centre lines through the gates of ISO 3888-1 and ISO 3888-2.

/// The tanh double lane change (Gong): returns (Y, dY/dX, d²Y/dX²) at X.
pub fn double_lane_change(x: f64) -> (f64, f64, f64) {
    const SHAPE: f64 = 2.4;
    const DX1: f64 = 25.0;
    const DX2: f64 = 21.95;
    const DY1: f64 = 4.05;
    const DY2: f64 = 5.7;
    const XS1: f64 = 27.19;
    const XS2: f64 = 56.46;
    let term = |dy: f64, dx: f64, xs: f64| {
        let k = SHAPE / dx;
        let z = k * (x - xs) - SHAPE / 2.0;
        let t = z.tanh();
        let sech2 = 1.0 - t * t;
        (
            dy / 2.0 * (1.0 + t),
            dy / 2.0 * k * sech2,
            -dy * k * k * sech2 * t,
        )
    };
    let (y1, d1, dd1) = term(DY1, DX1, XS1);
    let (y2, d2, dd2) = term(DY2, DX2, XS2);
    (y1 - y2, d1 - d2, dd1 - dd2)
}

/// One gate of an ISO 3888 course: X range and lateral edges, m.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gate {
    pub x_start: f64,
    pub x_end: f64,
    pub y_right: f64,
    pub y_left: f64,
}

impl Gate {
    pub fn centre(&self) -> f64 {
        0.5 * (self.y_right + self.y_left)
    }
}

/// The three gates (entry, offset lane, exit) of ISO 3888-1 for a vehicle of width `w`.
/// Lane widths 1.1w + 0.25, 1.2w + 0.25, 1.3w + 0.25; section lengths 15, 30, 25, 25, 15 m;
/// the offset lane's right edge at Y = 3.5 m; entry and exit lanes share their right edge.
pub fn iso3888_1_gates(w: f64) -> [Gate; 3] {
    let a = 1.1 * w + 0.25;
    let right = -a / 2.0;
    [
        Gate {
            x_start: 0.0,
            x_end: 15.0,
            y_right: right,
            y_left: a / 2.0,
        },
        Gate {
            x_start: 45.0,
            x_end: 70.0,
            y_right: 3.5,
            y_left: 3.5 + 1.2 * w + 0.25,
        },
        Gate {
            x_start: 95.0,
            x_end: 110.0,
            y_right: right,
            y_left: right + 1.3 * w + 0.25,
        },
    ]
}

/// The three gates of ISO 3888-2 for a vehicle of width `w`: entry 1.1w + 0.25 wide over
/// 12 m; offset lane w + 1 wide over 11 m, its right edge 1 m left of the entry's left edge;
/// exit 3 m wide over 12 m, its right edge on the entry's right edge.
pub fn iso3888_2_gates(w: f64) -> [Gate; 3] {
    let a = 1.1 * w + 0.25;
    let right = -a / 2.0;
    let b_right = a / 2.0 + 1.0;
    [
        Gate {
            x_start: 0.0,
            x_end: 12.0,
            y_right: right,
            y_left: a / 2.0,
        },
        Gate {
            x_start: 25.5,
            x_end: 36.5,
            y_right: b_right,
            y_left: b_right + w + 1.0,
        },
        Gate {
            x_start: 49.0,
            x_end: 61.0,
            y_right: right,
            y_left: right + 3.0,
        },
    ]
}

/// Centre line through gates: constant in each gate, quintic smoothstep between them
/// (continuous in Y, Y' and Y''). Returns (Y, Y', Y'').
pub(super) fn gate_centre_line(gates: &[Gate; 3], x: f64) -> (f64, f64, f64) {
    if x <= gates[0].x_end {
        return (gates[0].centre(), 0.0, 0.0);
    }
    for pair in gates.windows(2) {
        let (g0, g1) = (pair[0], pair[1]);
        if x <= g1.x_start {
            let len = g1.x_start - g0.x_end;
            let t = (x - g0.x_end) / len;
            let dy = g1.centre() - g0.centre();
            let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
            let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t) / len;
            let dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t) / (len * len);
            return (g0.centre() + dy * s, dy * ds, dy * dds);
        }
        if x <= g1.x_end {
            return (g1.centre(), 0.0, 0.0);
        }
    }
    (gates[2].centre(), 0.0, 0.0)
}
