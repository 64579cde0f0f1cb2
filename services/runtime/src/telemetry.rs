//! Tracing of every node, level from `DDEV_LOG` (default `warn`: a deadline miss shows, a
//! healthy tick is silent). Under systemd (its journal socket exists and stderr is connected
//! to the journal, `JOURNAL_STREAM`) events go to journald with their fields; otherwise fmt
//! to stderr, or JSON lines with `DDEV_LOG_FORMAT=json`.

use tracing_subscriber::EnvFilter;
use tracing_subscriber::prelude::*;

const JOURNAL_SOCKET: &str = "/run/systemd/journal/socket";

fn filter() -> EnvFilter {
    EnvFilter::try_from_env("DDEV_LOG").unwrap_or_else(|_| EnvFilter::new("warn"))
}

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
    use std::io::IsTerminal;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter())
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let _ = if std::env::var("DDEV_LOG_FORMAT").is_ok_and(|f| f == "json") {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}
