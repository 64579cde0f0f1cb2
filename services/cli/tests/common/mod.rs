//! What the tests that start one node by hand share: a realtime run spec with the repo's
//! configs, written to `out/run.toml`.

#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ddev_runtime::{EventKind, IoxNode};
use ddev_stack::{RunSpec, Topology};
use ddev_vehicle::config::load_toml;

pub mod fmu_inputs;

pub fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A realtime spec (configs/deploy/realtime.toml) of `ticks` ticks, outputs under `out`.
pub fn realtime_spec(tag: &str, out: &Path, ticks: u64) -> RunSpec {
    let c = root().join("configs");
    RunSpec {
        prefix: prefix(tag),
        ticks: Some(ticks),
        period_ms: 10,
        topology: Topology {
            events: events(),
            ..load_toml::<Topology>(&c.join("deploy/realtime.toml")).unwrap()
        },
        vehicle: None,
        scenario: c.join("scenarios/dlc_72kmh.toml"),
        mpc: c.join("controllers/ampc.toml"),
        dyc: c.join("controllers/dyc.toml"),
        allocator: c.join("controllers/allocator.toml"),
        bridge: c.join("can/bridge.toml"),
        estimator: None,
        dyc_enabled: true,
        plant_csv: out.join("plant.csv"),
        can_log: out.join("can.log"),
        deadline_log: out.join("deadline_misses.jsonl"),
        latency_json: out.join("latency.json"),
        cycles_dir: out.to_path_buf(),
        recorder: false,
        // the tests play producers themselves
        publisher_check: ddev_runtime::identity::PublisherCheck::Any,
        iceoryx2_root: None,
        crash: None,
        delay: None,
        solver_fault_every: 0,
        plant_checkpoint: None,
        ampc_garbage_ticks: None,
        recording: None,
    }
}

/// The event kind the suite's realtime runs use: `DDEV_EVENTS` if set (CI runs the realtime
/// tests once per kind), else realtime.toml's.
pub fn events() -> EventKind {
    match std::env::var("DDEV_EVENTS") {
        Ok(k) => k.parse().unwrap(),
        Err(_) => {
            let c = root().join("configs/deploy/realtime.toml");
            load_toml::<Topology>(&c).unwrap().events
        }
    }
}

/// A node of the suite's event kind under `prefix` in this process's iceoryx2 folder (a test
/// playing a peer of a node it started itself).
pub fn node(name: &str, prefix: &str) -> IoxNode {
    ddev_runtime::create_node_with(name, prefix, events()).unwrap()
}

/// A node of the suite's event kind in the iceoryx2 folder of the `ddev run` writing to
/// `out` (a test playing a peer of that run: the folder is named in its run.toml once the
/// run has begun).
pub fn node_of_run(name: &str, prefix: &str, out: &Path) -> IoxNode {
    let start = std::time::Instant::now();
    loop {
        let spec = std::fs::read_to_string(out.join("run.toml"))
            .ok()
            .and_then(|t| toml::from_str::<RunSpec>(&t).ok())
            .filter(|s| s.prefix == prefix);
        if let Some(root) = spec.and_then(|s| s.iceoryx2_root) {
            return ddev_runtime::create_node_in(name, prefix, events(), &root).unwrap();
        }
        assert!(
            start.elapsed().as_secs() < 30,
            "no run.toml of prefix {prefix} in {}",
            out.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Write `spec` to `out/run.toml` (what `--spec` reads).
pub fn write_spec(spec: &RunSpec, out: &Path) -> PathBuf {
    let path = out.join("run.toml");
    std::fs::write(&path, toml::to_string(spec).unwrap()).unwrap();
    path
}

/// Start `ddev node <name> --spec <spec>` and wait for its READY line; its stdout stays open
/// for the DONE report.
pub fn start_node(
    name: &str,
    spec: &Path,
) -> (
    std::process::Child,
    std::io::BufReader<std::process::ChildStdout>,
) {
    use std::io::BufRead;
    let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["node", name, "--spec"])
        .arg(spec)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(c.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert!(line.starts_with("READY"), "{name}: {line}");
    (c, out)
}

pub fn out_dir(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("ddev-rt-{tag}-{}", std::process::id()))
}

/// The suite's iceoryx2 prefix of `tag`: `ddevtest_<tag>_<pid>_`. The first call of a test
/// process sweeps what test processes no longer alive left under theirs (the 16-byte
/// management segment iceoryx2 keeps per prefix by design, a killed run's files), so runs of
/// the suite do not pile files up in /dev/shm and /tmp/iceoryx2.
pub fn prefix(tag: &str) -> String {
    static SWEPT: std::sync::Once = std::sync::Once::new();
    SWEPT.call_once(sweep_dead_test_processes);
    format!("ddevtest_{tag}_{}_", std::process::id())
}

/// Remove the iceoryx2 files of `ddevtest_<tag>_<pid>_` prefixes whose process has exited.
fn sweep_dead_test_processes() {
    for (name, path) in iox2_files() {
        if test_pid_of(&name).is_some_and(|pid| !alive(pid)) {
            remove(&path);
        }
    }
}

/// The PID in a suite's file name (`ddevtest_<tag>_<pid>_…`; tags are one word).
fn test_pid_of(name: &str) -> Option<i32> {
    let rest = name.strip_prefix("ddevtest_")?;
    let (_tag, rest) = rest.split_once('_')?;
    let (pid, _) = rest.split_once('_')?;
    pid.parse().ok().filter(|p| *p > 0)
}

fn alive(pid: i32) -> bool {
    // SAFETY: kill(2) with signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

pub fn ddev_run(args: &[&str], out: &Path, prefix: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"));
    c.arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .args(["--prefix", prefix])
        .current_dir(root());
    c
}

/// Where iceoryx2 files of the suite's runs may be: each iceoryx2 folder of this user (the
/// user's, every run's) with its node and service folders, and where iceoryx2's defaults put
/// them (/dev/shm, /tmp/iceoryx2), which nothing of ours may use.
fn iox2_dirs() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = ddev_runtime::ports::root::run_folders();
    roots.extend(ddev_runtime::ports::root::user_folder().ok());
    roots.push(PathBuf::from("/tmp/iceoryx2"));
    let mut dirs = vec![PathBuf::from("/dev/shm")];
    for r in roots {
        // a node's own folder (named by its id) holds its details and tags
        let nodes = r.join("nodes");
        if let Ok(entries) = std::fs::read_dir(&nodes) {
            dirs.extend(entries.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
        }
        dirs.push(nodes);
        dirs.push(r.join("services"));
        dirs.push(r);
    }
    dirs
}

/// Every file and folder in [`iox2_dirs`]: its name and path.
fn iox2_files() -> impl Iterator<Item = (String, PathBuf)> {
    iox2_dirs()
        .into_iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flat_map(|r| {
            r.flatten()
                .map(|e| (e.file_name().to_string_lossy().to_string(), e.path()))
        })
}

fn remove(path: &Path) {
    let _ = std::fs::remove_file(path).or_else(|_| std::fs::remove_dir_all(path));
}

/// iceoryx2 files of `prefix` in /dev/shm and under its root path.
pub fn leftovers(prefix: &str) -> Vec<String> {
    iox2_files()
        .map(|(name, _)| name)
        .filter(|n| n.starts_with(prefix))
        .collect()
}

/// Remove what a killed run under `prefix` left (its processes are gone): the files of
/// [`leftovers`], so that a test that kills a run leaves nothing behind in /dev/shm.
pub fn sweep(prefix: &str) {
    for (name, path) in iox2_files() {
        if name.starts_with(prefix) {
            remove(&path);
        }
    }
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

pub fn extra(report: &str, node: &str, key: &str) -> u64 {
    let line = report
        .lines()
        .find(|l| l.trim_start().starts_with(node) && l.contains("ticks"))
        .unwrap_or_else(|| panic!("no line for {node} in\n{report}"));
    line.split(" · ")
        .find_map(|f| f.trim().strip_prefix(&format!("{key} ")))
        .map_or(0, |v| v.trim().parse().unwrap())
}

/// `<target>` of this build (the ddev binary is `<target>/<profile>/ddev`).
pub fn target_dir() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_ddev"))
        .parent()
        .and_then(Path::parent)
        .unwrap()
}

/// What `cargo test` does not link, brought up to date once per test binary: the node
/// binaries (`ddev-<node>`, for the systemd units) and the FMU's cdylib. Built as
/// `cargo build --workspace --lib --bins --tests`, with the features of `cargo test
/// --workspace` (dev-dependencies on): after that test build it only links what is missing. A
/// build with other features (`-p ddev-fmu`, or without `--tests`) compiled the dependencies a
/// second time and overwrote the FMU's unhashed `libddev_fmu.rlib`, so that the next `cargo
/// test` recompiled `ddev` (8 min of a CI run, 2026-12-21).
pub fn workspace_artifacts() -> &'static Path {
    static BUILT: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    let target = target_dir();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let o = Command::new(cargo)
            .args([
                "build",
                "--workspace",
                "--lib",
                "--bins",
                "--tests",
                "--target-dir",
            ])
            .arg(target)
            .current_dir(root())
            .output()
            .unwrap();
        assert!(o.status.success(), "cargo build --workspace: {}", text(&o));
    });
    target
}

/// The FMU's shared library, `<target>/debug/libddev_fmu.so`.
pub fn fmu_library() -> PathBuf {
    workspace_artifacts().join("debug/libddev_fmu.so")
}

/// `ddev export-fmu FLAGS --library <the test build's> --out OUT`; its stdout.
pub fn export_fmu(flags: &[&str], out: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .arg("export-fmu")
        .args(flags)
        .arg("--library")
        .arg(fmu_library())
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "export-fmu {flags:?}: {}", text(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A Python with the outside tools the tests use (`.ci/python-requirements.txt`: FMPy, the
/// `mcap` reader, …): `DDEV_PYTHON`, else a venv in target/py-tools made once (the tests of a
/// binary run in parallel threads: the first makes it, the others wait for it).
pub fn python() -> PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON.get_or_init(find_or_make_python).clone()
}

fn find_or_make_python() -> PathBuf {
    if let Ok(p) = std::env::var("DDEV_PYTHON") {
        return p.into();
    }
    let requirements = root().join(".ci/python-requirements.txt");
    let venv = target_dir().join("py-tools");
    let py = venv.join("bin/python");
    let stamp = venv.join("requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).unwrap();
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(wanted.as_str()) {
        // a venv left half-made by an interrupted run, or of other requirements, is made anew
        let made = Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(&venv)
            .status();
        assert!(made.is_ok_and(|s| s.success()), "python3 -m venv failed");
        let pip = Command::new(venv.join("bin/pip"))
            .args(["install", "-q", "-r"])
            .arg(&requirements)
            .status();
        assert!(
            pip.is_ok_and(|s| s.success()),
            "pip install -r {} failed",
            requirements.display()
        );
        std::fs::write(&stamp, wanted).unwrap();
    }
    py
}

/// Every channel of the recording `file` as a viewer meets it: its schema passes the rules
/// of Foxglove's and Lichtblick's own JSON-Schema parser (`ddev_record::viewer_schema`,
/// written from their source), and the `mcap` reader of PyPI decodes every message of every
/// channel through the file's index. Returns how many channels carried messages.
pub fn a_viewer_takes_every_channel(file: &Path) -> usize {
    let bytes = std::fs::read(file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("indexed");
    for channel in summary.channels.values() {
        let schema = channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema", "{}", channel.topic);
        let value: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        if let Err(e) = ddev_record::viewer_schema::check(&value) {
            panic!(
                "{}: {} ({}): the viewer drops it: {e}",
                file.display(),
                channel.topic,
                schema.name
            );
        }
    }
    let o = Command::new(python())
        .arg(root().join("services/cli/tests/tools/mcap_counts.py"))
        .arg(file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let counts: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let stats = summary.stats.as_ref().expect("statistics");
    let mut with_messages = 0;
    for (id, channel) in &summary.channels {
        let recorded = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        let decoded = counts["messages"][&channel.topic].as_u64().unwrap_or(0);
        assert_eq!(
            decoded, recorded,
            "{}: decoded by the mcap reader",
            channel.topic
        );
        with_messages += usize::from(recorded > 0);
    }
    with_messages
}
