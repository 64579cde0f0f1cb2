//! The CAN bridge's safety rules, the last authority before the motors: every command is
//! validated (finite, |T| ≤ T_max, |δ| ≤ δ_max, seq strictly increasing); growth of |T| and
//! any change of δ are rate limited; when no fresh valid command has arrived for more than
//! `stale_ticks` ticks the bridge commands zero torque and holds the steering (safe state),
//! and it leaves the safe state only on a fresh valid command.
//!
//! A drop of |T| toward zero is never rate limited: zero torque is the safe state.

/// `configs/can/bridge.toml`: the limits the vehicle file does not give.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeFile {
    pub stale_ticks: u32,
    pub torque_rate_max_nmps: f64,
    pub delta_rate_max_radps: f64,
    /// CAN timeout of the emulated inverters (vehicle side), ticks.
    pub ecu_timeout_ticks: u32,
    /// The bridge's timeout on each ECU's feedback frames, ticks: a silent inverter's wheel
    /// is then unavailable (zero torque; the allocator re-allocates on the others).
    pub feedback_timeout_ticks: u32,
}

impl ddev_vehicle::Validate for BridgeFile {
    fn validate(&self) -> Result<(), ddev_vehicle::FieldError> {
        use ddev_vehicle::config::check_positive;
        if !(1..=100).contains(&self.stale_ticks) {
            return Err(ddev_vehicle::FieldError::new(
                "stale_ticks",
                self.stale_ticks,
                "allowed: [1, 100]",
            ));
        }
        if !(1..=100).contains(&self.ecu_timeout_ticks) {
            return Err(ddev_vehicle::FieldError::new(
                "ecu_timeout_ticks",
                self.ecu_timeout_ticks,
                "allowed: [1, 100]",
            ));
        }
        if !(1..=100).contains(&self.feedback_timeout_ticks) {
            return Err(ddev_vehicle::FieldError::new(
                "feedback_timeout_ticks",
                self.feedback_timeout_ticks,
                "allowed: [1, 100]",
            ));
        }
        check_positive("torque_rate_max_nmps", self.torque_rate_max_nmps, 1e7)?;
        check_positive("delta_rate_max_radps", self.delta_rate_max_radps, 10.0)
    }
}

impl BridgeConfig {
    /// The bridge for a vehicle: T_max and δ_max from its parameters.
    pub fn new(params: &ddev_vehicle::VehicleParams, file: &BridgeFile, period_s: f64) -> Self {
        Self {
            t_max_nm: params.motor.peak_torque_nm,
            torque_rate_max_nmps: file.torque_rate_max_nmps,
            delta_max_rad: params.steering.max_angle_rad,
            delta_rate_max_radps: file.delta_rate_max_radps,
            stale_ticks: file.stale_ticks,
            period_s,
        }
    }
}

/// Limits of the bridge (from the vehicle file and the topology).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeConfig {
    pub t_max_nm: f64,
    /// Largest growth of |T| per second, N m/s.
    pub torque_rate_max_nmps: f64,
    pub delta_max_rad: f64,
    pub delta_rate_max_radps: f64,
    pub stale_ticks: u32,
    pub period_s: f64,
}

/// The command of one tick as the bridge receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeCommand {
    pub seq: u64,
    pub torque_nm: [f64; 4],
    pub delta_rad: f64,
}

/// Why a command was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    NotFinite,
    TorqueOverLimit,
    SteeringOverLimit,
    SeqNotIncreasing,
}

/// Counters for Health.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    pub accepted: u64,
    pub not_finite: u64,
    pub torque_over_limit: u64,
    pub steering_over_limit: u64,
    pub seq_not_increasing: u64,
    pub missing: u64,
    pub safe_state_entries: u64,
}

/// What the bridge sends this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BridgeOutput {
    pub torque_nm: [f64; 4],
    pub delta_rad: f64,
    pub safe_state: bool,
    pub rejected: Option<Rejection>,
}

/// The bridge's state.
#[derive(Debug, Clone)]
pub struct Bridge {
    cfg: BridgeConfig,
    last_seq: Option<u64>,
    torque: [f64; 4],
    delta: f64,
    target_torque: [f64; 4],
    target_delta: f64,
    since_valid: u32,
    safe: bool,
    counters: BridgeCounters,
}

impl Bridge {
    /// Before the first valid command: hold the steering where the wheel is (the steering
    /// ECU's reported angle, clamped to the limit), so that a restarted bridge's rate limiter
    /// starts from the wheel, not from 0 rad. Ignored once a command was accepted.
    pub fn start_steering_from(&mut self, delta_rad: f64) {
        if self.last_seq.is_none() && delta_rad.is_finite() {
            let d = delta_rad.clamp(-self.cfg.delta_max_rad, self.cfg.delta_max_rad);
            self.delta = d;
            self.target_delta = d;
        }
    }

    /// Whether a valid command has been accepted yet.
    pub fn started(&self) -> bool {
        self.last_seq.is_some()
    }

    /// A bridge that starts in the safe state (zero torque) until the first valid command.
    pub fn new(cfg: BridgeConfig, initial_delta_rad: f64) -> Self {
        Self {
            cfg,
            last_seq: None,
            torque: [0.0; 4],
            delta: initial_delta_rad,
            target_torque: [0.0; 4],
            target_delta: initial_delta_rad,
            since_valid: cfg.stale_ticks + 1,
            safe: true,
            counters: BridgeCounters::default(),
        }
    }

    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    fn validate(&self, c: &BridgeCommand) -> Result<(), Rejection> {
        if c.torque_nm
            .iter()
            .chain([&c.delta_rad])
            .any(|v| !v.is_finite())
        {
            return Err(Rejection::NotFinite);
        }
        if c.torque_nm.iter().any(|t| t.abs() > self.cfg.t_max_nm) {
            return Err(Rejection::TorqueOverLimit);
        }
        if c.delta_rad.abs() > self.cfg.delta_max_rad {
            return Err(Rejection::SteeringOverLimit);
        }
        if self.last_seq.is_some_and(|s| c.seq <= s) {
            return Err(Rejection::SeqNotIncreasing);
        }
        Ok(())
    }

    /// One tick with every wheel available: `cmd` is this tick's command, if one arrived.
    pub fn tick(&mut self, cmd: Option<&BridgeCommand>) -> BridgeOutput {
        self.tick_on(cmd, [true; 4])
    }

    /// One tick: `cmd` is this tick's command, if one arrived; a wheel not `available`
    /// (faulted or silent inverter, see [`crate::feedback`]) gets zero torque at once.
    pub fn tick_on(&mut self, cmd: Option<&BridgeCommand>, available: [bool; 4]) -> BridgeOutput {
        let mut rejected = None;
        match cmd.map(|c| (c, self.validate(c))) {
            Some((c, Ok(()))) => {
                self.counters.accepted += 1;
                self.last_seq = Some(c.seq);
                self.target_torque = c.torque_nm;
                self.target_delta = c.delta_rad;
                self.since_valid = 0;
                self.safe = false;
            }
            Some((_, Err(r))) => {
                rejected = Some(r);
                let n = match r {
                    Rejection::NotFinite => &mut self.counters.not_finite,
                    Rejection::TorqueOverLimit => &mut self.counters.torque_over_limit,
                    Rejection::SteeringOverLimit => &mut self.counters.steering_over_limit,
                    Rejection::SeqNotIncreasing => &mut self.counters.seq_not_increasing,
                };
                *n += 1;
                self.since_valid = self.since_valid.saturating_add(1);
            }
            None => {
                self.counters.missing += 1;
                self.since_valid = self.since_valid.saturating_add(1);
            }
        }
        if self.since_valid > self.cfg.stale_ticks && !self.safe {
            self.safe = true;
            self.counters.safe_state_entries += 1;
        }
        if self.safe {
            self.target_torque = [0.0; 4];
            self.target_delta = self.delta; // hold
        }
        for (t, ok) in self.target_torque.iter_mut().zip(available) {
            if !ok {
                *t = 0.0;
            }
        }
        let dt = self.cfg.period_s;
        let dt_max = self.cfg.torque_rate_max_nmps * dt;
        for i in 0..4 {
            let (now, want) = (self.torque[i], self.target_torque[i]);
            // growth of |T| (or a sign change) is limited; a drop toward zero is not
            self.torque[i] = if want.abs() <= now.abs() && want * now >= 0.0 {
                want
            } else {
                let base = if want * now < 0.0 { 0.0 } else { now };
                base + (want - base).clamp(-dt_max, dt_max)
            };
            self.torque[i] = self.torque[i].clamp(-self.cfg.t_max_nm, self.cfg.t_max_nm);
        }
        let step = self.cfg.delta_rate_max_radps * dt;
        self.delta = (self.delta + (self.target_delta - self.delta).clamp(-step, step))
            .clamp(-self.cfg.delta_max_rad, self.cfg.delta_max_rad);
        BridgeOutput {
            torque_nm: self.torque,
            delta_rad: self.delta,
            safe_state: self.safe,
            rejected,
        }
    }
}
