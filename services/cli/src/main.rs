//! `ddev`: the one command users type.

use std::process::ExitCode;

use clap::{CommandFactory, Parser};

use cli::{Cli, Command};

mod cli;
mod command;

fn main() -> ExitCode {
    let cli = Cli::parse_from(cli::help_about_help(std::env::args_os().collect()));
    let result = match cli.command {
        Command::OpenLoop(args) => command::open_loop::run(&args),
        Command::Sim(args) => command::sim::run(&args),
        Command::Explain(args) => command::explain::run(&args),
        Command::Compare(args) => command::compare::run(&args),
        Command::TuneAmpc(args) => command::tune_ampc::run(&args),
        Command::Limits(args) => command::limits::run(&args),
        Command::Merge(args) => ddev_studies::merge(&args.files, args.out.clone()),
        Command::Run(args) => command::run::run(&args),
        Command::ExportFmu(args) => command::export_fmu::run(&args),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut Cli::command(), "ddev", &mut std::io::stdout());
            Ok(())
        }
        Command::Man { out: None } => clap_mangen::Man::new(Cli::command())
            .render(&mut std::io::stdout())
            .map_err(Into::into),
        Command::Man { out: Some(dir) } => cli::write_man_pages(&dir).map(|n| {
            ddev_runtime::outln!(
                "ddev man: {n} pages in {} (man {}/ddev-run.1)",
                dir.display(),
                dir.display()
            );
        }),
        Command::Clean(args) => command::clean::run(&args),
        Command::Recover(args) => command::recover::run(&args),
        Command::Record(args) => command::record::run(&args),
        Command::Monitor(args) => command::monitor::run(&args),
        Command::Replay(args) => command::replay::run(&args),
        Command::ReplayCan(args) => command::replay_can::run(&args),
        Command::Echo(args) => command::topic::echo(&args),
        Command::Hz(args) => command::topic::hz(&args),
        Command::Bench(args) => command::bench::run(&args),
        Command::BenchStage(args) => command::bench::stage(&args),
        Command::BenchHopSub(args) => command::bench::hop_subscriber(&args),
        Command::Node(args) => command::run::node(&args),
    };
    match result {
        // the results were printed, or should have been: stdout that failed is an error
        Ok(()) if ddev_runtime::console::lost().stdout > 0 => {
            ddev_runtime::errln!("error: {}", ddev_runtime::console::lost());
            ExitCode::FAILURE
        }
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            ddev_runtime::errln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
