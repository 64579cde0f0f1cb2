//! `ddev open-loop` end to end: the binary, its CSV and its errors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::process::Command;

fn ddev(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .unwrap()
}

#[test]
fn the_embedded_default_runs_and_prints_a_summary() {
    let out = ddev(&["open-loop"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("step_steer_72kmh") && text.contains("r/delta"),
        "{text}"
    );
}

#[test]
fn the_csv_has_the_documented_columns_and_consistent_rows() {
    let dir = std::env::temp_dir().join(format!("ddev-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("out.csv");
    let out = ddev(&[
        "open-loop",
        "configs/scenarios/dlc_62kmh.toml",
        "--steer",
        "sine:0.02:0.5",
        "--torque",
        "const:30",
        "--duration",
        "2",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 31);
    // docs/open-loop.md documents every column
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/open-loop.md"
    ))
    .unwrap();
    for col in &header {
        let generic = ["_fl", "_fr", "_rl", "_rr"]
            .iter()
            .fold(col.to_string(), |c, w| c.replace(w, "_{fl,fr,rl,rr}"));
        let documented = doc.contains(&format!("`{col}`")) || doc.contains(&format!("`{generic}`"));
        assert!(documented, "docs/open-loop.md documents column {col}");
    }
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 201, "2 s every 10 ms, both ends");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, vx, beta, vy) = (col("t_s"), col("vx_mps"), col("beta_rad"), col("vy_mps"));
    for w in rows.windows(2) {
        assert!((w[1][t] - w[0][t] - 0.01).abs() < 1e-9);
    }
    for r in &rows {
        assert!((r[beta] - r[vy].atan2(r[vx])).abs() < 1e-12);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_one_error_line_and_a_failure_code() {
    let dir = std::env::temp_dir().join(format!("ddev-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nduration_s = 5.0\n[path]\nkind = \"straight\"\ny_m = 0.0\nlength_m = 100.0\n[speed]\nkind = \"constant\"\nspeed_kmh = 50.0\n[friction]\nkind = \"uniform\"\nmu = -1.0\n").unwrap();
    for (args, want) in [
        (
            vec!["open-loop", bad.to_str().unwrap()],
            "friction.mu = -1: allowed: (0, 1.5]",
        ),
        (vec!["open-loop", "--steer", "wobble:3"], "unknown kind"),
        (
            vec!["open-loop", "missing.toml"],
            "missing.toml: cannot read",
        ),
        (vec!["open-loop", "--duration=0"], "--duration 0: allowed"),
    ] {
        let out = ddev(&args);
        assert!(!out.status.success());
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with("error: ") && err.contains(want), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
