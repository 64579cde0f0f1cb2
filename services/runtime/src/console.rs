//! Lines for a person or a supervisor on stdout and stderr that never stop the process:
//! `println!` and `eprintln!` panic when the write fails (a full disk under the log a
//! supervisor appends a node's stderr to, `/dev/full`, a closed pipe), and a panic in a
//! control node ends control. [`outln!`](crate::outln) and [`errln!`](crate::errln) write
//! the same text, count a line that could not be written and keep the first error;
//! [`lost`] tells the end of the run what went missing.

use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// A standard stream a line goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Stdout,
    Stderr,
}

impl Stream {
    fn name(self) -> &'static str {
        match self {
            Self::Stdout => "stdout",
            Self::Stderr => "stderr",
        }
    }
}

static LOST: [AtomicU64; 2] = [AtomicU64::new(0), AtomicU64::new(0)];
static FIRST_ERROR: Mutex<Option<String>> = Mutex::new(None);

/// Lines (or log records) that could not be written, per stream, and the first error.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Lost {
    pub stdout: u64,
    pub stderr: u64,
    pub first_error: Option<String>,
}

impl Lost {
    pub fn any(&self) -> bool {
        self.stdout + self.stderr > 0
    }
}

impl std::fmt::Display for Lost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} line(s) of stdout and {} of stderr could not be written",
            self.stdout, self.stderr
        )?;
        if let Some(e) = &self.first_error {
            write!(f, " (the first: {e})")?;
        }
        Ok(())
    }
}

/// What could not be written so far.
pub fn lost() -> Lost {
    Lost {
        stdout: LOST[0].load(Ordering::Relaxed),
        stderr: LOST[1].load(Ordering::Relaxed),
        first_error: FIRST_ERROR.lock().ok().and_then(|e| e.clone()),
    }
}

/// Count one line of `stream` that `error` kept from being written.
pub fn count_lost(stream: Stream, error: &std::io::Error) {
    LOST[usize::from(stream == Stream::Stderr)].fetch_add(1, Ordering::Relaxed);
    if let Ok(mut first) = FIRST_ERROR.lock()
        && first.is_none()
    {
        *first = Some(format!("{}: {error}", stream.name()));
    }
}

/// Write `bytes` whole to `stream`, counting a failure (what [`outln!`](crate::outln) and
/// the log writer call).
pub fn write_to(stream: Stream, bytes: &[u8]) {
    let r = match stream {
        Stream::Stdout => {
            let mut out = std::io::stdout().lock();
            out.write_all(bytes).and_then(|()| out.flush())
        }
        Stream::Stderr => std::io::stderr().lock().write_all(bytes),
    };
    if let Err(e) = r {
        count_lost(stream, &e);
    }
}

/// One formatted line to `stream` (the macros' body).
pub fn line(stream: Stream, args: std::fmt::Arguments<'_>) {
    let mut text = args.to_string();
    text.push('\n');
    write_to(stream, text.as_bytes());
}

/// Formatted text without a newline to `stream`.
pub fn text(stream: Stream, args: std::fmt::Arguments<'_>) {
    write_to(stream, args.to_string().as_bytes());
}

/// `println!` that never panics: a line that cannot be written is counted ([`lost`]).
#[macro_export]
macro_rules! outln {
    () => { $crate::console::line($crate::console::Stream::Stdout, format_args!("")) };
    ($($arg:tt)*) => { $crate::console::line($crate::console::Stream::Stdout, format_args!($($arg)*)) };
}

/// `print!` that never panics.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::console::text($crate::console::Stream::Stdout, format_args!($($arg)*)) };
}

/// `eprintln!` that never panics: a line that cannot be written is counted ([`lost`]).
#[macro_export]
macro_rules! errln {
    () => { $crate::console::line($crate::console::Stream::Stderr, format_args!("")) };
    ($($arg:tt)*) => { $crate::console::line($crate::console::Stream::Stderr, format_args!($($arg)*)) };
}

#[cfg(test)]
mod tests {
    /// Nothing in the test harness's stderr can be made to fail from here, so the counter is
    /// driven directly; the end-to-end case (a node's stderr on `/dev/full`) is in the
    /// CLI's hardening tests.
    #[test]
    fn a_failed_line_is_counted_with_the_first_error() {
        let before = super::lost();
        let e = std::io::Error::from_raw_os_error(libc::ENOSPC);
        super::count_lost(super::Stream::Stderr, &e);
        super::count_lost(super::Stream::Stderr, &e);
        let after = super::lost();
        assert_eq!(after.stderr, before.stderr + 2);
        assert_eq!(after.stdout, before.stdout);
        assert!(after.any());
        let first = after.first_error.unwrap_or_default();
        assert!(
            first.starts_with("stderr: No space left on device"),
            "{first}"
        );
    }
}
