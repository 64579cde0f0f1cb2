//! Who may publish a topic (DESIGN.md "Security on one computer"). iceoryx2's files are
//! owner-only, so only the stack's own user can reach a topic at all; among that user's
//! processes a consumer accepts samples only from the publisher it expects — the topic's
//! producer node as it was started: by `ddev run`'s supervisor (the PID it wrote to
//! `<run>/pids/<node>`) or by systemd (the process runs `ddev-<node>`, and when the consumer
//! itself runs in a unit, in the cgroup of `ddev-<node>.service`, which no process of the
//! user can join on its own). Every other sample is counted as `foreign_publisher` and dropped.
//!
//! A publisher is checked once, when its first sample arrives (a new publisher id: start-up, a
//! producer's restart); the steady state compares one id and allocates nothing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

/// How a consumer decides that a publisher is the topic's producer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PublisherCheck {
    /// No check beyond iceoryx2's owner-only files (test rigs where a test plays a producer).
    Any,
    /// `ddev run`: the PID the supervisor started for the producer (`pids_dir/<node>`).
    Supervisor,
    /// systemd: the producer's executable is `ddev-<node>` and, when this process runs in a
    /// unit, the producer runs in `ddev-<node>.service`.
    Systemd,
}

/// The check in force in this process (set once, from the run spec, by [`set_policy`]).
#[derive(Debug, Clone)]
pub struct Policy {
    pub check: PublisherCheck,
    pub pids_dir: Option<PathBuf>,
}

static POLICY: OnceLock<Policy> = OnceLock::new();
static FOREIGN: AtomicU64 = AtomicU64::new(0);

/// Set this process's policy (the first call wins: a node reads one spec).
pub fn set_policy(p: Policy) {
    let _ = POLICY.set(p);
}

pub fn policy() -> &'static Policy {
    static ANY: Policy = Policy {
        check: PublisherCheck::Any,
        pids_dir: None,
    };
    POLICY.get().unwrap_or(&ANY)
}

/// Samples this process dropped because a foreign publisher sent them.
pub fn foreign_samples() -> u64 {
    FOREIGN.load(Ordering::Relaxed)
}

pub(crate) fn count_foreign() {
    FOREIGN.fetch_add(1, Ordering::Relaxed);
}

/// The file the supervisor writes the PID of `node` to.
pub fn pid_file(dir: &Path, node: &str) -> PathBuf {
    dir.join(node)
}

/// Whether process `pid` is `producer` as the policy knows it.
pub fn is_producer(policy: &Policy, producer: &str, pid: i32) -> bool {
    match policy.check {
        PublisherCheck::Any => true,
        PublisherCheck::Supervisor => policy.pids_dir.as_ref().is_some_and(|d| {
            std::fs::read_to_string(pid_file(d, producer))
                .ok()
                .and_then(|t| t.trim().parse::<i32>().ok())
                == Some(pid)
        }),
        PublisherCheck::Systemd => {
            let exe_ok = std::fs::read_link(format!("/proc/{pid}/exe"))
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .is_some_and(|n| n == format!("ddev-{producer}"));
            let unit = format!("ddev-{producer}.service");
            let cgroup_ok = match own_unit() {
                None => true, // not under systemd (a test runs the ExecStart= lines)
                Some(_) => unit_of(pid).is_some_and(|u| u == unit),
            };
            exe_ok && cgroup_ok
        }
    }
}

/// The systemd unit a process runs in (the last part of its cgroup path, if a `.service`).
fn unit_of(pid: impl std::fmt::Display) -> Option<String> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/cgroup")).ok()?;
    let path = text.lines().find_map(|l| l.strip_prefix("0::"))?;
    let last = path.rsplit('/').next()?;
    last.ends_with(".service").then(|| last.to_string())
}

fn own_unit() -> Option<String> {
    unit_of("self")
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_supervisors_pid_file_names_the_producer() {
        let dir = std::env::temp_dir().join(format!("ddev-pids-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(pid_file(&dir, "dyc"), "4242\n").unwrap();
        let p = Policy {
            check: PublisherCheck::Supervisor,
            pids_dir: Some(dir.clone()),
        };
        assert!(is_producer(&p, "dyc", 4242));
        assert!(!is_producer(&p, "dyc", 4243), "another process");
        assert!(!is_producer(&p, "ampc", 4242), "no pid file: not trusted");
        let any = Policy {
            check: PublisherCheck::Any,
            pids_dir: None,
        };
        assert!(is_producer(&any, "ampc", 1));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn under_systemd_the_producer_runs_its_own_binary() {
        let p = Policy {
            check: PublisherCheck::Systemd,
            pids_dir: None,
        };
        // this test process is not ddev-dyc
        assert!(!is_producer(&p, "dyc", std::process::id() as i32));
        assert!(!is_producer(&p, "dyc", i32::MAX), "no such process");
    }
}
