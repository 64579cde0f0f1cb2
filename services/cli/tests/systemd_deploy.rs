//! The deployment as it ships (issue 14): the install script stages the units, the run spec
//! and the binaries into a folder (`configs/systemd/install.sh --staging ROOT`: the paths and
//! the CAN backend rewritten, nothing else), and every node of the HIL target is started
//! exactly as its unit's `ExecStart=` says — as the unit's `User=` (the `ddev` system user,
//! created when this test may), in its `WorkingDirectory=`, with its `Environment=`, under
//! `NOTIFY_SOCKET` and `WATCHDOG_USEC` from `WatchdogSec=`. It sees READY=1 from each node
//! within 2 s, Health from every node and CAN frames for 3 s of control (read by a probe that
//! runs as the same user), WATCHDOG=1 from each, and a clean stop on SIGTERM (STOPPING=1,
//! exit 0) within `TimeoutStopSec=`. systemd itself is never started.
//!
//! The targets: the vehicle's `ddev.target` starts no plant; `ddev-hil.target` adds it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::collections::BTreeMap;
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ddev_runtime::Sub;
use ddev_types::{CAN_BUS, CanFrame, Health, health_topic};

/// The stack's nodes, in start order (as their units' `After=` puts them).
const NODES: [&str; 7] = {
    let p = ddev_types::NodeId::PROCESSES;
    [
        p[0].name(),
        p[1].name(),
        p[2].name(),
        p[3].name(),
        p[4].name(),
        p[5].name(),
        p[6].name(),
    ]
};

/// `key=value` lines of a unit's `[Service]` section (repeated keys: the last).
fn unit(path: &Path) -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

fn wants(target: &Path) -> Vec<String> {
    unit(target)["Wants"]
        .split_whitespace()
        .map(str::to_string)
        .collect()
}

#[test]
fn the_vehicle_target_starts_no_plant_and_the_hil_target_adds_it() {
    // the vehicle computer's units: the stack with its GNSS ingest, no emulator
    let dir = common::root().join("configs/systemd");
    let vehicle = wants(&dir.join("ddev.target"));
    for n in [
        "can-bridge",
        "allocator",
        "dyc",
        "ampc",
        "estimator",
        "gnss",
    ] {
        assert!(
            vehicle.contains(&format!("ddev-{n}.service")),
            "{vehicle:?}"
        );
    }
    assert!(
        !vehicle.iter().any(|u| u.contains("plant")),
        "the vehicle target starts the simulator: {vehicle:?}"
    );
    assert!(
        !vehicle.iter().any(|u| u.contains("recorder")),
        "the recorder is off on the vehicle unless enabled: {vehicle:?}"
    );
    let hil = wants(&dir.join("ddev-hil.target"));
    assert_eq!(
        hil,
        ["ddev.target", "ddev-plant.service", "ddev-recorder.service"]
    );
    let recorder = unit(&dir.join("ddev-recorder.service"));
    assert_eq!(recorder["PartOf"], "ddev.target");
    assert_eq!(
        recorder["WantedBy"], "ddev.target",
        "enabling it adds it to the vehicle"
    );
    let plant = unit(&dir.join("ddev-plant.service"));
    assert_eq!(plant["PartOf"], "ddev-hil.target");
    assert_eq!(plant["WantedBy"], "ddev-hil.target");
}

/// The folder of the node binaries (beside `ddev`), brought up to date: `cargo test` builds
/// only the binaries of the package under test, and a stale `ddev-<node>` would test old code.
fn binaries() -> PathBuf {
    let dir = common::workspace_artifacts().join("debug");
    for n in NODES {
        assert!(
            dir.join(format!("ddev-{n}")).is_file(),
            "ddev-{n} in {}",
            dir.display()
        );
    }
    dir
}

/// Whether the test may act as the units' user: root, with `ddev` existing or creatable.
fn ddev_user() -> bool {
    // SAFETY: getuid(2) has no preconditions.
    if unsafe { libc::getuid() } != 0 {
        return false;
    }
    let exists = || {
        Command::new("id")
            .arg("ddev")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !exists() {
        // as configs/systemd/ddev.sysusers.conf: one static system user
        let _ = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--home-dir",
                "/var/lib/ddev",
            ])
            .args(["--shell", "/usr/sbin/nologin", "ddev"])
            .output();
    }
    exists() && Command::new("setpriv").arg("--version").output().is_ok()
}

/// A command run as the units' user (or as we are, when we may not).
fn as_user(as_ddev: bool, program: &str) -> Command {
    if as_ddev {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=ddev", "--regid=ddev", "--init-groups", "--"])
            .arg(program);
        c
    } else {
        Command::new(program)
    }
}

struct Started {
    name: &'static str,
    child: Child,
    messages: Arc<Mutex<Vec<(Instant, String)>>>,
    started: Instant,
    stop_timeout: Duration,
}

/// A test that fails part-way leaves no unit's process behind.
impl Drop for Started {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn listen(socket: UnixDatagram, into: Arc<Mutex<Vec<(Instant, String)>>>) {
    std::thread::spawn(move || {
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let mut buf = [0u8; 1024];
        loop {
            match socket.recv(&mut buf) {
                Ok(n) => into
                    .lock()
                    .unwrap()
                    .push((Instant::now(), String::from_utf8_lossy(&buf[..n]).into())),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(_) => return,
            }
            if Arc::strong_count(&into) == 1 {
                return;
            }
        }
    });
}

fn seconds(v: &str) -> Duration {
    match v.strip_suffix("ms") {
        Some(ms) => Duration::from_millis(ms.parse().unwrap()),
        None => Duration::from_secs_f64(v.trim_end_matches('s').parse().unwrap()),
    }
}

#[test]
fn every_unit_runs_as_shipped_ready_healthy_and_stops_cleanly() {
    if std::env::var("DDEV_PROBE").is_ok() {
        return; // the probe below
    }
    let bin = binaries();
    let root = std::env::temp_dir().join(format!("ddev-stage-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let as_ddev = ddev_user();
    // the one documented step: stage the install
    let o = Command::new(common::root().join("configs/systemd/install.sh"))
        .arg("--staging")
        .arg(&root)
        .env("BIN", &bin)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "install.sh --staging: {}",
        common::text(&o)
    );
    let spec_text = std::fs::read_to_string(root.join("etc/ddev/run.toml")).unwrap();
    let spec: ddev_stack::RunSpec = toml::from_str(&spec_text).unwrap();
    assert_eq!(spec.ticks, None, "the shipped spec runs until stopped");
    assert_eq!(
        spec.topology.can.backend,
        ddev_stack::spec::CanBackend::Virtual
    );
    let notify_dir = root.join("notify");
    std::fs::create_dir_all(&notify_dir).unwrap();
    std::fs::set_permissions(&notify_dir, std::fs::Permissions::from_mode(0o755)).unwrap();

    // the recorder first (it records from the first tick), once as shipped and once more with
    // small disk limits (its ExecStart= line plus overrides), then the nodes
    let small = root.join("var/lib/ddev/small");
    let small_limits = ["--max-file-mib", "0.2", "--max-total-mib", "0.8"];
    let mut launches: Vec<(&'static str, &str, Vec<String>)> = vec![
        ("recorder", "recorder", Vec::new()),
        ("recorder-small", "recorder", {
            let mut a = vec!["--out".to_string(), small.display().to_string()];
            a.extend(small_limits.map(String::from));
            a
        }),
    ];
    launches.extend(NODES.map(|n| (n, n, Vec::new())));
    let mut nodes: Vec<Started> = Vec::new();
    for (name, unit_name, extra) in launches {
        let u = unit(&root.join(format!("usr/lib/systemd/system/ddev-{unit_name}.service")));
        assert_eq!(u["Type"], "notify");
        assert_eq!(u["User"], "ddev");
        let mut exec: Vec<&str> = u["ExecStart"].split_whitespace().collect();
        let program = match unit_name {
            "recorder" => "/usr/bin/ddev".to_string(),
            n => format!("/usr/bin/ddev-{n}"),
        };
        assert!(
            exec[0].ends_with(&program),
            "ExecStart= runs the node's own binary: {exec:?}"
        );
        exec.extend(extra.iter().map(String::as_str));
        let sock_path = notify_dir.join(format!("{name}.sock"));
        let socket = UnixDatagram::bind(&sock_path).unwrap();
        std::fs::set_permissions(&sock_path, std::fs::Permissions::from_mode(0o777)).unwrap();
        let messages: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
        listen(socket, messages.clone());
        let mut c = as_user(as_ddev, exec[0]);
        c.args(&exec[1..])
            .current_dir(&u["WorkingDirectory"])
            .env("NOTIFY_SOCKET", &sock_path)
            .env(
                "WATCHDOG_USEC",
                seconds(&u["WatchdogSec"]).as_micros().to_string(),
            )
            .stdout(Stdio::null())
            .stderr(Stdio::from(
                std::fs::File::create(root.join(format!("{name}.stderr"))).unwrap(),
            ));
        for kv in u
            .get("Environment")
            .iter()
            .flat_map(|e| e.split_whitespace())
        {
            let (k, v) = kv.split_once('=').unwrap();
            c.env(k, v);
        }
        let started = Instant::now();
        let child = c.spawn().unwrap();
        let n = Started {
            name,
            child,
            messages,
            started,
            stop_timeout: seconds(&u["TimeoutStopSec"]),
        };
        // READY=1 within 2 s, before the next unit starts (After=)
        let ready = loop {
            let got = n
                .messages
                .lock()
                .unwrap()
                .iter()
                .find(|(_, m)| m.contains("READY=1"))
                .map(|(t, _)| *t);
            if let Some(t) = got {
                break t;
            }
            let stderr =
                std::fs::read_to_string(root.join(format!("{name}.stderr"))).unwrap_or_default();
            assert!(
                n.started.elapsed() < Duration::from_secs(2),
                "ddev-{name}: no READY=1 within 2 s: {stderr}"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        assert!(ready.duration_since(n.started) < Duration::from_secs(2));
        nodes.push(n);
    }

    // 3 s of control, watched by a probe that runs as the nodes' user
    let probe = as_user(as_ddev, std::env::current_exe().unwrap().to_str().unwrap())
        .args(["--exact", "probe_the_staged_stack", "--nocapture"])
        .env("DDEV_PROBE", &root)
        .output()
        .unwrap();
    let probe_text = common::text(&probe);
    assert!(probe.status.success(), "{probe_text}");
    for name in NODES {
        let line = probe_text
            .lines()
            .find(|l| l.starts_with(&format!("HEALTH {name} ")))
            .unwrap_or_else(|| panic!("no health line for {name}: {probe_text}"));
        let samples: u64 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
        assert!(
            samples >= 200,
            "{name}: {samples} Health samples in 3 s: {probe_text}"
        );
    }
    let frames: u64 = probe_text
        .lines()
        .find_map(|l| l.strip_prefix("FRAMES "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(frames >= 5 * 250, "{frames} CAN frames in 3 s");

    // every node pinged the watchdog; then SIGTERM, as systemd stops a unit
    for n in nodes.iter_mut().rev() {
        let pings = n
            .messages
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, m)| m.contains("WATCHDOG=1"))
            .count();
        assert!(pings >= 3, "ddev-{}: {pings} watchdog pings", n.name);
        // SAFETY: kill(2) on our child.
        unsafe { libc::kill(n.child.id() as i32, libc::SIGTERM) };
        let asked = Instant::now();
        let status = loop {
            if let Some(s) = n.child.try_wait().unwrap() {
                break s;
            }
            if asked.elapsed() > n.stop_timeout {
                n.child.kill().ok();
                panic!("ddev-{} did not stop within TimeoutStopSec", n.name);
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let stderr =
            std::fs::read_to_string(root.join(format!("{}.stderr", n.name))).unwrap_or_default();
        assert!(status.success(), "ddev-{}: {status}: {stderr}", n.name);
        assert!(
            n.messages
                .lock()
                .unwrap()
                .iter()
                .any(|(_, m)| m.contains("STOPPING=1")),
            "ddev-{}: no STOPPING=1",
            n.name
        );
    }
    // the nodes' files are the ddev user's
    if as_ddev {
        let owner = Command::new("stat")
            .args(["-c", "%U"])
            .arg(root.join("var/lib/ddev/plant_trace.csv"))
            .output()
            .unwrap();
        assert_eq!(String::from_utf8_lossy(&owner.stdout).trim(), "ddev");
    }
    recordings_are_whole_and_within_their_limits(&root, &small);
    // every node stopped cleanly: nothing of the prefix is left, in /dev/shm or the units'
    // iceoryx2 folder
    let left = left_of(&spec);
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&root);
}

/// Files of the spec's prefix in /dev/shm and in its iceoryx2 folder (and its node and
/// service folders).
fn left_of(spec: &ddev_stack::RunSpec) -> Vec<String> {
    let root = spec.iceoryx2_root.clone().unwrap();
    let mut dirs = vec![
        PathBuf::from("/dev/shm"),
        root.join("nodes"),
        root.join("services"),
        root,
    ];
    dirs.extend(
        std::fs::read_dir(&dirs[1])
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path()),
    );
    dirs.iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with(&spec.prefix))
        .collect()
}

/// A unit stopped while it waits for its readers (the plant for the controllers, the AMPC
/// for the DYC: a stack coming up, or going down around it) stops as every stop does: exit 0,
/// STOPPING=1, and nothing of the prefix left.
#[test]
fn a_unit_stopped_while_it_waits_for_its_readers_stops_cleanly() {
    let bin = binaries();
    let root = std::env::temp_dir().join(format!("ddev-stage-wait-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let as_ddev = ddev_user();
    let o = Command::new(common::root().join("configs/systemd/install.sh"))
        .arg("--staging")
        .arg(&root)
        .env("BIN", &bin)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "install.sh --staging: {}",
        common::text(&o)
    );
    let spec: ddev_stack::RunSpec =
        toml::from_str(&std::fs::read_to_string(root.join("etc/ddev/run.toml")).unwrap()).unwrap();
    let notify_dir = root.join("notify");
    std::fs::create_dir_all(&notify_dir).unwrap();
    std::fs::set_permissions(&notify_dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    for name in ["plant", "ampc"] {
        let u = unit(&root.join(format!("usr/lib/systemd/system/ddev-{name}.service")));
        let exec: Vec<&str> = u["ExecStart"].split_whitespace().collect();
        let sock_path = notify_dir.join(format!("{name}.sock"));
        let socket = UnixDatagram::bind(&sock_path).unwrap();
        std::fs::set_permissions(&sock_path, std::fs::Permissions::from_mode(0o777)).unwrap();
        let messages: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
        listen(socket, messages.clone());
        let child = as_user(as_ddev, exec[0])
            .args(&exec[1..])
            .current_dir(&u["WorkingDirectory"])
            .env("NOTIFY_SOCKET", &sock_path)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while !messages
            .lock()
            .unwrap()
            .iter()
            .any(|(_, m)| m.contains("READY=1"))
        {
            assert!(
                started.elapsed() < Duration::from_secs(5),
                "ddev-{name}: no READY=1"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        // it now waits (up to 10 s) for readers that never come
        std::thread::sleep(Duration::from_millis(300));
        // SAFETY: kill(2) on our child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let o = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let stopping = messages
            .lock()
            .unwrap()
            .iter()
            .any(|(_, m)| m.contains("STOPPING=1"));
        let left = left_of(&spec);
        eprintln!(
            "REPORT SIGTERM while waiting for readers: ddev-{name} {}; STOPPING=1 {stopping}; left {left:?}",
            o.status
        );
        assert!(o.status.success(), "ddev-{name}: {}: {stderr}", o.status);
        assert!(stopping, "ddev-{name}: no STOPPING=1");
        assert!(left.is_empty(), "ddev-{name} left {left:?}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The recordings of a folder (ours by name), oldest first.
fn recordings(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    files
}

/// Per topic, the `header.seq` of each message of an MCAP file (read with the `mcap` crate,
/// which also checks the summary and index a clean stop writes).
fn seqs_per_topic(path: &Path) -> BTreeMap<String, Vec<u64>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap();
    assert!(
        summary.is_some(),
        "{}: no summary (not closed)",
        path.display()
    );
    let names: Vec<String> = summary
        .unwrap()
        .attachment_indexes
        .iter()
        .map(|a| a.name.clone())
        .collect();
    assert!(
        names.iter().any(|n| n == "run.toml"),
        "{}: the run spec is attached by its role: {names:?}",
        path.display()
    );
    let mut out: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let seq = json["header"]["seq"].as_u64().or(json["tick"].as_u64());
        out.entry(m.channel.topic.clone())
            .or_default()
            .push(seq.unwrap_or(0));
    }
    out
}

/// The shipped recorder left one whole file with every topic of the HIL stack; the one with
/// small limits rotated, deleted its oldest files to stay within its total and lost no tick
/// at a rotation.
fn recordings_are_whole_and_within_their_limits(root: &Path, small: &Path) {
    use ddev_types::{
        CAN_FEEDBACK, CHASSIS_DEMAND, ESTIMATED_STATE, STEERING_CMD, VEHICLE_STATE,
        WHEEL_TORQUE_CMD,
    };
    let files = recordings(&root.join("var/lib/ddev/recordings"));
    assert_eq!(files.len(), 1, "{files:?}");
    let topics = seqs_per_topic(&files[0]);
    let mut expected: Vec<String> = [
        VEHICLE_STATE.info(),
        ESTIMATED_STATE.info(),
        STEERING_CMD.info(),
        CHASSIS_DEMAND.info(),
        WHEEL_TORQUE_CMD.info(),
    ]
    .iter()
    .map(|t| t.name.to_string())
    .collect();
    expected.extend(NODES.map(|n| health_topic(n).unwrap().name.to_string()));
    expected.push("ddev/latency".into());
    for t in &expected {
        let n = topics.get(t).map_or(0, Vec::len);
        assert!(
            n >= 250,
            "{t}: {n} messages in 3 s of control: {:?}",
            topics.keys()
        );
    }
    for bus in [CAN_BUS.name, CAN_FEEDBACK.name] {
        let n = topics.get(bus).map_or(0, Vec::len);
        assert!(n >= 1250, "{bus}: {n} frames");
    }

    let files = recordings(small);
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let last: u32 = names.last().unwrap()[16..22].parse().unwrap();
    assert!(last >= 3, "rotated past 0.2 MiB: {names:?}");
    assert!(
        !names[0].ends_with("-000000.mcap"),
        "the oldest deleted: {names:?}"
    );
    let total: u64 = files.iter().map(|f| f.metadata().unwrap().len()).sum();
    // the total as begun within 0.8 MiB; the last file may exceed 0.2 MiB by a chunk and its
    // attachments and index
    assert!(total <= 838_860 + 65_536, "{total} bytes in {names:?}");
    let mut seqs: Vec<u64> = Vec::new();
    for f in &files {
        // (the last file may hold no state: it can be begun after the plant stopped)
        seqs.extend(
            seqs_per_topic(f)
                .remove(VEHICLE_STATE.name)
                .unwrap_or_default(),
        );
    }
    assert!(seqs.len() > 20, "{seqs:?}");
    for w in seqs.windows(2) {
        assert_eq!(w[1], w[0] + 1, "a state lost between files {names:?}");
    }
    let stderr = std::fs::read_to_string(root.join("recorder-small.stderr")).unwrap();
    assert!(
        stderr.contains(" deleted to stay within 0.8 MiB"),
        "{stderr}"
    );
}

/// Run by the test above as the nodes' user: 3 s of every node's Health and the bus.
#[test]
fn probe_the_staged_stack() {
    let Ok(root) = std::env::var("DDEV_PROBE") else {
        return;
    };
    let spec: ddev_stack::RunSpec = toml::from_str(
        &std::fs::read_to_string(Path::new(&root).join("etc/ddev/run.toml")).unwrap(),
    )
    .unwrap();
    ddev_runtime::ports::set_root_path(spec.iceoryx2_root.as_ref().unwrap());
    let node = spec.node("probe").unwrap();
    let health: Vec<(&str, Sub<Health>)> = NODES
        .iter()
        .map(|n| {
            let topic = health_topic(n).unwrap();
            (*n, Sub::<Health>::open_buffered(&node, &topic, 64).unwrap())
        })
        .collect();
    let bus = Sub::<CanFrame>::open_buffered(&node, &CAN_BUS, 64).unwrap();
    let mut samples = [0u64; NODES.len()];
    let mut alive = [0u64; NODES.len()];
    let mut frames = 0u64;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        for (i, (_, sub)) in health.iter().enumerate() {
            sub.drain(|h| {
                samples[i] += 1;
                alive[i] = h.alive_counter;
            })
            .unwrap();
        }
        frames += bus.drain(|_| {}).unwrap() as u64;
        std::thread::sleep(Duration::from_millis(5));
    }
    for (i, (name, _)) in health.iter().enumerate() {
        println!("HEALTH {name} {} alive {}", samples[i], alive[i]);
    }
    println!("FRAMES {frames}");
}
