//! Input admission: a trigger sample's seq must increase (gaps counted) and it must pass
//! `validate()`; side inputs are taken by tick, waiting at most the input deadline, or
//! without waiting. Every rejection is counted and traced in one place ([`Monitor::reject`]).

use ddev_types::Message;

use super::Monitor;
use crate::{RuntimeError, Sub};

impl Monitor {
    /// Count and trace one rejected sample.
    fn reject(&mut self, topic: &str, seq: u64, why: &dyn std::fmt::Display) {
        self.counters.invalid_inputs += 1;
        tracing::warn!(node = self.name, topic, seq, error = %why, "invalid input: rejected");
    }

    /// `v` if it passes `validate()`, else counted and traced.
    fn checked<T: Message>(&mut self, topic: &str, v: T) -> Option<T> {
        match v.check() {
            Ok(()) => Some(v),
            Err(e) => {
                self.reject(topic, v.header().seq, &e);
                None
            }
        }
    }

    /// Check a trigger sample: seq strictly increasing (gaps counted) and `validate()`.
    pub(super) fn admit<T: Message>(&mut self, topic: &str, v: T) -> Option<T> {
        let seq = v.header().seq;
        if self.last_seq.is_some_and(|l| seq <= l) {
            self.reject(topic, seq, &"seq not increasing");
            return None;
        }
        let v = self.checked(topic, v)?;
        if let Some(l) = self.last_seq {
            self.counters.seq_gaps += seq - l - 1;
        }
        self.last_seq = Some(seq);
        Some(v)
    }

    /// A side input of tick `k` (e.g. the state beside the steering command): it was
    /// published before the trigger, so it is there; waits at most the input deadline.
    pub fn side<T: Message>(&mut self, sub: &Sub<T>, k: u64) -> Result<Option<T>, RuntimeError> {
        match sub.take_seq(k, self.deadline)? {
            Some(v) => Ok(self.checked(sub.topic(), v)),
            None if self.lockstep => Err(RuntimeError::Topic {
                topic: sub.topic(),
                reason: format!("no sample of tick {k} within {:?}", self.deadline),
            }),
            None => {
                self.deadline_miss(&format!("input {}", sub.topic()), k, None, "missing");
                Ok(None)
            }
        }
    }

    /// An optional side input of tick `k` (a sensor that may not have sent this tick): it was
    /// published before the trigger if at all, so this does not wait; `None` when it is not
    /// there (not a deadline miss: the consumer tracks the sensor's silence). Invalid samples
    /// are rejected and counted.
    pub fn side_optional<T: Message>(
        &mut self,
        sub: &Sub<T>,
        k: u64,
    ) -> Result<Option<T>, RuntimeError> {
        Ok(sub
            .take_seq(k, std::time::Duration::ZERO)?
            .and_then(|v| self.checked(sub.topic(), v)))
    }

    /// A latest-value side input published after tick `k` of its producer (e.g. the bridge's
    /// actuator status of tick k − 1 beside demand k): lockstep takes exactly tick `k`'s, as
    /// [`Monitor::side`]; realtime takes the newest there, without waiting, and `None` (keep
    /// the last) when nothing new came. Invalid samples are rejected and counted.
    pub fn side_latest<T: Message>(
        &mut self,
        sub: &Sub<T>,
        k: u64,
    ) -> Result<Option<T>, RuntimeError> {
        if self.lockstep {
            return self.side(sub, k);
        }
        sub.consume_events()?;
        Ok(sub.latest()?.and_then(|v| self.checked(sub.topic(), v)))
    }
}
