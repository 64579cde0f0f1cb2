//! Who may publish a topic. iceoryx2's files are owner-only, so only the stack's own user can
//! reach a topic at all; among that user's processes a consumer accepts samples only from the
//! publisher it expects, the topic's producer node as it was started:
//!
//! - by `ddev run`'s supervisor: the publisher's process is a child of the supervisor (its
//!   parent PID, read from the kernel's `/proc/<pid>/stat`, is the supervisor's), it was
//!   started as `ddev node <producer>`, and it existed before the iceoryx2 node that
//!   registered the publisher (a PID reused after a rogue's exit does not pass). Nothing a
//!   process of the same user writes enters the check: no process can make itself another
//!   process's child, and the supervisor starts nothing but its nodes;
//! - by systemd: the process runs `ddev-<node>` and, when the consumer itself runs in a unit,
//!   in the cgroup of `ddev-<node>.service`, which no process of the user can join on its own.
//!
//! Every other sample is counted as `foreign_publisher` and dropped. A publisher is checked
//! once, when its first sample arrives (a new publisher id: start-up, a producer's restart);
//! the steady state compares one id and allocates nothing.
//!
//! What this cannot stop: a process of the stack's user that maps the topics' shared-memory
//! segments itself (they are the user's files) can write into them directly, and one that may
//! ptrace a node can do what the node can. Keep the stack's user to the stack alone.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

/// How a consumer decides that a publisher is the topic's producer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PublisherCheck {
    /// No check beyond iceoryx2's owner-only files (test rigs where a test plays a producer).
    Any,
    /// `ddev run`: a child of the supervisor, started as `ddev node <producer>`.
    Supervisor,
    /// systemd: the producer's executable is `ddev-<node>` and, when this process runs in a
    /// unit, the producer runs in `ddev-<node>.service`.
    Systemd,
}

/// The check in force in this process (set once, from the run spec, by [`set_policy`]).
#[derive(Debug, Clone, Copy)]
pub struct Policy {
    pub check: PublisherCheck,
    /// `Supervisor`: the PID of the supervisor (a node's parent; the supervisor's own
    /// process for its recorder).
    pub supervisor: i32,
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
        supervisor: 0,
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

/// The producer name of the supervisor's own process (its recorder's derived topics).
const IN_SUPERVISOR: &str = "recorder";

/// A publisher as iceoryx2 registered it: the PID of the process that made its node, and
/// when (CLOCK_MONOTONIC ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Registered {
    pub pid: i32,
    pub node_created_ns: u64,
}

/// Whether the publisher `who` is `producer` as the policy knows it.
pub fn is_producer(policy: &Policy, producer: &str, who: Registered) -> bool {
    match policy.check {
        PublisherCheck::Any => true,
        PublisherCheck::Supervisor if producer == IN_SUPERVISOR => {
            who.pid == policy.supervisor && policy.supervisor > 0
        }
        PublisherCheck::Supervisor => {
            policy.supervisor > 0 && started_by(policy.supervisor, producer, who)
        }
        PublisherCheck::Systemd => {
            let exe_ok = std::fs::read_link(format!("/proc/{}/exe", who.pid))
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .is_some_and(|n| n == format!("ddev-{producer}"));
            let unit = format!("ddev-{producer}.service");
            let cgroup_ok = match own_unit() {
                None => true, // not under systemd (a test runs the ExecStart= lines)
                Some(_) => unit_of(who.pid).is_some_and(|u| u == unit),
            };
            exe_ok && cgroup_ok
        }
    }
}

/// Whether `who` is a child of `supervisor` started as `… node <producer> …` that was alive
/// before the iceoryx2 node registering the publisher was made.
fn started_by(supervisor: i32, producer: &str, who: Registered) -> bool {
    let Some(stat) = ProcStat::of(who.pid) else {
        return false;
    };
    if stat.ppid != supervisor || matches!(stat.state, 'Z' | 'X') {
        return false;
    }
    let argv = read_bounded(&format!("/proc/{}/cmdline", who.pid), 4096).unwrap_or_default();
    let mut args = argv.split(|b| *b == 0).skip(1);
    if args.next() != Some(b"node".as_slice()) || args.next() != Some(producer.as_bytes()) {
        return false;
    }
    // a PID reused after the publisher's process exited: the process now holding it started
    // after the node was made (one clock tick of slack: the start time's resolution)
    stat.start_monotonic_ns()
        .is_some_and(|start| start <= who.node_created_ns.saturating_add(tick_ns()))
}

/// The fields of `/proc/<pid>/stat` the check uses.
struct ProcStat {
    /// R, S, D, … ; Z: exited, not yet reaped.
    state: char,
    ppid: i32,
    /// Clock ticks after boot (CLOCK_BOOTTIME) at which the process started.
    start_ticks: u64,
}

impl ProcStat {
    fn of(pid: i32) -> Option<Self> {
        let raw = read_bounded(&format!("/proc/{pid}/stat"), 4096)?;
        let text = String::from_utf8_lossy(&raw);
        // the command name (field 2) is in parentheses and may hold spaces or ')'
        let rest = &text[text.rfind(')')? + 1..];
        let fields: Vec<&str> = rest.split_whitespace().collect();
        // rest starts at field 3 (state): ppid is field 4, starttime field 22
        Some(Self {
            state: fields.first()?.chars().next()?,
            ppid: fields.get(1)?.parse().ok()?,
            start_ticks: fields.get(19)?.parse().ok()?,
        })
    }

    /// The start on CLOCK_MONOTONIC: boot time minus the time the machine was suspended.
    fn start_monotonic_ns(&self) -> Option<u64> {
        let boot_ns = self.start_ticks.checked_mul(tick_ns())?;
        let suspended = crate::clock::boottime_ns().saturating_sub(crate::clock::monotonic_ns());
        Some(boot_ns.saturating_sub(suspended))
    }
}

/// When process `pid` started: clock ticks after boot (None: no such process, or one that
/// has exited and is not yet reaped).
pub(crate) fn start_ticks(pid: i32) -> Option<u64> {
    ProcStat::of(pid)
        .filter(|s| !matches!(s.state, 'Z' | 'X'))
        .map(|s| s.start_ticks)
}

/// A small file as text, at most `limit` bytes (None: unreadable or not UTF-8).
pub(crate) fn read_bounded_text(path: &str, limit: u64) -> Option<String> {
    String::from_utf8(read_bounded(path, limit)?).ok()
}

/// One clock tick of `/proc/<pid>/stat`, ns.
fn tick_ns() -> u64 {
    // SAFETY: sysconf(3) has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    1_000_000_000 / u64::try_from(hz).unwrap_or(100).max(1)
}

/// At most `limit` bytes of a file (a /proc file is small; a bound all the same).
fn read_bounded(path: &str, limit: u64) -> Option<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::new();
    std::fs::File::open(path)
        .ok()?
        .take(limit)
        .read_to_end(&mut out)
        .ok()?;
    Some(out)
}

/// A process for an error message: `pid N (its command line)`, or `pid N (gone)`.
pub fn describe_process(pid: i32) -> String {
    match read_bounded(&format!("/proc/{pid}/cmdline"), 512) {
        Some(raw) if !raw.is_empty() => {
            let argv: Vec<String> = raw
                .split(|b| *b == 0)
                .filter(|a| !a.is_empty())
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            format!("pid {pid} (`{}`)", argv.join(" "))
        }
        _ => format!("pid {pid} (gone)"),
    }
}

/// The systemd unit a process runs in (the last part of its cgroup path, if a `.service`).
fn unit_of(pid: impl std::fmt::Display) -> Option<String> {
    let raw = read_bounded(&format!("/proc/{pid}/cgroup"), 4096)?;
    let text = String::from_utf8(raw).ok()?;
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
    use std::process::Command;

    fn now(pid: u32) -> Registered {
        Registered {
            pid: pid as i32,
            node_created_ns: crate::clock::monotonic_ns(),
        }
    }

    /// A child this process starts as `… node dyc` is the dyc; the same child is not the
    /// ampc, a process of another parent is nobody's, and a node made before the process
    /// holding its PID started (a reused PID) is refused.
    #[test]
    fn a_supervisors_child_started_as_the_node_is_its_producer() {
        let me = std::process::id() as i32;
        // argv yes, node, dyc: the shape of what the supervisor starts (`yes` blocks once
        // the unread pipe is full)
        let mut child = Command::new("yes")
            .args(["node", "dyc"])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let pid = child.id();
        let p = Policy {
            check: PublisherCheck::Supervisor,
            supervisor: me,
        };
        let start = std::time::Instant::now();
        // exec has happened once the cmdline shows the new argv
        while !std::fs::read(format!("/proc/{pid}/cmdline"))
            .unwrap()
            .starts_with(b"yes\0")
        {
            assert!(start.elapsed().as_secs() < 5, "never exec'd");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let who = now(pid);
        assert!(is_producer(&p, "dyc", who), "the child started as node dyc");
        assert!(!is_producer(&p, "ampc", who), "started as another node");
        let other = Policy {
            check: PublisherCheck::Supervisor,
            supervisor: me + 1,
        };
        assert!(!is_producer(&other, "dyc", who), "another supervisor's");
        let stale = Registered {
            pid: who.pid,
            node_created_ns: 1,
        };
        assert!(
            !is_producer(&p, "dyc", stale),
            "a node older than the process"
        );
        assert!(
            !is_producer(&p, "dyc", now(me as u32)),
            "the supervisor itself is no node"
        );
        assert!(
            is_producer(&p, "recorder", now(me as u32)),
            "but its recorder"
        );
        assert!(!is_producer(&p, "recorder", who));
        child.kill().ok();
        child.wait().ok();
        let any = Policy {
            check: PublisherCheck::Any,
            supervisor: 0,
        };
        assert!(is_producer(&any, "ampc", now(1)));
    }

    #[test]
    fn under_systemd_the_producer_runs_its_own_binary() {
        let p = Policy {
            check: PublisherCheck::Systemd,
            supervisor: 0,
        };
        // this test process is not ddev-dyc
        assert!(!is_producer(&p, "dyc", now(std::process::id())));
        assert!(
            !is_producer(&p, "dyc", now(i32::MAX as u32)),
            "no such process"
        );
    }
}
