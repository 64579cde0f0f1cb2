//! `ddev-gnss`: the GNSS ingest process. Usage: `ddev-gnss --spec RUN.toml` (written by `ddev run`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match ddev_stack::RunSpec::from_args()
        .map_err(anyhow::Error::from)
        .and_then(|spec| ddev_gnss_node::run(&spec).map_err(anyhow::Error::from))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("ddev-gnss: {e:#}");
            ExitCode::FAILURE
        }
    }
}
