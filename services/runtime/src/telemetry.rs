//! Tracing of every node: fmt to stderr (`DDEV_LOG_FORMAT=json` for JSON lines), level from
//! `DDEV_LOG` (default `warn`, so a deadline miss shows and a healthy tick is silent).

use tracing_subscriber::EnvFilter;

/// Install the subscriber once per process (a second call is a no-op).
pub fn init_tracing() {
    let filter = EnvFilter::try_from_env("DDEV_LOG").unwrap_or_else(|_| EnvFilter::new("warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if std::env::var("DDEV_LOG_FORMAT").is_ok_and(|f| f == "json") {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}
