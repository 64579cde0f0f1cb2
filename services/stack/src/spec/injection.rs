//! Node faults injected on purpose (tests, demonstrations): a crash at a tick, a delay of
//! every N-th tick's work.

use ddev_types::NodeId;
use serde::{Deserialize, Serialize};

/// A fault to inject on purpose (tests, demonstrations): `<node>@<tick>`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Crash {
    pub node: NodeId,
    pub tick: u64,
}

impl std::str::FromStr for Crash {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (node, tick) = s
            .split_once('@')
            .ok_or_else(|| format!("{s:?}: expected <node>@<tick>, e.g. ampc@100"))?;
        let node = node
            .parse()
            .map_err(|e: ddev_types::NotANode| e.to_string())?;
        let tick = tick
            .parse()
            .map_err(|_| format!("{tick:?}: not a tick number"))?;
        Ok(Self { node, tick })
    }
}

/// A delay to inject on purpose: `<node>=<ms>[@every N]` — the node's work on every N-th
/// tick (default: every tick) takes `ms` longer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Delay {
    pub node: NodeId,
    pub ms: f64,
    pub every: u64,
}

impl std::str::FromStr for Delay {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let usage = || format!("{s:?}: expected <node>=<ms>[@every N], e.g. ampc=15@every 100");
        let (node, rest) = s.split_once('=').ok_or_else(usage)?;
        let node: NodeId = node
            .parse()
            .map_err(|e: ddev_types::NotANode| e.to_string())?;
        let (ms, every) = match rest.split_once('@') {
            Some((ms, every)) => (ms, every.trim().trim_start_matches("every").trim()),
            None => (rest, "1"),
        };
        let ms: f64 = ms
            .trim()
            .trim_end_matches("ms")
            .parse()
            .map_err(|_| usage())?;
        let every: u64 = every.parse().map_err(|_| usage())?;
        let d = Self { node, ms, every };
        d.check().map_err(|e| format!("{s:?}: {e}"))?;
        Ok(d)
    }
}

impl Delay {
    /// The ranges: (0, 60000] ms, every N ≥ 1.
    pub fn check(&self) -> Result<(), String> {
        if !(self.ms.is_finite() && self.ms > 0.0 && self.ms <= 60_000.0) || self.every == 0 {
            return Err("allowed: delay in (0, 60000] ms, every N ≥ 1".into());
        }
        Ok(())
    }
}
