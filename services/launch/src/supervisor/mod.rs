//! `ddev run`'s supervisor: starts each node as its own OS process (`ddev node <name>`, the
//! same code as the `ddev-<name>` binaries), waits for its `READY`, restarts a crashed node
//! per the topology's policy (as systemd would with `Restart=on-failure`), collects each
//! node's `DONE {json}` report, and stops everything: SIGTERM, then SIGKILL after a timeout.

use ddev_types::NodeId;
use std::path::{Path, PathBuf};
use std::process::{Child, ExitStatus};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_runtime::monitor::NodeReport;
use ddev_stack::spec::{Restart, Supervision};

mod spawn;

/// One supervised node process.
struct Proc {
    name: NodeId,
    child: Child,
    lines: Receiver<String>,
    restarts: u32,
    report: Option<NodeReport>,
    exit: Option<ExitStatus>,
    /// A restart waiting for its time (after the restart delay, or the backoff of a failed try).
    restart: Option<PendingRestart>,
}

/// A failed node's restart, not yet done.
#[derive(Debug, Clone, Copy)]
struct PendingRestart {
    at: Instant,
    failed_at: Instant,
    status: ExitStatus,
    /// Failed tries so far.
    tries: u32,
}

/// The longest wait between two tries of a failed restart.
const MAX_BACKOFF_MS: u64 = 2000;

/// The running nodes of one run.
pub struct Supervisor {
    exe: PathBuf,
    spec_path: PathBuf,
    logs: PathBuf,
    policy: Supervision,
    realtime: bool,
    procs: Vec<Proc>,
    /// What happened, for the summary (restarts, kills).
    pub events: Vec<String>,
    /// Called with a node's name before it is restarted (the plant's checkpoint is written
    /// there); a plant is restarted only when this is set.
    before_restart: Option<BeforeRestart>,
    /// A node's error line with the paths of sealed files put back as the files they were.
    explain: Box<dyn Fn(&str) -> String>,
}

/// What runs before a node's restart (given its name).
type BeforeRestart = Box<dyn FnMut(NodeId)>;

/// The last line a node wrote to its log (its error, when it failed), from the log's last
/// 64 KiB.
fn last_line(log: &Path) -> Option<String> {
    String::from_utf8_lossy(&log_tail(log)?)
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(|l| l.trim().to_string())
}

/// The last 64 KiB of a node's log (a regular file; a FIFO or device is not read).
fn log_tail(log: &Path) -> Option<Vec<u8>> {
    use std::io::{Read, Seek, SeekFrom};
    const TAIL: u64 = 64 * 1024;
    let mut f = ddev_vehicle::config::bounded::open(log).ok()?;
    let len = f.metadata().map_or(0, |m| m.len());
    f.seek(SeekFrom::Start(len.saturating_sub(TAIL))).ok()?;
    let mut bytes = Vec::new();
    f.take(TAIL).read_to_end(&mut bytes).ok()?;
    Some(bytes)
}

/// How long a node may take to report its ports.
const START_TIMEOUT: Duration = Duration::from_secs(20);

impl Supervisor {
    pub fn new(
        spec_path: &Path,
        logs: &Path,
        policy: Supervision,
        realtime: bool,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            exe: std::env::current_exe()?,
            spec_path: spec_path.to_path_buf(),
            logs: logs.to_path_buf(),
            policy,
            realtime,
            procs: Vec::new(),
            events: Vec::new(),
            before_restart: None,
            explain: Box::new(str::to_string),
        })
    }

    /// Put `f` to a node's error line before it is shown (it names sealed files as the
    /// files they were read from).
    pub fn explain_with(&mut self, f: impl Fn(&str) -> String + 'static) {
        self.explain = Box::new(f);
    }

    /// Run `f(name)` before each restart; with it, a failed plant is restarted too.
    pub fn before_restart(&mut self, f: impl FnMut(NodeId) + 'static) {
        self.before_restart = Some(Box::new(f));
    }

    /// Start `name` and wait until its ports are up.
    pub fn start(&mut self, name: NodeId) -> anyhow::Result<()> {
        anyhow::ensure!(
            !ddev_runtime::signals::termination_requested(),
            "interrupted by a signal before node {name} was started"
        );
        let (child, lines) = self.spawn(name, 0)?;
        self.procs.push(Proc {
            name,
            child,
            lines,
            restarts: 0,
            report: None,
            exit: None,
            restart: None,
        });
        Ok(())
    }

    /// One supervision pass: collect reports, notice exits, restart per policy. A restart
    /// waits `restart_delay_ms` without blocking the pass; a restart that fails (the node does
    /// not come up) is reported and retried with a doubling delay, each try counted against
    /// `max_restarts`. Errors when a node failed and may not (or may no longer) be restarted.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        for i in 0..self.procs.len() {
            let p = &mut self.procs[i];
            while let Ok(line) = p.lines.try_recv() {
                if let Some(json) = line.strip_prefix("DONE ") {
                    p.report = serde_json::from_str(json).ok();
                }
            }
            if p.exit.is_some() {
                continue;
            }
            if let Some(r) = p.restart {
                if Instant::now() >= r.at {
                    self.restart(i)?;
                }
                continue;
            }
            let Some(status) = p.child.try_wait()? else {
                continue;
            };
            if status.success() {
                p.exit = Some(status);
                continue;
            }
            let may_restart = self.realtime
                && self.policy.restart == Restart::OnFailure
                && p.restarts < self.policy.max_restarts
                && (p.name != NodeId::Plant || self.before_restart.is_some());
            if !may_restart {
                p.exit = Some(status);
                let log = self.logs.join(format!("{}.log", p.name));
                anyhow::bail!(
                    "node {} failed ({status}){}{}; see {}",
                    p.name,
                    own_reason(&log),
                    if self.realtime {
                        ""
                    } else {
                        " — lockstep cannot continue without it"
                    },
                    log.display()
                );
            }
            let now = Instant::now();
            p.restart = Some(PendingRestart {
                at: now + Duration::from_millis(self.policy.restart_delay_ms),
                failed_at: now,
                status,
                tries: 0,
            });
        }
        Ok(())
    }

    /// Try the pending restart of node `i`.
    fn restart(&mut self, i: usize) -> anyhow::Result<()> {
        let p = &mut self.procs[i];
        let Some(r) = p.restart else { return Ok(()) };
        let (name, n) = (p.name, p.restarts + 1);
        if n > self.policy.max_restarts {
            p.exit = Some(r.status);
            let log = self.logs.join(format!("{name}.log"));
            anyhow::bail!(
                "node {name} failed ({}){} and {} restart(s) did not bring it back; see {}",
                r.status,
                own_reason(&log),
                r.tries,
                log.display()
            );
        }
        if let Some(f) = &mut self.before_restart {
            f(name);
        }
        let spawned = self.spawn(name, n);
        let p = &mut self.procs[i];
        p.restarts = n;
        match spawned {
            Ok((child, lines)) => {
                p.child = child;
                p.lines = lines;
                p.restart = None;
                self.events.push(format!(
                    "restarted {name} after it failed ({}); up again after {:.0} ms",
                    r.status,
                    r.failed_at.elapsed().as_secs_f64() * 1e3
                ));
            }
            Err(e) => {
                let backoff = Duration::from_millis(
                    self.policy
                        .restart_delay_ms
                        .max(10)
                        .saturating_mul(1 << (r.tries + 1).min(8))
                        .min(MAX_BACKOFF_MS),
                );
                p.restart = Some(PendingRestart {
                    at: Instant::now() + backoff,
                    tries: r.tries + 1,
                    ..r
                });
                self.events.push(format!(
                    "restart {n} of {name} failed: {e:#}; retrying in {} ms",
                    backoff.as_millis()
                ));
                ddev_runtime::errln!("ddev run: restart {n} of {name} failed: {e:#}");
            }
        }
        Ok(())
    }

    /// Send `signal` (SIGKILL, SIGSTOP, SIGCONT, …) to the running process of `name`.
    pub fn signal(&mut self, name: NodeId, signal: libc::c_int, what: &str) -> anyhow::Result<()> {
        let p = self
            .procs
            .iter()
            .find(|p| p.name == name && p.exit.is_none())
            .with_context(|| format!("--fault: node {name} is not running"))?;
        let pid = libc::pid_t::try_from(p.child.id())?;
        // SAFETY: kill(2) on a child we spawned and have not reaped.
        if unsafe { libc::kill(pid, signal) } != 0 {
            anyhow::bail!(
                "--fault: {what} {name}: {}",
                std::io::Error::last_os_error()
            );
        }
        self.events
            .push(format!("fault: {what} {name} (pid {pid})"));
        Ok(())
    }

    pub fn finished(&self, name: NodeId) -> bool {
        self.procs
            .iter()
            .any(|p| p.name == name && p.exit.is_some())
    }

    /// Wait up to `grace` for every node to finish on its own, then SIGTERM the rest, then
    /// SIGKILL after the topology's stop timeout.
    pub fn stop(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline && self.procs.iter().any(|p| p.exit.is_none()) {
            if self.poll().is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // a node waiting for its restart has exited (and was reaped): nothing to signal
        for p in &mut self.procs {
            if let Some(r) = p.restart.take() {
                p.exit = Some(r.status);
            }
        }
        for p in self.procs.iter().filter(|p| p.exit.is_none()) {
            // a stopped node (SIGSTOP, a debugger let go) is continued so that it can act
            // on the SIGTERM and stop cleanly
            // SAFETY: kill(2) on a child we spawned and have not reaped.
            unsafe {
                libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM);
                libc::kill(p.child.id() as libc::pid_t, libc::SIGCONT);
            }
        }
        let timeout = Duration::from_millis(self.policy.stop_timeout_ms);
        let deadline = Instant::now() + timeout;
        let mut killed = Vec::new();
        for p in &mut self.procs {
            while p.exit.is_none() {
                match p.child.try_wait() {
                    Ok(Some(s)) => p.exit = Some(s),
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(5))
                    }
                    _ => {
                        let _ = p.child.kill();
                        killed.push(format!("{} did not stop on SIGTERM: killed", p.name));
                        match p.child.wait() {
                            Ok(s) => p.exit = Some(s),
                            Err(_) => break,
                        }
                    }
                }
            }
            while let Ok(line) = p.lines.recv_timeout(Duration::from_millis(200)) {
                if let Some(json) = line.strip_prefix("DONE ") {
                    p.report = serde_json::from_str(json).ok();
                }
            }
        }
        self.events.extend(killed);
    }

    /// Each node's final report (None if it never printed one) and restart count.
    pub fn reports(&self) -> Vec<(NodeId, Option<NodeReport>, u32)> {
        self.procs
            .iter()
            .map(|p| (p.name, p.report.clone(), p.restarts))
            .collect()
    }

    /// Nodes that did not end with exit code 0.
    pub fn failed(&self) -> Vec<String> {
        self.procs
            .iter()
            .filter(|p| !p.exit.is_some_and(|s| s.success()))
            .map(|p| match &p.exit {
                Some(s) => format!("{} ({s})", p.name),
                None => format!("{} (not reaped)", p.name),
            })
            .collect()
    }
}

impl Drop for Supervisor {
    /// Every exit path stops the nodes as a stop does: SIGTERM (they release their iceoryx2
    /// resources), SIGKILL after the stop timeout.
    fn drop(&mut self) {
        if self.procs.iter().any(|p| p.exit.is_none()) {
            self.stop(Duration::ZERO);
        }
    }
}

/// The last `error:` line of a node's log — its own reason for exiting — as ": reason", read
/// from the file's last 64 KiB (empty when there is none).
fn own_reason(log: &std::path::Path) -> String {
    let Some(bytes) = log_tail(log) else {
        return String::new();
    };
    String::from_utf8_lossy(&bytes)
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("error: "))
        .map_or(String::new(), |e| format!(": {e}"))
}
