//! The command line: every verb, its one-line help, and the arguments each takes
//! (declared in `command/<verb>.rs`).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::command;

#[derive(Parser)]
#[command(
    name = "ddev",
    version,
    about = "ddev-control: AMPC + DYC control stack for a distributed-drive EV",
    after_help = "Exit status: 0 done; 1 an error (one line `error: …` on stderr); 2 a bad \
                  command line (clap's usage message)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Drive the two-track plant with steering and wheel-torque time profiles; print a
    /// summary and optionally write a CSV time series. Without a scenario it runs the
    /// embedded default (straight road, 72 km/h, mu = 0.9, 0.02 rad step steer at 1 s).
    OpenLoop(command::open_loop::Args),
    /// The closed loop (plant, AMPC or LTV MPC, optional DYC, allocator) in one process:
    /// prints RMS tracking and stability figures and writes a CSV time series.
    Sim(command::sim::Args),
    /// Lay one AMPC step open: state, linearisation, QP (H, f, constraints), solution,
    /// predicted outputs and reference; `--json` writes it all.
    Explain(command::explain::Args),
    /// Run the variants of an experiment (configs/experiments/*.toml): the paper's table
    /// beside its numbers, figures like the paper's, CSVs and a markdown report.
    Compare(command::compare::Args),
    /// Per controller and road friction, the highest entry speed that passes an ISO 3888
    /// lane change (no cone struck), by bisection: a table and a figure.
    Limits(command::limits::Args),
    /// Build an AMPC speed table by the paper's procedure (section 4.2), automated: a grid
    /// search per speed on the double lane change with a combined metric.
    TuneAmpc(command::tune_ampc::Args),
    /// Combine the shard files of a study run as `--shard I/N` parts (`ddev compare`, `ddev
    /// limits`, `ddev tune-ampc`) into its tables and figures, the same as one unsharded run writes.
    Merge(MergeArgs),
    /// The stack as separate OS processes over iceoryx2 per a deploy topology (lockstep or
    /// realtime): summary, per-hop latency, deadline misses, supervision, CSV, CAN log, trace.
    Run(command::run::Args),
    /// The controller stack (AMPC or LTV MPC, DYC, speed loop, allocator) as an FMI 2.0
    /// co-simulation FMU for CarSim, CarMaker, Simulink, Dymola or FMPy.
    ExportFmu(command::export_fmu::Args),
    /// A shell completion script, to stdout (e.g. `ddev completions bash >
    /// /etc/bash_completion.d/ddev`).
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
    /// The man pages (roff): without --out the top page to stdout (`ddev man > ddev.1; man
    /// ./ddev.1`); with --out a page per subcommand, each with every flag.
    Man {
        /// Write ddev.1 and a page per subcommand (ddev-run.1, ddev-bench-latency.1, …)
        /// into this folder: `ddev man --out man && man man/ddev-run.1`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Remove what runs that could not clean up left: the iceoryx2 folders of this user's
    /// runs whose supervisor is gone (`kill -9` of `ddev run`), never a live run's.
    Clean(command::clean::Args),
    /// Write a finished, indexed copy of a recording that was never closed (a run killed
    /// before its end): every whole record up to the cut, as `mcap recover` does.
    Recover(command::recover::Args),
    /// The recorder of a deployed stack (unit ddev-recorder.service): every topic into
    /// rotating MCAP files within the disk limits of the spec's `[recording]`, optionally live.
    Record(command::record::Args),
    /// A live view of a running stack: every node's health and the per-hop latency.
    Monitor(command::monitor::Args),
    /// Drive one node (ampc, dyc, allocator, estimator) with the inputs of a `ddev run`
    /// recording and compare what it publishes with what was recorded, tick by tick.
    Replay(command::replay::Args),
    /// Feed a recorded bus log (sensor and feedback frames) into the vehicle computer's stack
    /// at its pace, open loop; the estimate and the commands it would send beside the log's.
    ReplayCan(command::replay_can::Args),
    /// Print a topic of a running stack decoded, one JSON line per sample (`--fields` to
    /// pick fields): `ddev echo ddev/plant/vehicle_state --fields header.seq,state.vx_mps`.
    Echo(command::topic::EchoArgs),
    /// A topic's rate and period jitter in a running stack, once per window.
    Hz(command::topic::HzArgs),
    /// Benchmarks: `ddev bench latency` (the pipeline over iceoryx2 vs Unix domain sockets).
    Bench(command::bench::Args),
    /// One relay stage of `ddev bench latency`.
    #[command(hide = true)]
    BenchStage(command::bench::StageArgs),
    /// One subscriber of `ddev bench hop`.
    #[command(hide = true)]
    BenchHopSub(command::bench::HopSubArgs),
    /// One node of `ddev run` (started by it; the same code as the ddev-<name> binaries).
    #[command(hide = true)]
    Node(command::run::NodeArgs),
}

/// `ddev help --help` (and `ddev help run -h`): clap's help subcommand takes no flags and
/// would refuse them with exit status 2; a user asking for help about help gets the help
/// the rest of the line names.
pub fn help_about_help(args: Vec<std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    if args.get(1).is_none_or(|a| a != "help") {
        return args;
    }
    args.into_iter()
        .filter(|a| a != "--help" && a != "-h")
        .collect()
}

/// `ddev man --out DIR`: a page per visible subcommand; returns how many it wrote.
pub fn write_man_pages(dir: &std::path::Path) -> anyhow::Result<usize> {
    use anyhow::Context;
    use clap::CommandFactory;
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    clap_mangen::generate_to(Cli::command(), dir).with_context(|| format!("{}", dir.display()))?;
    let pages = std::fs::read_dir(dir)
        .with_context(|| format!("{}", dir.display()))?
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".1"))
        .count();
    Ok(pages)
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The N shard files of one study, each I of I/N once (e.g.
    /// out/limits/limits.shard-*-of-3.json).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Where the tables and figures go (default: the --out of the first shard file named;
    /// shards written to several folders merge as well).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Every argument of every visible subcommand, and every subcommand, says what it is
    /// for in `--help` (a new user found eight without a line).
    #[test]
    fn every_flag_and_subcommand_has_a_help_line() {
        fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>, n: &mut usize) {
            for arg in cmd.get_arguments() {
                let id = arg.get_id().as_str();
                if arg.is_hide_set() || id == "help" || id == "version" {
                    continue;
                }
                *n += 1;
                if arg
                    .get_help()
                    .is_none_or(|h| h.to_string().trim().is_empty())
                {
                    missing.push(format!("{path} --{id}"));
                }
            }
            for sub in cmd.get_subcommands() {
                if sub.is_hide_set() || sub.get_name() == "help" {
                    continue;
                }
                let name = format!("{path} {}", sub.get_name());
                if sub.get_about().is_none() {
                    missing.push(format!("{name} (the subcommand)"));
                }
                walk(sub, &name, missing, n);
            }
        }
        let (mut missing, mut n) = (Vec::new(), 0);
        walk(&super::Cli::command(), "ddev", &mut missing, &mut n);
        assert!(n > 50, "only {n} arguments walked");
        assert!(missing.is_empty(), "no help line: {missing:#?}");
    }

    /// `--fault`'s help names every kind the parser takes.
    #[test]
    fn the_fault_help_lists_every_kind() {
        let kinds = [
            "motor", "silent", "crc", "solver", "sensor", "kill", "stop", "garbage", "crash",
            "delay",
        ];
        let cmd = super::Cli::command();
        let sim = cmd.find_subcommand("sim").unwrap();
        let arg = sim
            .get_arguments()
            .find(|a| a.get_id() == "faults")
            .unwrap();
        let help = arg.get_help().unwrap().to_string();
        for k in kinds {
            assert!(help.contains(&format!("{k}:")), "{k} missing from {help}");
            // and the parser knows it (an unknown kind is refused with another message)
            let err = format!("{k}:?").parse::<ddev_variant::Fault>().unwrap_err();
            assert!(!err.contains("unknown fault"), "{k}: {err}");
        }
    }
}
