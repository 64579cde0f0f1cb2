//! `ddev-dyc`: the dyc process. Usage: `ddev-dyc --spec RUN.toml` (written by `ddev run`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match ddev_stack::RunSpec::from_args()
        .map_err(anyhow::Error::from)
        .and_then(|spec| ddev_dyc_node::run(&spec).map_err(anyhow::Error::from))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("ddev-dyc: {e:#}");
            ExitCode::FAILURE
        }
    }
}
