//! `ddev-can-bridge`: the can-bridge process. Usage: `ddev-can-bridge --spec RUN.toml` (written by `ddev run`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match ddev_stack::RunSpec::from_args()
        .map_err(anyhow::Error::from)
        .and_then(|spec| ddev_can_bridge_node::run(&spec).map_err(anyhow::Error::from))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("ddev-can-bridge: {e:#}");
            ExitCode::FAILURE
        }
    }
}
