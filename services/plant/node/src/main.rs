//! `ddev-plant`: the plant process. Usage: `ddev-plant --spec RUN.toml` (written by `ddev run`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match ddev_stack::RunSpec::from_args()
        .map_err(anyhow::Error::from)
        .and_then(|spec| ddev_plant_node::run(&spec).map_err(anyhow::Error::from))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("ddev-plant: {e:#}");
            ExitCode::FAILURE
        }
    }
}
