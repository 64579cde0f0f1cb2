//! `ddev-ampc`: the ampc process. Usage: `ddev-ampc --spec RUN.toml` (written by `ddev run`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match ddev_stack::RunSpec::from_args()
        .map_err(anyhow::Error::from)
        .and_then(|spec| ddev_ampc_node::run(&spec).map_err(anyhow::Error::from))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("ddev-ampc: {e:#}");
            ExitCode::FAILURE
        }
    }
}
