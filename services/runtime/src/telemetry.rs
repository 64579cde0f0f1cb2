//! Tracing of every node, level from `DDEV_LOG` (default `warn`: a deadline miss shows, a
//! healthy tick is silent). Under systemd (its journal socket exists and stderr is connected
//! to the journal, `JOURNAL_STREAM`) events go to journald with their fields; otherwise fmt
//! to stderr, or JSON lines with `DDEV_LOG_FORMAT=json`.
//!
//! On stderr a log line never stops or slows the control thread: the thread formats the
//! line and hands it to a bounded queue (tracing-appender's non-blocking writer, lossy: a
//! full queue drops the line and counts it); a writer thread writes it, and a write that
//! fails (a full disk under the file stderr goes to, `/dev/full`) is counted by
//! [`crate::console`], never panics. [`flush`] drains the queue at the end of a run;
//! [`lost`] says what went missing.

use std::sync::Mutex;

use tracing_appender::non_blocking::{ErrorCounter, NonBlockingBuilder, WorkerGuard};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::prelude::*;

use crate::console::{Stream, write_to};

const JOURNAL_SOCKET: &str = "/run/systemd/journal/socket";

/// Log lines the queue holds before it drops (a burst of deadline misses fits many times).
const QUEUE_LINES: usize = 4096;

fn filter() -> EnvFilter {
    EnvFilter::try_from_env("DDEV_LOG").unwrap_or_else(|_| EnvFilter::new("warn"))
}

/// stderr for the writer thread: a failed write is counted, and the line is taken as done.
struct CountingStderr;

impl std::io::Write for CountingStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        write_to(Stream::Stderr, buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The writer thread's guard (dropped by [`flush`]) and its count of dropped lines.
static WRITER: Mutex<Option<(WorkerGuard, ErrorCounter)>> = Mutex::new(None);
static DROPPED_AT_FLUSH: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Install the subscriber once per process (a second call is a no-op).
pub fn init_tracing() {
    let under_systemd = std::env::var_os("JOURNAL_STREAM").is_some()
        && std::path::Path::new(JOURNAL_SOCKET).exists();
    if let Some(journald) = under_systemd
        .then(tracing_journald::layer)
        .and_then(Result::ok)
    {
        let _ = tracing_subscriber::registry()
            .with(filter())
            .with(journald)
            .try_init();
        return;
    }
    let Ok(mut slot) = WRITER.lock() else { return };
    if slot.is_some() {
        return;
    }
    use std::io::IsTerminal;
    let (writer, guard) = NonBlockingBuilder::default()
        .lossy(true)
        .buffered_lines_limit(QUEUE_LINES)
        .thread_name("ddev-log-stderr")
        .finish(CountingStderr);
    let counter = writer.error_counter();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter())
        .with_ansi(std::io::stderr().is_terminal())
        .log_internal_errors(false)
        .with_writer(writer);
    let installed = if std::env::var("DDEV_LOG_FORMAT").is_ok_and(|f| f == "json") {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
    if installed.is_ok() {
        *slot = Some((guard, counter));
    }
}

/// Write out what the queue holds and stop its thread (the end of a node's run; later
/// events are not written).
pub fn flush() {
    let taken = WRITER.lock().ok().and_then(|mut w| w.take());
    if let Some((guard, counter)) = taken {
        DROPPED_AT_FLUSH.store(
            counter.dropped_lines() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        drop(guard);
    }
}

/// Log lines this process could not write: dropped by the full queue, or failed on stderr
/// or stdout (with the first error); `None` when every line was written.
pub fn lost() -> Option<String> {
    let dropped = match WRITER
        .lock()
        .ok()
        .and_then(|w| w.as_ref().map(|(_, c)| c.dropped_lines()))
    {
        Some(n) => n as u64,
        None => DROPPED_AT_FLUSH.load(std::sync::atomic::Ordering::Relaxed),
    };
    let console = crate::console::lost();
    let mut parts = Vec::new();
    if console.stderr > 0 {
        parts.push(format!("{} line(s) not written to stderr", console.stderr));
    }
    if console.stdout > 0 {
        parts.push(format!("{} line(s) not written to stdout", console.stdout));
    }
    if dropped > 0 {
        parts.push(format!(
            "{dropped} line(s) dropped (the log queue was full)"
        ));
    }
    if parts.is_empty() {
        return None;
    }
    let first = console
        .first_error
        .map(|e| format!(" (the first: {e})"))
        .unwrap_or_default();
    Some(format!("log: {}{first}", parts.join(", ")))
}
