//! What a shell gets: the completion script parses in bash and completes every subcommand,
//! the man page is roff naming them; a bad command line exits 2, an error 1.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

fn ddev(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_bash_completion_parses_and_knows_every_subcommand() {
    let o = ddev(&["completions", "bash"]);
    assert!(o.status.success());
    let script = String::from_utf8(o.stdout).unwrap();
    let file = std::env::temp_dir().join(format!("ddev-completion-{}.bash", std::process::id()));
    std::fs::write(&file, &script).unwrap();
    let syntax = Command::new("bash").arg("-n").arg(&file).output().unwrap();
    assert!(
        syntax.status.success(),
        "{}",
        String::from_utf8_lossy(&syntax.stderr)
    );
    // sourced, it completes `ddev ex` to the subcommands that start so
    let probe = format!(
        "source {}; COMP_WORDS=(ddev ex); COMP_CWORD=1; _ddev ddev ex ddev; echo \"${{COMPREPLY[@]}}\"",
        file.display()
    );
    let out = Command::new("bash").args(["-c", &probe]).output().unwrap();
    let words = String::from_utf8_lossy(&out.stdout);
    assert!(
        words.contains("explain") && words.contains("export-fmu"),
        "{words}"
    );
    std::fs::remove_file(&file).ok();
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = ddev(&["completions", shell]);
        assert!(
            o.status.success() && String::from_utf8_lossy(&o.stdout).contains("export-fmu"),
            "{shell}"
        );
    }
}

#[test]
fn the_man_page_is_roff_and_the_exit_status_is_as_documented() {
    let o = ddev(&["man"]);
    let page = String::from_utf8(o.stdout).unwrap();
    assert!(
        page.contains(".TH ddev 1") && page.contains("export\\-fmu"),
        "{page}"
    );
    assert!(page.contains("Exit status"));
    assert_eq!(ddev(&["no-such-command"]).status.code(), Some(2));
    assert_eq!(
        ddev(&["sim", "/no/such/scenario.toml"]).status.code(),
        Some(1)
    );
    assert_eq!(ddev(&["sim", "--columns"]).status.code(), Some(0));
}

#[test]
fn monitor_exits_1_with_a_reason_when_no_run_is_there() {
    let prefix = format!("ddevtest_nomonitor_{}_", std::process::id());
    let o = ddev(&[
        "monitor",
        "--prefix",
        &prefix,
        "--interval-ms",
        "100",
        "--count",
        "20",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    // found out before the first interval: no folder of this user holds the prefix
    assert!(
        err.contains(&format!(
            "--prefix {prefix}: no run of this user under that prefix"
        )),
        "{err}"
    );
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn sim_json_carries_the_figures_the_text_summary_prints() {
    let j = ddev(&["sim", "--dyc", "--json"]);
    assert!(j.status.success());
    let v: serde_json::Value = serde_json::from_slice(&j.stdout).unwrap();
    let text = String::from_utf8(ddev(&["sim", "--dyc"]).stdout).unwrap();
    let rms = v["rms_lateral_error_m"].as_f64().unwrap();
    let max = v["max_abs_lateral_error_m"].as_f64().unwrap();
    assert!(
        text.contains(&format!("lateral error   RMS {rms:.4} m   max {max:.4} m")),
        "{text}"
    );
    assert_eq!(v["ticks"], 800);
    assert_eq!(v["variant"], "ampc_dyc");
    assert!(v["dyc_active_s"].as_f64().unwrap() > 0.0);
}

/// `ddev run --json`: one JSON object on stdout (no text), its figures those of `ddev sim
/// --json` for the same variant (lockstep equals the in-process loop), the latency of every
/// hop over every tick, each node's counters and the outputs that exist.
#[test]
fn run_json_is_the_report_as_one_object_with_the_sims_figures() {
    let out = std::env::temp_dir().join(format!("ddev-runjson-{}", std::process::id()));
    let prefix = format!("ddevtest_runjson_{}_", std::process::id());
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["run", "--dyc", "--json", "--prefix", &prefix])
        .arg("--out")
        .arg(&out)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let sim = ddev(&["sim", "--dyc", "--json"]);
    let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    for k in [
        "rms_lateral_error_m",
        "max_abs_lateral_error_m",
        "rms_yaw_rate_degps",
        "rms_beta_deg",
        "dyc_active_s",
        "final_x_m",
        "ticks",
    ] {
        assert_eq!(run[k], sim[k], "{k}");
    }
    assert_eq!(run["ticks_recorded"], 800);
    assert_eq!(run["clock"], "lockstep");
    let hops = run["latency_us"].as_array().unwrap();
    assert_eq!(hops.len(), ddev_stack::latency::HOPS.len());
    assert!(
        hops.iter()
            .all(|h| h["n"] == 800 && h["p50_us"].as_f64().unwrap() > 0.0)
    );
    let nodes = run["nodes"].as_object().unwrap();
    assert_eq!(nodes.len(), 5, "{nodes:?}");
    assert!(nodes.values().all(|n| n["ticks"] == 800), "{nodes:?}");
    for k in ["csv", "mcap", "plant_trace"] {
        let p = run["outputs"][k].as_str().unwrap();
        assert!(Path::new(p).is_file(), "{k}: {p}");
    }
    assert_eq!(run["outputs"]["incomplete"], serde_json::json!([]));
    let _ = std::fs::remove_dir_all(&out);
}

/// `DDEV_LOG=info`: every node logs its start-up, each state change and a summary line per
/// second of ticks; the default level (warn) logs none of them.
#[test]
fn ddev_log_info_shows_start_up_state_changes_and_a_summary_each_second() {
    for (level, expect) in [("info", true), ("warn", false)] {
        let out = std::env::temp_dir().join(format!("ddev-log-{level}-{}", std::process::id()));
        let prefix = format!("ddevtest_log{level}_{}_", std::process::id());
        let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args([
                "run",
                "--dyc",
                "--duration",
                "2.5",
                "--prefix",
                &prefix,
                "--out",
            ])
            .arg(&out)
            .env("DDEV_LOG", level)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for node in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
            let log = std::fs::read_to_string(out.join(format!("{node}.log"))).unwrap();
            let starting = log.contains(&format!("starting node=\"{node}\""));
            let running = log.contains("from=Starting to=Running");
            let summaries = log.matches("summary of the last second of ticks").count();
            if expect {
                assert!(starting && running && summaries == 2, "{node}:\n{log}");
            } else {
                assert!(!starting && !running && summaries == 0, "{node}:\n{log}");
            }
        }
        std::fs::remove_dir_all(&out).ok();
    }
}

/// `ddev help --help` and `ddev help run -h` print the help they name (clap's help
/// subcommand took no flags and exited 2).
#[test]
fn help_about_help_is_help() {
    let o = ddev(&["help", "--help"]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: ddev <COMMAND>"));
    let o = ddev(&["help", "run", "-h"]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("--scenario"));
}

/// `ddev man --out DIR` writes a page per subcommand, and each page carries every flag its
/// `--help` lists.
#[test]
fn man_writes_a_page_per_subcommand_with_every_flag() {
    let dir = std::env::temp_dir().join(format!("ddev-man-{}", std::process::id()));
    let o = ddev(&["man", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("pages in"));
    for verb in [
        "sim",
        "run",
        "compare",
        "limits",
        "replay",
        "echo",
        "export-fmu",
        "bench",
    ] {
        let page = std::fs::read_to_string(dir.join(format!("ddev-{verb}.1")))
            .unwrap_or_else(|e| panic!("ddev-{verb}.1: {e}"));
        let help = String::from_utf8(ddev(&[verb, "--help"]).stdout).unwrap();
        // the declaration lines: `  -o, --out <OUT>` or `      --json`
        let flags: Vec<&str> = help
            .lines()
            .map(str::trim_start)
            .filter(|l| l.starts_with('-'))
            .filter_map(|l| l.split_whitespace().find(|w| w.starts_with("--")))
            .map(|w| w.trim_end_matches(','))
            .filter(|w| *w != "--help")
            .collect();
        assert!(
            !flags.is_empty() || verb == "bench",
            "{verb}: no flags in {help}"
        );
        for flag in &flags {
            // roff escapes each hyphen
            let roff = flag.replace('-', "\\-");
            assert!(page.contains(&roff), "ddev-{verb}.1 lacks {flag}");
        }
    }
    assert!(dir.join("ddev-bench-latency.1").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// `ddev sim` without `--out` says that it wrote nothing and how to write the files.
#[test]
fn sim_without_out_says_it_wrote_nothing() {
    let o = ddev(&["sim"]);
    assert!(o.status.success(), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("no files written: --out DIR"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// A scenario where `ddev run` takes its topology (as `ddev sim` takes it) runs that scenario
/// on the embedded lockstep topology and says so; with `--scenario` too it is refused with
/// what goes where. The lockstep latency table says its budgets are not checked there.
#[test]
fn run_takes_a_scenario_in_the_topologys_place() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = std::env::temp_dir().join(format!("ddev-run-scenario-{}", std::process::id()));
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_ddev"))
            .arg("run")
            .args(args)
            .arg("--out")
            .arg(&out)
            .current_dir(&root)
            .output()
            .unwrap()
    };
    let o = run(&["configs/scenarios/dlc_62kmh.toml"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{stdout}{stderr}");
    assert!(stderr.contains("is a scenario: running it on the embedded lockstep topology"));
    assert!(stdout.contains("ddev run: dlc_62kmh"), "{stdout}");
    assert!(
        stdout.contains("budgets apply in realtime only"),
        "{stdout}"
    );
    let row = stdout.lines().find(|l| l.contains("plant→ampc")).unwrap();
    assert_eq!(row.split_whitespace().last(), Some("-"), "{row}");
    let o = run(&[
        "configs/scenarios/dlc_62kmh.toml",
        "--scenario",
        "configs/scenarios/dlc_72kmh.toml",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("ddev run [TOPOLOGY] --scenario SCENARIO"),
        "{o:?}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// What a flag does when given alone, and the hidden node command's flag, are in `--help`.
#[test]
fn foxglove_s_default_address_and_node_s_spec_are_in_the_help() {
    let run = String::from_utf8(ddev(&["run", "--help"]).stdout).unwrap();
    assert!(
        run.contains("`--foxglove` alone serves on 127.0.0.1:8765"),
        "{run}"
    );
    let node = String::from_utf8(ddev(&["node", "--help"]).stdout).unwrap();
    let spec = node
        .lines()
        .find(|l| l.trim_start().starts_with("--spec <SPEC>"))
        .unwrap();
    assert!(spec.contains("The run spec the node reads"), "{node}");
}
