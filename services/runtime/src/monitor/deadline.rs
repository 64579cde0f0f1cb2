//! Deadlines: a miss is a WARN trace event, a Health counter (shared with the systemd
//! watchdog thread) and one line in the run's deadline-miss log (JSON lines, O_APPEND: the
//! lines of several processes stay whole); a stage's own work is checked against its budget.

use std::io::Write;
use std::sync::atomic::Ordering;

use super::Monitor;
use crate::clock::monotonic_ns;

/// One line of the deadline-miss log (`deadline_misses.jsonl`); also a recording's
/// `ddev/deadline_misses` message.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct DeadlineMiss {
    pub node: String,
    pub tick: u64,
    /// What was late: `state`, `hop <node>`, …
    pub what: String,
    pub budget_us: f64,
    /// How long it took; `null` when it never came (a tick's CAN frames missing by the next
    /// tick).
    pub actual_us: Option<f64>,
    pub cause: String,
    /// CLOCK_MONOTONIC when it was noticed, ns.
    pub t_ns: u64,
}

/// The bounds of a read of the deadline-miss log: a line is a couple of hundred bytes; the
/// first 64 MiB hold some 300 000 misses, more than any run worth reading has.
pub const LOG_LIMITS: ddev_config::bounded::LineLimits = ddev_config::bounded::LineLimits {
    max_line: 4096,
    max_total: 64 << 20,
};

/// What a read of the deadline-miss log found besides its misses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogRead {
    pub misses: u64,
    /// Lines that are not a deadline miss (garbage, a foreign format), skipped.
    pub unparsed: u64,
    pub lines: ddev_config::bounded::LineReport,
}

impl LogRead {
    /// What was skipped, for a message that names the file (`None`: nothing).
    pub fn skipped(&self) -> Option<String> {
        let mut parts: Vec<String> = self.lines.skipped(LOG_LIMITS).into_iter().collect();
        if self.unparsed > 0 {
            parts.insert(
                0,
                format!("{} line(s) not a deadline miss skipped", self.unparsed),
            );
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }
}

/// Each miss of the deadline-miss log at `path`, read line by line within [`LOG_LIMITS`]
/// (a huge, endless or garbage file costs one line's memory; a device or FIFO is refused).
pub fn read_log(
    path: &std::path::Path,
    mut each: impl FnMut(DeadlineMiss),
) -> Result<LogRead, ddev_config::bounded::ReadError> {
    let mut read = LogRead::default();
    read.lines = ddev_config::bounded::for_each_line(path, LOG_LIMITS, |_, line| {
        if line.trim().is_empty() {
            return;
        }
        match serde_json::from_str::<DeadlineMiss>(line) {
            Ok(m) => {
                read.misses += 1;
                each(m);
            }
            Err(_) => read.unparsed += 1,
        }
    })?;
    Ok(read)
}

impl Monitor {
    /// Count and report a deadline miss: WARN, Health counter, a line in the run's log.
    /// `budget_actual_us`: the budget and what it took (`None`: never came); without it, this
    /// stage's input deadline and the time since its last input.
    pub fn deadline_miss(
        &mut self,
        what: &str,
        tick: u64,
        budget_actual_us: Option<(f64, Option<f64>)>,
        cause: &str,
    ) {
        self.counters.deadline_misses += 1;
        self.heartbeat
            .deadline_misses
            .store(self.counters.deadline_misses, Ordering::Relaxed);
        let (budget, actual) = budget_actual_us.unwrap_or((
            self.deadline.as_secs_f64() * 1e6,
            Some((monotonic_ns().saturating_sub(self.last_input_ns)) as f64 * 1e-3),
        ));
        tracing::warn!(
            node = self.name,
            what,
            tick,
            budget_us = budget,
            actual_us = actual.unwrap_or(f64::NAN),
            cause,
            "deadline miss"
        );
        let miss = DeadlineMiss {
            node: self.name.to_string(),
            tick,
            what: what.to_string(),
            budget_us: budget,
            actual_us: actual,
            cause: cause.to_string(),
            t_ns: monotonic_ns(),
        };
        if let (Some(f), Ok(mut line)) = (&mut self.log, serde_json::to_string(&miss)) {
            // one write per line: O_APPEND keeps the lines of several processes whole
            line.push('\n');
            let _ = f.write_all(line.as_bytes());
        }
    }

    /// This stage's own work of tick `seq` against its budget (realtime): the late hop names
    /// itself.
    pub(super) fn check_budget(&mut self, seq: u64, start_ns: u64, end_ns: u64) {
        let actual_us = (end_ns - start_ns) as f64 * 1e-3;
        if let Some(budget) = self
            .work_budget_us
            .filter(|b| actual_us > *b && !self.lockstep)
        {
            let what = format!("hop {}", self.name);
            self.deadline_miss(&what, seq, Some((budget, Some(actual_us))), "over budget");
        }
    }
}
