//! Every lockstep output of `ddev sim`, `ddev run` and `ddev compare` is held by a hash
//! (`tests/data/golden_outputs.txt`): a refactor that changes one byte of a CSV, a CAN log or
//! a report fails here and names the file. The hashes were taken from the binary before the
//! structure redesign (issue 15, commit e42b0fa); after an intended change of behaviour,
//! `DDEV_BLESS=1 cargo test -p ddev --test golden_outputs` writes them anew (say why in the
//! commit). Per-cycle timing files (`cycles/`) are wall-clock and not held.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// FNV-1a, 64 bit: enough to tell one byte's change, no dependency.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn ddev(args: &[&str], out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .arg("--out")
        .arg(out)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "ddev {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every held file below `dir`, by its path relative to `base`.
fn collect(base: &Path, dir: &Path, into: &mut BTreeMap<String, u64>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if p.is_dir() {
            if name != "cycles" {
                collect(base, &p, into);
            }
        } else if name.ends_with(".csv") || name.ends_with(".md") || name == "can.log" {
            let rel = p.strip_prefix(base).unwrap().to_string_lossy().to_string();
            into.insert(rel, fnv1a(&std::fs::read(&p).unwrap()));
        }
    }
}

const EXPERIMENTS: [&str; 9] = [
    "tab2",
    "tab3",
    "tab4",
    "tab5",
    "motor_fault",
    "tab5_estimator",
    "sweep_np",
    "sweep_q_y",
    "sweep_r_delta",
];

#[test]
fn lockstep_outputs_are_byte_identical_to_the_held_hashes() {
    let out: PathBuf = std::env::temp_dir().join(format!("ddev-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    ddev(&["sim", "--dyc"], &out.join("sim_dyc"));
    ddev(&["sim"], &out.join("sim"));
    ddev(&["run", "--dyc"], &out.join("run_dyc"));
    ddev(
        &["run", "--dyc", "--state", "estimator"],
        &out.join("run_est"),
    );
    for e in EXPERIMENTS {
        let exp = format!("configs/experiments/{e}.toml");
        ddev(&["compare", &exp], &out.join(format!("cmp_{e}")));
    }
    let mut got = BTreeMap::new();
    collect(&out, &out, &mut got);
    let held_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/golden_outputs.txt");
    let text: String = got
        .iter()
        .map(|(f, h)| format!("{h:016x}  {f}\n"))
        .collect();
    if std::env::var_os("DDEV_BLESS").is_some() {
        std::fs::write(&held_path, &text).unwrap();
    }
    let held: BTreeMap<String, u64> = std::fs::read_to_string(&held_path)
        .unwrap()
        .lines()
        .map(|l| {
            let (h, f) = l.split_once("  ").unwrap();
            (f.to_string(), u64::from_str_radix(h, 16).unwrap())
        })
        .collect();
    // each file once, whether held, produced, or both
    let differ: std::collections::BTreeSet<&String> = held
        .keys()
        .chain(got.keys())
        .filter(|f| held.get(*f) != got.get(*f))
        .collect();
    println!(
        "REPORT golden outputs: {} files held, {} differ",
        held.len(),
        differ.len()
    );
    assert!(held.len() >= 57, "the held set lost files: {}", held.len());
    assert!(
        differ.is_empty(),
        "outputs changed: {differ:?} (kept in {})",
        out.display()
    );
    let _ = std::fs::remove_dir_all(&out);
}
