//! Observers never stop or slow control: a log a node writes beside its loop (the CAN log, the
//! plant's trace) goes through a bounded queue to a writer thread. The control thread only
//! copies a record into the queue (no allocation, no syscall, never blocks: a full queue drops
//! and counts; lockstep waits instead, losing nothing); the writer wakes every [`WRITE_PERIOD`]
//! (50 ms), formats the batch and writes it with one `write`, so a SIGKILL loses at most the
//! last 50 ms. A file that cannot be opened or written (full disk, `/dev/full`, a read-only
//! folder) is logged once with its path and counted; control goes on.

use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;

/// Records a queue holds: 2.5 s of five frames per 10 ms tick.
pub const QUEUE: usize = 1250;

/// How often the writer writes what is queued: a SIGKILL loses at most this much.
pub const WRITE_PERIOD: std::time::Duration = std::time::Duration::from_millis(50);

/// What became of the records.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogStats {
    pub written: u64,
    /// Records that could not be written (the file failed).
    pub failed: u64,
    /// Records dropped because the writer fell a whole queue behind.
    pub dropped: u64,
    /// The first error, with the file's path.
    pub error: Option<String>,
}

#[derive(Default)]
struct Counts {
    written: AtomicU64,
    failed: AtomicU64,
    dropped: AtomicU64,
}

/// A file written beside the control loop.
pub struct LogWriter<T: Send + 'static> {
    tx: Option<SyncSender<T>>,
    /// Lockstep: wait for room instead of dropping (the simulated world waits; nothing lost).
    lossless: bool,
    counts: Arc<Counts>,
    thread: Option<JoinHandle<Option<String>>>,
}

/// How to open the file: a new one (with its header line), or appended to (a restarted node
/// carries on with the log of the one before it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Open {
    Truncate,
    Append,
}

impl<T: Send + 'static> LogWriter<T> {
    /// Start the writer of `path`. `header` is written first when the file is new.
    /// `format` appends a record's text to the batch. `lossless` (lockstep): a full queue
    /// waits for the writer instead of dropping.
    pub fn start(
        path: &Path,
        open: Open,
        header: Option<&str>,
        lossless: bool,
        format: impl Fn(&T, &mut String) + Send + 'static,
    ) -> Self {
        let (tx, rx) = sync_channel(QUEUE);
        let counts = Arc::new(Counts::default());
        let c = counts.clone();
        let path = path.to_path_buf();
        let header = header.map(str::to_string);
        let thread = std::thread::Builder::new()
            .name("ddev-log".into())
            .spawn(move || write_loop(&path, open, header, &format, &rx, &c))
            .ok();
        Self {
            tx: Some(tx),
            lossless,
            counts,
            thread,
        }
    }

    /// Queue one record (never allocates; never blocks unless lossless).
    pub fn record(&self, v: T) {
        if let Some(tx) = &self.tx {
            match tx.try_send(v) {
                Ok(()) => {}
                // lockstep: wake the writer and wait for room
                Err(TrySendError::Full(v)) if self.lossless => {
                    if let Some(t) = &self.thread {
                        t.thread().unpark();
                    }
                    if tx.send(v).is_err() {
                        self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                    self.counts.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Write what is queued, stop the writer, and say what became of the records.
    pub fn finish(mut self) -> LogStats {
        self.tx = None;
        let error = self
            .thread
            .take()
            .and_then(|t| {
                t.thread().unpark();
                t.join().ok()
            })
            .flatten();
        LogStats {
            written: self.counts.written.load(Ordering::Relaxed),
            failed: self.counts.failed.load(Ordering::Relaxed),
            dropped: self.counts.dropped.load(Ordering::Relaxed),
            error,
        }
    }
}

fn open_file(path: &Path, open: Open) -> std::io::Result<std::fs::File> {
    use ddev_config::output;
    let open = match open {
        Open::Append => output::Open::Append,
        Open::Truncate => output::Open::Truncate,
    };
    output::create(path, open)
}

/// The writer thread: batch what is queued, one write per batch; the first error is logged
/// (with the path) and returned, later ones only counted.
fn write_loop<T>(
    path: &Path,
    open: Open,
    header: Option<String>,
    format: &impl Fn(&T, &mut String),
    rx: &Receiver<T>,
    counts: &Counts,
) -> Option<String> {
    let mut error: Option<String> = None;
    let fail = |e: &dyn std::fmt::Display, n: u64, error: &mut Option<String>| {
        counts.failed.fetch_add(n, Ordering::Relaxed);
        if error.is_none() {
            tracing::error!(file = %path.display(), error = %e,
                "cannot write (control goes on; further failures are counted)");
            *error = Some(format!("{}: {e}", path.display()));
        }
    };
    let mut file = match open_file(path, open) {
        Ok(f) => Some(f),
        Err(e) => {
            fail(&e, 0, &mut error);
            None
        }
    };
    let mut text = String::with_capacity(64 * 1024);
    if let (Some(h), Open::Truncate) = (&header, open) {
        text.push_str(h);
        text.push('\n');
    }
    let mut batch: u64 = 0;
    loop {
        // wake every WRITE_PERIOD (or when the queue is full in lockstep, or at the end), not
        // on every record: the control processes keep the CPU between two writes
        std::thread::park_timeout(WRITE_PERIOD);
        let done = loop {
            match rx.try_recv() {
                Ok(v) => {
                    format(&v, &mut text);
                    batch += 1;
                }
                Err(TryRecvError::Empty) => break false,
                Err(TryRecvError::Disconnected) => break true,
            }
        };
        if !text.is_empty() {
            match file.as_mut().map(|f| f.write_all(text.as_bytes())) {
                Some(Ok(())) => {
                    counts.written.fetch_add(batch, Ordering::Relaxed);
                }
                Some(Err(e)) => fail(&e, batch, &mut error),
                None => fail(&"not open", batch, &mut error),
            }
            text.clear();
            batch = 0;
        }
        if done {
            return error;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn line(v: &u64, out: &mut String) {
        out.push_str(&format!("{v}\n"));
    }

    #[test]
    fn every_record_is_written_in_order_after_the_header() {
        let dir = std::env::temp_dir().join(format!("ddev-observer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.csv");
        let w = LogWriter::start(&path, Open::Truncate, Some("k"), true, line);
        for k in 0..100 {
            w.record(k);
        }
        let s = w.finish();
        assert_eq!((s.written, s.failed, s.dropped, s.error), (100, 0, 0, None));
        let text = std::fs::read_to_string(&path).unwrap();
        let expected: String = std::iter::once("k".to_string())
            .chain((0..100).map(|k| k.to_string()))
            .map(|l| l + "\n")
            .collect();
        assert_eq!(text, expected);
        // a restarted writer carries on with the file
        let w = LogWriter::start(&path, Open::Append, Some("k"), true, line);
        w.record(100);
        w.finish();
        assert!(
            std::fs::read_to_string(&path)
                .unwrap()
                .ends_with("99\n100\n")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_disk_is_counted_and_named_not_raised() {
        let w = LogWriter::start(Path::new("/dev/full"), Open::Truncate, None, false, line);
        for k in 0..10 {
            w.record(k);
        }
        let s = w.finish();
        assert_eq!(s.written, 0);
        assert_eq!(s.failed + s.dropped, 10, "{s:?}");
        let e = s.error.unwrap();
        assert!(e.starts_with("/dev/full: "), "{e}");
        let w = LogWriter::start(
            Path::new("/nonexistent/dir/x"),
            Open::Truncate,
            None,
            false,
            line,
        );
        w.record(1);
        let s = w.finish();
        assert_eq!(s.failed, 1);
        assert!(s.error.unwrap().starts_with("/nonexistent/dir/x: "));
    }
}
