//! Config parsing under random damage (seeded, bounded, in `cargo test`): every
//! file under `configs/` of the kinds the stack reads, with random lines deleted, duplicated
//! or cut, random bytes changed and random values replaced by other TOML values, never
//! panics the loader, and every refusal is one line naming the file.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use std::path::Path;

use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_can::BridgeFile;
use ddev_dyc::DycConfig;
use ddev_plant::Scenario;
use ddev_stack::Topology;
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::{Validate, parse_toml};
use proptest::prelude::*;
use serde::de::DeserializeOwned;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 200,
        rng_seed: proptest::test_runner::RngSeed::Fixed(8),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// One damage to a config text.
#[derive(Debug, Clone)]
enum Edit {
    DeleteLine(usize),
    DuplicateLine(usize),
    CutLine(usize, usize),
    Byte(usize, u8),
    Value(usize, &'static str),
}

const VALUES: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "-1.0e308",
    "1e308",
    "0",
    "-0.0",
    "\"\"",
    "[]",
    "{}",
    "true",
    "18446744073709551615",
];

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        any::<usize>().prop_map(Edit::DeleteLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(l, c)| Edit::CutLine(l, c)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
        (any::<usize>(), prop::sample::select(&VALUES[..])).prop_map(|(l, v)| Edit::Value(l, v)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for e in edits {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match *e {
            Edit::DeleteLine(l) => {
                lines.remove(l % n);
            }
            Edit::DuplicateLine(l) => {
                let d = lines[l % n].clone();
                lines.insert(l % n, d);
            }
            Edit::CutLine(l, c) => {
                let s = &mut lines[l % n];
                let cut = s
                    .char_indices()
                    .map(|(i, _)| i)
                    .nth(c % (s.len() + 1))
                    .unwrap_or(s.len());
                s.truncate(cut);
            }
            Edit::Byte(i, b) => {
                let s = &mut lines[i % n];
                let mut bytes = s.clone().into_bytes();
                if !bytes.is_empty() {
                    let j = (i / n) % bytes.len();
                    bytes[j] = b;
                }
                *s = String::from_utf8_lossy(&bytes).into_owned();
            }
            Edit::Value(l, v) => {
                let s = &mut lines[l % n];
                if let Some((k, _)) = s.split_once('=') {
                    *s = format!("{k}= {v}");
                }
            }
        }
    }
    lines.join("\n")
}

/// Parse every damaged version of `file` as `T`: a panic fails the test; an error must be
/// one line that names the file.
fn survives<T: DeserializeOwned + Validate>(file: &str, edits: &[Edit]) {
    let text = std::fs::read_to_string(support::configs().join(file)).unwrap();
    let name = Path::new(file)
        .file_name()
        .unwrap()
        .to_string_lossy()
        .to_string();
    if let Err(e) = parse_toml::<T>(&apply(&text, edits), Path::new(&name)) {
        let msg = e.to_string();
        assert!(msg.starts_with(&name) && !msg.contains('\n'), "{msg:?}");
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn damaged_configs_never_panic_the_loaders(edits in prop::collection::vec(edit(), 1..6)) {
        survives::<VehicleParams>("vehicle/paper.toml", &edits);
        survives::<Scenario>("scenarios/iso3888_2_60kmh.toml", &edits);
        survives::<Scenario>("scenarios/dlc_72kmh.toml", &edits);
        survives::<MpcConfig>("controllers/ampc.toml", &edits);
        survives::<MpcConfig>("controllers/ltv_mpc_40kmh.toml", &edits);
        survives::<DycConfig>("controllers/dyc.toml", &edits);
        survives::<AllocatorConfig>("controllers/allocator.toml", &edits);
        survives::<ddev_estimator::EstimatorConfig>("controllers/estimator.toml", &edits);
        survives::<BridgeFile>("can/bridge.toml", &edits);
        survives::<Topology>("deploy/realtime.toml", &edits);
    }
}
