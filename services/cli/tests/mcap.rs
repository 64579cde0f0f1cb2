//! `ddev run` records every topic of the run to one MCAP file: read back with the `mcap`
//! crate (not our writer), every topic is there with its JSON Schema, one message per tick
//! on the per-tick topics, timestamps monotonic per topic, the messages equal to what the
//! CSV recorded, the configs attached and the run's identity as metadata.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;

use common::*;

/// Per topic: (schema name, schema encoding, message encoding, [(log time, JSON)]).
type Channels = BTreeMap<String, (String, String, String, Vec<(u64, serde_json::Value)>)>;

fn read_channels(bytes: &[u8]) -> Channels {
    let mut channels = Channels::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        let e = channels.entry(m.channel.topic.clone()).or_insert_with(|| {
            (
                schema.name.clone(),
                schema.encoding.clone(),
                m.channel.message_encoding.clone(),
                Vec::new(),
            )
        });
        e.3.push((m.log_time, serde_json::from_slice(&m.data).unwrap()));
    }
    channels
}

#[test]
fn a_lockstep_run_records_every_topic_with_its_schema_one_message_per_tick() {
    let (out, p) = (out_dir("mcap"), prefix("mcap"));
    let o = ddev_run(
        &["--dyc", "--duration", "2", "--state", "estimator"],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let path = out.join("dlc_72kmh_ampc_dyc.mcap");
    assert!(
        t.contains(&format!("mcap        {}", path.display())),
        "{t}"
    );
    let bytes = std::fs::read(&path).unwrap();
    let channels = read_channels(&bytes);
    let ticks = 200;
    // every control topic, the sensors, both CAN directions, the actuators, the checkpoint
    // and every process's Health, at one message per tick
    let per_tick = [
        ("ddev/plant/vehicle_state", "ddev.VehicleState.v4"),
        ("ddev/estimator/vehicle_state", "ddev.VehicleState.v4"),
        ("ddev/sensors/imu", "ddev.ImuSample.v1"),
        ("ddev/sensors/wheel_speed", "ddev.WheelSpeeds.v1"),
        ("ddev/sensors/steering", "ddev.SteeringAngle.v1"),
        ("ddev/ampc/steering_cmd", "ddev.SteeringCmd.v2"),
        ("ddev/ampc/debug", "ddev.AmpcDebug.v1"),
        ("ddev/dyc/chassis_demand", "ddev.ChassisDemand.v1"),
        ("ddev/allocator/wheel_torque_cmd", "ddev.WheelTorqueCmd.v1"),
        ("ddev/can/actuator_status", "ddev.ActuatorStatus.v1"),
        ("ddev/health/plant", "ddev.Health.v1"),
        ("ddev/health/estimator", "ddev.Health.v1"),
        ("ddev/health/ampc", "ddev.Health.v1"),
        ("ddev/health/dyc", "ddev.Health.v1"),
        ("ddev/health/allocator", "ddev.Health.v1"),
        ("ddev/health/can-bridge", "ddev.Health.v1"),
    ];
    for (topic, type_name) in per_tick {
        let (schema, schema_enc, enc, msgs) = channels
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} missing; have {:?}", channels.keys()));
        assert_eq!(
            (schema.as_str(), schema_enc.as_str(), enc.as_str()),
            (type_name, "jsonschema", "json"),
            "{topic}"
        );
        let seqs: Vec<u64> = msgs
            .iter()
            .map(|(_, j)| j["header"]["seq"].as_u64().unwrap())
            .collect();
        assert_eq!(
            seqs,
            (0..ticks).collect::<Vec<_>>(),
            "{topic}: one per tick"
        );
        // log time = the tick's simulated time: monotonic, 10 ms apart
        for (k, (time, _)) in msgs.iter().enumerate() {
            assert_eq!(*time, k as u64 * 10_000_000, "{topic}");
        }
    }
    // the plant's checkpoint after each tick: the state at the start of the next
    let checkpoints: Vec<u64> = channels["ddev/plant/checkpoint"]
        .3
        .iter()
        .map(|(_, j)| j["header"]["seq"].as_u64().unwrap())
        .collect();
    assert_eq!(checkpoints, (1..=ticks).collect::<Vec<_>>());
    assert_eq!(
        channels["ddev/plant/checkpoint"].0,
        "ddev.PlantCheckpoint.v1"
    );
    // the CAN frames: several per tick each way, in time order, each with its payload
    for topic in ["ddev/can/vehicle", "ddev/can/vehicle_fb"] {
        let msgs = &channels[topic].3;
        assert!(msgs.len() >= 2 * ticks as usize, "{topic}: {}", msgs.len());
        assert!(msgs.windows(2).all(|w| w[0].0 <= w[1].0), "{topic}");
        assert!(
            msgs.iter()
                .all(|(_, j)| j["data"].as_array().unwrap().len() == 8)
        );
    }
    assert_eq!(channels["ddev/can/vehicle"].3.len() % ticks as usize, 0);
    // the schema is the wire type's own: its properties are the JSON's fields
    let summary = mcap::Summary::read(&bytes).unwrap().expect("indexed");
    let state_schema = summary
        .schemas
        .values()
        .find(|s| s.name == "ddev.VehicleState.v4")
        .unwrap();
    let schema: serde_json::Value = serde_json::from_slice(&state_schema.data).unwrap();
    // written out in full (no `$ref`: the viewers' parser follows none)
    let state = &schema["properties"]["state"];
    assert_eq!(state["type"], "object", "{schema}");
    assert!(state["properties"].get("vx_mps").is_some(), "{schema}");
    let taken = common::a_viewer_takes_every_channel(&path);
    eprintln!("REPORT lockstep recording: a viewer takes all {taken} channels with messages");
    // the recorded commands are the ones the CSV holds (an independent writer of the same
    // ticks): δ of every tick, to the CSV's printed digits
    let csv = std::fs::read_to_string(out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    let mut rows = csv.lines();
    let head: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "delta_cmd_rad").unwrap();
    let steering = &channels["ddev/ampc/steering_cmd"].3;
    for (row, (_, m)) in rows.zip(steering) {
        let want = row.split(',').nth(col).unwrap();
        let got = format!("{:.6e}", m["delta_rad"].as_f64().unwrap());
        assert_eq!(got, want);
    }
    // the AMPC's debug message is its step's: the same horizon, weights and iterations as
    // its command, N_p predicted points beside N_p reference points, the first near the
    // reference (the vehicle starts on the path)
    let debug = &channels["ddev/ampc/debug"].3;
    for ((_, d), (_, c)) in debug.iter().zip(steering) {
        for f in ["np", "q_y", "r_delta", "iterations", "status", "slack"] {
            assert_eq!(d[f], c[f], "{f}: {d} vs {c}");
        }
        let np = d["np"].as_u64().unwrap() as usize;
        let y = d["predicted_y_m"].as_array().unwrap();
        assert_eq!(y.len(), 75);
        assert!(y[np..].iter().all(|v| v.as_f64() == Some(0.0)));
        assert!(d["step_ns"].as_u64().unwrap() > 0);
    }
    let d0 = &debug[0].1;
    let (y, y_ref) = (&d0["predicted_y_m"], &d0["reference_y_m"]);
    assert!(
        (y[0].as_f64().unwrap() - y_ref[0].as_f64().unwrap()).abs() < 0.05,
        "{d0}"
    );
    // the configs attached, the run's identity as metadata, chunks compressed
    let names: Vec<&str> = summary
        .attachment_indexes
        .iter()
        .map(|a| a.name.as_str())
        .collect();
    // named by their role, never by a path of the machine that ran it
    for role in [
        "run.toml",
        "scenario.toml",
        "mpc.toml",
        "dyc.toml",
        "allocator.toml",
    ] {
        assert!(names.contains(&role), "{role}: {names:?}");
    }
    assert!(names.iter().all(|n| !n.contains('/')), "{names:?}");
    assert!(
        summary
            .metadata_indexes
            .iter()
            .any(|m| m.name == "ddev.run")
    );
    assert!(summary.chunk_indexes.iter().all(|c| c.compression == "lz4"));
    assert!(leftovers(&p).is_empty());
    // the recording drives each controller node alone to the commands it recorded
    let replay_dir = out.join("replay");
    let replay = |node: &str, extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args(["replay", path.to_str().unwrap(), "--node", node, "--out"])
            .arg(&replay_dir)
            .args(extra)
            .current_dir(root())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    for (node, topic) in [
        ("estimator", "ddev/estimator/vehicle_state"),
        ("ampc", "ddev/ampc/steering_cmd"),
        ("dyc", "ddev/dyc/chassis_demand"),
        ("allocator", "ddev/allocator/wheel_torque_cmd"),
    ] {
        let t = replay(node, &[]);
        let line = t
            .lines()
            .find(|l| l.contains(topic))
            .unwrap_or_else(|| panic!("{t}"));
        assert!(
            line.contains("200 compared: 200 identical, 0 differ"),
            "{node}: {line}"
        );
    }
    // another tuning (the paper's AMPC table) steers otherwise, and the replay says by how much
    let t = replay(
        "ampc",
        &["--config", "mpc=configs/controllers/ampc_paper.toml"],
    );
    assert!(t.contains(" differ (largest |Δ| "), "{t}");
    assert!(!t.contains("200 identical"), "{t}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn no_mcap_writes_none_and_a_file_that_cannot_be_written_is_named_not_fatal_to_control() {
    let (out, p) = (out_dir("nomcap"), prefix("nomcap"));
    let o = ddev_run(&["--duration", "0.5", "--no-mcap"], &out, &p)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(!out.join("dlc_72kmh_ampc.mcap").exists());
    // the recording's path is a folder: the run ends, says which output is incomplete
    std::fs::create_dir_all(out.join("dlc_72kmh_ampc.mcap")).unwrap();
    let o = ddev_run(&["--duration", "0.5"], &out, &p).output().unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("mcap        INCOMPLETE"), "{t}");
    assert!(t.contains("recorded    50 ticks"), "{t}");
    std::fs::remove_dir_all(&out).ok();
}

/// `ddev sim --out` records beside its CSV what the in-process loop computed, on `ddev run`'s
/// channels and wire types: in lockstep (where the run equals the simulation) every message
/// of the shared channels equals the run's recording, field by field (the trace's clock
/// stamps aside), at the same times.
#[test]
fn ddev_sim_records_the_same_messages_as_a_lockstep_run() {
    let (out, p) = (out_dir("simmcap"), prefix("simmcap"));
    let o = ddev_run(&["--dyc"], &out.join("run"), &p).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let sim_out = out.join("sim");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["sim", "--dyc", "--out"])
        .arg(&sim_out)
        .current_dir(root())
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("dlc_72kmh_ampc_dyc.mcap (4000 messages on 5 topics"),
        "{t}"
    );
    assert_eq!(
        common::a_viewer_takes_every_channel(&sim_out.join("dlc_72kmh_ampc_dyc.mcap")),
        5
    );
    let read = |p: std::path::PathBuf| read_channels(&std::fs::read(p).unwrap());
    let run = read(out.join("run/dlc_72kmh_ampc_dyc.mcap"));
    let sim = read(sim_out.join("dlc_72kmh_ampc_dyc.mcap"));
    let strip = |mut v: serde_json::Value| {
        if let Some(h) = v.get_mut("header").and_then(|h| h.as_object_mut()) {
            h.remove("trace");
        }
        v
    };
    for topic in [
        "ddev/plant/vehicle_state",
        "ddev/ampc/steering_cmd",
        "ddev/dyc/chassis_demand",
        "ddev/allocator/wheel_torque_cmd",
        "ddev/tracking",
    ] {
        let (r, s) = (&run[topic], &sim[topic]);
        assert_eq!((&r.0, &r.1, &r.2), (&s.0, &s.1, &s.2), "{topic}: schema");
        assert_eq!(s.3.len(), 800, "{topic}");
        assert_eq!(r.3.len(), s.3.len(), "{topic}");
        for ((tr, mr), (ts, ms)) in r.3.iter().zip(&s.3) {
            assert_eq!(tr, ts, "{topic}: log time");
            assert_eq!(strip(mr.clone()), strip(ms.clone()), "{topic} at {tr} ns");
        }
    }
    // no CAN, sensors or Health: those exist only between processes
    assert!(!sim.contains_key("ddev/can/vehicle"));
    // --no-mcap: the CSV only
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["sim", "--no-mcap", "--out"])
        .arg(out.join("bare"))
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("bare/dlc_72kmh_ampc.csv").exists());
    assert!(!out.join("bare/dlc_72kmh_ampc.mcap").exists());
    assert!(leftovers(&p).is_empty());
    std::fs::remove_dir_all(&out).ok();
}

/// A realtime recording replays at its recorded pace (`--rate` faster): the DYC, driven by
/// the recorded drive, publishes what the recorded DYC did (its inputs are the recording's).
/// The recorded DYC is made to fall behind (25 ms of work every 50 ticks: it then acts on
/// the newest steering command and skips one); the replay skips those ticks as it did, else
/// its speed controller's integral would step once more and every later tick differ.
#[test]
fn a_realtime_recording_replays_at_its_pace() {
    let (out, p) = (out_dir("rtreplay"), prefix("rtreplay"));
    let o = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "2",
            "--inject-delay",
            "dyc=25@every50",
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let file = out.join("dlc_72kmh_ampc_dyc.mcap");
    let channels = common::a_viewer_takes_every_channel(&file);
    eprintln!("REPORT realtime recording: a viewer takes all {channels} channels with messages");
    let replay = |rate: &str| {
        let start = std::time::Instant::now();
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args([
                "replay",
                file.to_str().unwrap(),
                "--node",
                "dyc",
                "--rate",
                rate,
            ])
            .current_dir(&out)
            .output()
            .unwrap();
        (text(&o), o.status.success(), start.elapsed().as_secs_f64())
    };
    for (rate, at_least_s) in [("1", 1.5), ("4", 0.3)] {
        let (t, ok, wall) = replay(rate);
        assert!(ok, "{t}");
        assert!(t.contains("→ dyc (realtime,"), "{t}");
        let line = t
            .lines()
            .find(|l| l.contains("ddev/dyc/chassis_demand"))
            .unwrap();
        let compared: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        // in real time a tick whose output comes more than 1 s late is not compared (a
        // loaded machine: 2 cores, the test's other runs beside it); most must be
        assert!(compared >= 150, "--rate {rate}: {line}\n{t}");
        assert!(line.contains(" 0 differ"), "{line}");
        let skipped = t
            .lines()
            .find(|l| l.trim_start().starts_with("skipped"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok());
        assert!(skipped.is_some_and(|n| n >= 1), "--rate {rate}: {t}");
        // the recorded pace: 2 s of drive take about 2 s (a quarter at --rate 4)
        assert!(wall >= at_least_s, "--rate {rate}: {wall} s");
    }
    assert!(leftovers(&p).is_empty());
    std::fs::remove_dir_all(&out).ok();
}

/// `kill -9` of the whole run 3 s into a realtime run (supervisor and nodes: nobody closes the
/// file): the recording has no footer, summary or index. It loses at most the last 100 ms
/// (every writer wake closes a chunk): its last state is within 10 ticks of the plant's
/// trace. `ddev echo`/`hz --mcap` and `ddev replay` read it as it is; `ddev recover` writes a
/// finished, indexed copy that Foxglove's own Python `mcap` reader reads through its index,
/// every message of every channel decoded, the run's files attached by their role.
#[test]
fn a_killed_runs_recording_is_read_and_recovered() {
    use std::os::unix::process::CommandExt;
    let (out, p) = (out_dir("killedmcap"), prefix("killedmcap"));
    let mut run = ddev_run(
        &["configs/deploy/realtime.toml", "--dyc", "--duration", "20"],
        &out,
        &p,
    )
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::null())
    .process_group(0)
    .spawn()
    .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(3000));
    // SAFETY: kill(2) of the process group of the child we spawned.
    unsafe { libc::kill(-(run.id() as i32), libc::SIGKILL) };
    run.wait().unwrap();
    let file = out.join("dlc_72kmh_ampc_dyc.mcap");
    let ddev = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args(args)
            .current_dir(&out)
            .output()
            .unwrap()
    };
    let f = file.to_str().unwrap();
    let py = |path: &str| {
        std::process::Command::new(common::python())
            .arg(common::root().join("services/cli/tests/tools/mcap_counts.py"))
            .arg(path)
            .output()
            .unwrap()
    };
    let before = py(f);
    assert!(
        !before.status.success(),
        "the unfinished file has no index: {}",
        text(&before)
    );
    // echo and hz read it up to its cut
    let o = ddev(&[
        "echo",
        "ddev/plant/vehicle_state",
        "--mcap",
        f,
        "--fields",
        "header.seq",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let seqs: Vec<u64> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v["header.seq"].as_u64())
        .collect();
    assert!(seqs.len() > 200, "{} states before the kill", seqs.len());
    let last = *seqs.last().unwrap();
    let trace = std::fs::read_to_string(out.join("plant_trace.csv")).unwrap();
    let traced = trace.lines().count().saturating_sub(1) as u64;
    eprintln!(
        "REPORT killed run's recording: {} states, the last tick {last}; the plant's trace {traced} rows; {}",
        seqs.len(),
        String::from_utf8_lossy(&o.stderr).trim()
    );
    assert!(
        last + 10 >= traced,
        "the recording lost more than 100 ms: last state {last}, plant trace {traced} rows"
    );
    let o = ddev(&[
        "hz",
        "ddev/plant/vehicle_state",
        "--mcap",
        f,
        "--window",
        "1",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let hz = String::from_utf8_lossy(&o.stdout);
    assert!(
        hz.lines().next().is_some_and(|l| l.contains(" Hz ")),
        "{hz}"
    );
    // a run on the plant's state recorded no sensor topics: the estimator is refused up front
    let o = ddev(&["replay", f, "--node", "estimator"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("takes a recording of `ddev run --state estimator`"),
        "{}",
        text(&o)
    );
    let o = ddev(&["replay", f, "--node", "allocator", "--rate", "4"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("recording   ") && t.contains("unfinished"),
        "{t}"
    );
    // the finished copy, through the outside reader's index
    let o = ddev(&["recover", f]);
    assert!(o.status.success(), "{}", text(&o));
    eprintln!("REPORT ddev recover: {}", text(&o).trim());
    let copy = out.join("dlc_72kmh_ampc_dyc.recovered.mcap");
    let after = py(copy.to_str().unwrap());
    assert!(after.status.success(), "{}", text(&after));
    let v: serde_json::Value = serde_json::from_slice(&after.stdout).unwrap();
    let states = v["messages"]["ddev/plant/vehicle_state"]
        .as_u64()
        .unwrap_or(0);
    assert_eq!(states, seqs.len() as u64, "{v}");
    for role in [
        "run.toml",
        "scenario.toml",
        "mpc.toml",
        "dyc.toml",
        "allocator.toml",
    ] {
        assert!(
            v["attachments"]
                .as_array()
                .unwrap()
                .iter()
                .any(|a| a == role),
            "{role} attached: {v}"
        );
    }
    assert!(
        v["metadata"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m == "ddev.run"),
        "{v}"
    );
    common::sweep(&p);
    std::fs::remove_dir_all(&out).ok();
}
