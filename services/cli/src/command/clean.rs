//! `ddev clean`.

#[derive(clap::Args)]
pub struct Args {}

pub fn run(_: &Args) -> anyhow::Result<()> {
    ddev_launch::clean::run()
}
