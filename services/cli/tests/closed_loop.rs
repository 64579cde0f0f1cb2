//! `ddev sim`, `ddev compare` and `ddev explain` end to end.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::path::PathBuf;
use std::process::Command;

fn ddev(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddev-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sim_prints_the_summary_and_writes_the_csv() {
    let dir = tmp("sim");
    let text = ddev(&[
        "sim",
        "configs/scenarios/dlc_62kmh.toml",
        "--controller",
        "ampc",
        "--dyc",
        "--out",
        dir.to_str().unwrap(),
    ]);
    for want in [
        "lateral error   RMS",
        "yaw-rate error RMS",
        "sideslip",
        "DYC active",
        "solver failures",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    let csv = std::fs::read_to_string(dir.join("dlc_62kmh_ampc_dyc.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "t_s",
        "lateral_error_m",
        "yaw_rate_ref_radps",
        "beta_rad",
        "np",
        "dyc_active",
        "mz_nm",
        "torque_rr_nm",
        "solver_status",
    ] {
        assert!(header.split(',').any(|h| h == col), "{col}");
    }
    assert_eq!(csv.lines().count(), 901, "9 s at 10 ms plus the header");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_writes_every_figure_and_the_report_identically_in_parallel_and_serial() {
    let (a, b) = (tmp("cmp-a"), tmp("cmp-b"));
    let text = ddev(&[
        "compare",
        "configs/experiments/tab4.toml",
        "--out",
        a.to_str().unwrap(),
    ]);
    assert!(text.contains("| ΔRMS ampc_dyc vs ampc (%) |"), "{text}");
    assert!(
        text.contains("(0.1577)"),
        "the paper's numbers beside ours: {text}"
    );
    ddev(&[
        "compare",
        "configs/experiments/tab4.toml",
        "--out",
        b.to_str().unwrap(),
        "--serial",
    ]);
    for fig in [
        "path.png",
        "lateral_error.png",
        "yaw_rate.png",
        "sideslip.png",
        "yaw_rate_error.png",
        "dyc_intervention.png",
        "ampc_np.png",
        "ampc_qy.png",
        "ampc_r.png",
        "front_wheel_angle.png",
        "wheel_torques.png",
        "yaw_moment.png",
        "speed.png",
        "beta_phase_plane.png",
        "wheel_torques_ltv_mpc_dyc.png",
    ] {
        let bytes = std::fs::read(a.join(fig)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
            "{fig}"
        );
        // and the same figure as SVG, with its text as text
        let svg = std::fs::read_to_string(a.join(fig).with_extension("svg")).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<text"), "{fig}");
    }
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("![Tracking path](path.png)") && report.contains("| ltv_mpc_dyc |"));
    for v in ["ltv_mpc", "ltv_mpc_dyc", "ampc", "ampc_dyc"] {
        let (x, y) = (
            std::fs::read(a.join(format!("{v}.csv"))).unwrap(),
            std::fs::read(b.join(format!("{v}.csv"))).unwrap(),
        );
        assert!(
            x == y,
            "{v}.csv: parallel and serial runs are byte-identical"
        );
    }
    std::fs::remove_dir_all(&a).ok();
    std::fs::remove_dir_all(&b).ok();
}

#[test]
fn explain_json_rebuilds_the_hessian_from_its_own_fields() {
    let dir = tmp("explain");
    let json = dir.join("e.json");
    let text = ddev(&[
        "explain",
        "ampc",
        "--scenario",
        "configs/scenarios/dlc_62kmh.toml",
        "--at",
        "s=40",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        text.contains("A(k) (eq. 11)") && text.contains("delta command"),
        "{text}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let p = &v["params"];
    let (np, nc) = (
        p["np"].as_u64().unwrap() as usize,
        p["nc"].as_u64().unwrap() as usize,
    );
    let (q_theta, q_y, r) = (
        p["q_theta"].as_f64().unwrap(),
        p["q_y"].as_f64().unwrap(),
        p["r_delta"].as_f64().unwrap(),
    );
    let theta = &v["linearisation"]["theta"];
    assert_eq!(theta.as_array().unwrap().len(), 2 * np);
    // H = ΘᵀQΘ + R from the documented fields equals the H the controller used
    for i in 0..nc {
        for j in 0..nc {
            let mut h = if i == j { r } else { 0.0 };
            for row in 0..2 * np {
                let w = if row % 2 == 0 { q_theta } else { q_y };
                h += w * theta[row][i].as_f64().unwrap() * theta[row][j].as_f64().unwrap();
            }
            let got = v["qp"]["h"][i][j].as_f64().unwrap();
            assert!(
                (got - h).abs() <= 1e-9 * h.abs().max(1.0),
                "H[{i}][{j}] {got} vs {h}"
            );
        }
    }
    assert_eq!(v["solution"]["delta_u_rad"].as_array().unwrap().len(), nc);
    assert_eq!(v["predicted_outputs"].as_array().unwrap().len(), np);
    assert!(v["state"]["x_m"].as_f64().unwrap() >= 39.0);
    std::fs::remove_dir_all(&dir).ok();
}

/// `ddev sim` on an ISO 3888 course scores its cones; `ddev limits` writes its table, CSV and
/// figure, and each limit it reports passes while the next speed fails (the bisection's
/// bracket), checked by `ddev sim` on a scenario written at those speeds.
#[test]
fn limits_finds_a_passing_speed_with_a_failing_one_above_it() {
    let text = ddev(&["sim", "configs/scenarios/iso3888_1_80kmh.toml", "--dyc"]);
    assert!(
        text.contains("cones") && text.contains("of 44 struck"),
        "{text}"
    );
    let dir = tmp("limits");
    let text = ddev(&[
        "limits",
        "--mu",
        "0.6",
        "--min-kmh",
        "30",
        "--max-kmh",
        "100",
        "--out",
        dir.to_str().unwrap(),
    ]);
    for want in [
        "ltv_mpc",
        "ltv_mpc_dyc",
        "ampc",
        "ampc_dyc",
        "ampc_mu",
        "ampc_mu_dyc",
        "ampc_dyc_steering_free",
        "ampc_dyc_steering_stuck",
        "mu = 0.6",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    for f in ["limits.md", "limits.csv", "limits.png"] {
        assert!(dir.join(f).metadata().unwrap().len() > 0, "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("limits.csv")).unwrap();
    let row = csv.lines().find(|l| l.starts_with("ampc_dyc,")).unwrap();
    let cells: Vec<&str> = row.split(',').collect();
    assert_eq!(cells[3], "highest_pass", "{row}");
    let limit: u32 = cells[2].parse().unwrap();
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/scenarios/iso3888_1_80kmh.toml"
    ))
    .unwrap();
    for (kmh, verdict) in [(limit, ": passed"), (limit + 1, ": failed")] {
        let scenario = dir.join(format!("iso_{kmh}.toml"));
        let text = base
            .replace("speed_kmh = 80.0", &format!("speed_kmh = {kmh}.0"))
            .replace("mu = 0.9", "mu = 0.6");
        std::fs::write(&scenario, text).unwrap();
        let out = ddev(&["sim", scenario.to_str().unwrap(), "--dyc"]);
        let line = out.lines().find(|l| l.contains("cones")).unwrap();
        assert!(line.ends_with(verdict), "{kmh} km/h: {line}");
    }
}

fn ddev_fails(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

/// The files of a folder, by name, with their bytes (the shard files left out).
fn outputs(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.to_string_lossy().contains(".shard-"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

/// A study in 3 shards merged writes the same files, byte for byte, as the study run whole;
/// a merge short of a shard is refused and names it.
#[test]
fn three_shards_merged_equal_the_unsharded_study() {
    let dir = tmp("shards");
    let (whole, parts, merged) = (dir.join("whole"), dir.join("parts"), dir.join("merged"));
    let limits = [
        "limits",
        "--mu",
        "0.6,0.9",
        "--min-kmh",
        "50",
        "--max-kmh",
        "70",
    ];
    let tune = [
        "tune-ampc",
        "--speeds",
        "40,62",
        "--np",
        "16,30",
        "--q-y",
        "4,100",
        "--r-delta",
        "1500",
        "--mu",
        "0.6,0.3",
    ];
    let run = |study: &[&str], out: &str, shard: Option<&str>| {
        let mut a: Vec<&str> = study.to_vec();
        a.extend(["--out", out]);
        if let Some(s) = shard {
            a.extend(["--shard", s]);
        }
        ddev(&a)
    };
    let p = |d: &std::path::Path, f: &str| d.join(f).to_string_lossy().into_owned();
    // limits: an output folder
    run(&limits, &p(&whole, "limits"), None);
    for s in ["0/3", "1/3", "2/3"] {
        let text = run(&limits, &p(&parts, "limits"), Some(s));
        // 8 controllers x 2 roads, round robin: 6, 5 and 5 bisections
        let n = if s == "0/3" { 6 } else { 5 };
        assert!(
            text.contains(&format!("shard {s}: {n} of 16 runs")),
            "{text}"
        );
    }
    let shards: Vec<String> = (0..3)
        .map(|i| p(&parts, &format!("limits/limits.shard-{i}-of-3.json")))
        .collect();
    let out = p(&merged, "limits");
    let mut merge = vec!["merge"];
    merge.extend(shards.iter().map(String::as_str));
    merge.extend(["--out", out.as_str()]);
    let text = ddev(&merge);
    assert!(text.contains("| ampc_dyc |"), "{text}");
    let want = outputs(&whole.join("limits"));
    assert_eq!(want.len(), 4, "limits.md, .csv, .png, .svg");
    assert_eq!(outputs(&merged.join("limits")), want);
    let e = ddev_fails(&["merge", &shards[0], &shards[2]]);
    assert!(e.contains("shards missing: 1/3"), "{e}");
    // tune-ampc: an output file
    run(&tune, &p(&whole, "tuned.toml"), None);
    for s in ["0/3", "1/3", "2/3"] {
        run(&tune, &p(&parts, "tuned.toml"), Some(s));
    }
    let shards: Vec<String> = (0..3)
        .map(|i| p(&parts, &format!("tune-ampc.shard-{i}-of-3.json")))
        .collect();
    let out = p(&merged, "tuned.toml");
    let mut merge = vec!["merge"];
    merge.extend(shards.iter().map(String::as_str));
    merge.extend(["--out", out.as_str()]);
    ddev(&merge);
    let read = |d: &std::path::Path| std::fs::read(d.join("tuned.toml")).unwrap();
    assert_eq!(read(&merged), read(&whole));
    // a table over speed and μ: the first road's rows, then the other road's
    let table = String::from_utf8(read(&whole)).unwrap();
    assert!(
        table.contains("mu = 0.6\npoints = [") && table.contains("[[schedule.roads]]\nmu = 0.3"),
        "{table}"
    );
    // compare: 7 variants with cones, the DYC and a failing steering (every column and
    // figure kind but the estimator's), CSVs included
    let compare = ["compare", "configs/experiments/steering_failure_iso.toml"];
    run(&compare, &p(&whole, "compare"), None);
    for s in ["0/3", "1/3", "2/3"] {
        let text = run(&compare, &p(&parts, "compare"), Some(s));
        assert!(text.contains(&format!("shard {s}: ")), "{text}");
    }
    let shards: Vec<String> = (0..3)
        .map(|i| p(&parts, &format!("compare/compare.shard-{i}-of-3.json")))
        .collect();
    let out = p(&merged, "compare");
    let mut merge = vec!["merge"];
    merge.extend(shards.iter().map(String::as_str));
    merge.extend(["--out", out.as_str()]);
    ddev(&merge);
    let want = outputs(&whole.join("compare"));
    assert!(
        want.len() > 7 + 1 + 3,
        "CSVs, report, figures: {}",
        want.len()
    );
    assert_eq!(outputs(&merged.join("compare")), want);
    // the shards wrote no CSV of their own: their rows are in their files
    assert_eq!(outputs(&parts.join("compare")).len(), 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// Shards written to three folders, as an array job's on node-local scratch, merge into the
/// same files, byte for byte, as the study run whole: `--out` says where a shard goes, not
/// what it runs. Without `ddev merge --out` the merge goes to the first shard's folder, and
/// says so.
#[test]
fn three_shards_from_three_folders_merged_equal_the_unsharded_study() {
    let dir = tmp("shard-folders");
    let (whole, merged) = (dir.join("whole"), dir.join("merged"));
    let nodes: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("node{i}"))).collect();
    let p = |d: &std::path::Path| d.to_string_lossy().into_owned();
    // the cheapest study of the one-folder test (7 variants on an ISO 3888-1 course, ~1 s)
    let exp = "configs/experiments/steering_failure_iso.toml";
    ddev(&["compare", exp, "--out", &p(&whole)]);
    let shards: Vec<String> = nodes
        .iter()
        .enumerate()
        .map(|(i, node)| {
            let s = format!("{i}/3");
            let text = ddev(&["compare", exp, "--out", &p(node), "--shard", &s]);
            assert!(text.contains(&format!("shard {s}: ")), "{text}");
            p(&node.join(format!("compare.shard-{i}-of-3.json")))
        })
        .collect();
    let want = outputs(&whole);
    assert!(
        want.len() > 7 + 1 + 3,
        "CSVs, report, figures: {}",
        want.len()
    );
    let mut merge = vec!["merge"];
    merge.extend(shards.iter().map(String::as_str));
    let out = p(&merged);
    let text = ddev(&[&merge[..], &["--out", out.as_str()]].concat());
    assert!(!text.contains("different places"), "{text}");
    assert_eq!(outputs(&merged), want);
    let text = ddev(&merge);
    let first = format!("the merge writes to the first's, {}", p(&nodes[0]));
    assert!(text.contains(&first), "{text}");
    assert_eq!(outputs(&nodes[0]), want);
    std::fs::remove_dir_all(&dir).ok();
}
