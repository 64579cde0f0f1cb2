//! Starting one node process: `ddev node <name> --spec run.toml`, its stderr appended to
//! `<name>.log`, stopped with its parent, and ready once it prints `READY` (or failed with the
//! last line of its log). Being the supervisor's child started as `node <name>` is what makes
//! it the producer of its topics to the other nodes (`ddev_runtime::identity`).

use ddev_types::NodeId;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::{START_TIMEOUT, Supervisor, last_line};

impl Supervisor {
    /// Start incarnation `incarnation` of node `name` and wait for its `READY`.
    pub(super) fn spawn(
        &self,
        name: NodeId,
        incarnation: u32,
    ) -> anyhow::Result<(Child, Receiver<String>)> {
        let log = self.logs.join(format!("{name}.log"));
        let stderr =
            ddev_vehicle::config::output::create(&log, ddev_vehicle::config::output::Open::Append)
                .with_context(|| format!("{}: cannot open", log.display()))?;
        // the binary this process runs, even if its file was replaced since (argv[0] as it was)
        let mut cmd = Command::new("/proc/self/exe");
        std::os::unix::process::CommandExt::arg0(&mut cmd, &self.exe);
        cmd.args(["node", name.name(), "--spec"])
            .arg(&self.spec_path)
            .env("DDEV_INCARNATION", incarnation.to_string())
            .stdout(Stdio::piped())
            .stderr(stderr);
        stop_with_parent(&mut cmd);
        let mut child = cmd
            .spawn()
            .with_context(|| format!("cannot start node {name}"))?;
        let stdout = child.stdout.take().context("child stdout")?;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let start = Instant::now();
        loop {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(line) if line.starts_with("READY") => return Ok((child, rx)),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout)
                    if ddev_runtime::signals::termination_requested() =>
                {
                    // SAFETY: kill(2) on the child we just spawned and have not reaped.
                    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
                    let _ = child.wait();
                    anyhow::bail!("interrupted by a signal while node {name} was starting");
                }
                Err(RecvTimeoutError::Timeout) if start.elapsed() < START_TIMEOUT => {
                    if let Some(status) = child.try_wait()? {
                        anyhow::bail!(
                            "node {name} did not start ({status}): {}",
                            last_line(&log).map_or_else(
                                || format!("see {}", log.display()),
                                |l| (self.explain)(&l)
                            )
                        );
                    }
                }
                Err(_) => {
                    let _ = child.kill();
                    let status = child.wait()?;
                    anyhow::bail!(
                        "node {name} did not start ({status}): {}",
                        last_line(&log).map_or_else(
                            || format!("see {}", log.display()),
                            |l| (self.explain)(&l)
                        )
                    );
                }
            }
        }
    }
}

/// The node gets SIGTERM when the supervisor dies, however it dies (`kill -9` included):
/// no node runs on unsupervised. (PR_SET_PDEATHSIG follows the spawning thread: the
/// supervisor spawns from its main thread only.)
fn stop_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid(2) has no preconditions.
    let parent = unsafe { libc::getpid() };
    // SAFETY: between fork and exec only async-signal-safe calls: prctl(2) and getppid(2),
    // and an io::Error made from a raw errno (no allocation).
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the supervisor died between fork and prctl: do not start at all
            if libc::getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}
