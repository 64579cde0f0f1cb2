//! Yaw and position: dead reckoning with the velocity filter's v_x, v_y, r between GNSS
//! fixes; each fix corrects the pose it describes (the estimate of `measured_s`, kept in a
//! history) and the correction is carried to the present. Variances grow between fixes.

use ddev_vehicle::sensors::GnssReading;

use crate::config::EstimatorConfig;

/// Ticks of pose history: covers a GNSS latency up to 0.63 s at 100 Hz.
pub const HISTORY: usize = 64;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Past {
    t_s: f64,
    x: f64,
    y: f64,
    yaw: f64,
}

/// Outcome of a fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fix {
    Accepted,
    /// Beyond the gate (a jump), or older than the history.
    Rejected,
}

#[derive(Debug, Clone, Copy)]
pub struct PoseFilter {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Variance of each position axis, m², and of the yaw, rad².
    pub p_pos: f64,
    pub p_yaw: f64,
    pub started: bool,
    history: [Past; HISTORY],
    head: usize,
    len: usize,
    cfg: EstimatorConfig,
    /// The tick, s (a fix matches the history entry within 0.6 of it).
    dt: f64,
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl PoseFilter {
    pub fn new(cfg: EstimatorConfig, dt: f64) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            p_pos: 1e6,
            p_yaw: 10.0,
            started: false,
            history: [Past::default(); HISTORY],
            head: 0,
            len: 0,
            cfg,
            dt,
        }
    }

    /// Advance by `dt` at body velocities (v_x, v_y), yaw rate r with their variances.
    pub fn predict(&mut self, t_s: f64, dt: f64, v: (f64, f64, f64), var: (f64, f64, f64)) {
        if !self.started {
            return;
        }
        let (vx, vy, r) = v;
        let (sy, cy) = self.yaw.sin_cos();
        self.x += dt * (vx * cy - vy * sy);
        self.y += dt * (vx * sy + vy * cy);
        self.yaw = wrap(self.yaw + dt * r);
        let pc = self.cfg.process;
        let speed2 = vx * vx + vy * vy;
        self.p_pos +=
            dt * dt * (var.0 + var.1 + speed2 * self.p_yaw) + pc.position_mps.powi(2) * dt;
        self.p_yaw += dt * dt * var.2 + pc.heading_radps.powi(2) * dt;
        self.head = (self.head + 1) % HISTORY;
        self.history[self.head] = Past {
            t_s,
            x: self.x,
            y: self.y,
            yaw: self.yaw,
        };
        self.len = (self.len + 1).min(HISTORY);
    }

    fn past(&self, t_s: f64) -> Option<usize> {
        (0..self.len)
            .map(|back| (self.head + HISTORY - back) % HISTORY)
            .min_by(|a, b| {
                (self.history[*a].t_s - t_s)
                    .abs()
                    .total_cmp(&(self.history[*b].t_s - t_s).abs())
            })
            .filter(|i| (self.history[*i].t_s - t_s).abs() < 0.6 * self.dt)
    }

    /// Fuse a fix: the first one starts the pose (carried to the present with v).
    pub fn fix(&mut self, g: &GnssReading, now_s: f64, v: (f64, f64)) -> Fix {
        let n = self.cfg.noise;
        if !self.started {
            let dt = now_s - g.measured_s;
            let (sy, cy) = g.heading_rad.sin_cos();
            self.x = g.x_m + dt * (v.0 * cy - v.1 * sy);
            self.y = g.y_m + dt * (v.0 * sy + v.1 * cy);
            self.yaw = wrap(g.heading_rad);
            self.p_pos = n.gnss_position_m.powi(2) * 4.0;
            self.p_yaw = n.gnss_heading_rad.powi(2) * 4.0;
            self.started = true;
            self.len = 0;
            return Fix::Accepted;
        }
        let Some(i) = self.past(g.measured_s) else {
            return Fix::Rejected;
        };
        let then = self.history[i];
        let (ex, ey, eyaw) = (
            g.x_m - then.x,
            g.y_m - then.y,
            wrap(g.heading_rad - then.yaw),
        );
        let g2 = self.cfg.gate.sigma.powi(2);
        let (s_pos, s_yaw) = (
            self.p_pos + n.gnss_position_m.powi(2),
            self.p_yaw + n.gnss_heading_rad.powi(2),
        );
        if (ex * ex + ey * ey) > 2.0 * g2 * s_pos || eyaw * eyaw > g2 * s_yaw {
            return Fix::Rejected;
        }
        let (kp, ky) = (self.p_pos / s_pos, self.p_yaw / s_yaw);
        let (dx, dy, dyaw) = (kp * ex, kp * ey, ky * eyaw);
        self.x += dx;
        self.y += dy;
        self.yaw = wrap(self.yaw + dyaw);
        for p in &mut self.history {
            p.x += dx;
            p.y += dy;
            p.yaw = wrap(p.yaw + dyaw);
        }
        self.p_pos *= 1.0 - kp;
        self.p_yaw *= 1.0 - ky;
        Fix::Accepted
    }
}
