//! The workspace's architecture invariants, read from `cargo metadata`: which crate may
//! depend on which. A node process links only what its stage needs, so a controller, the
//! plant or the closed-loop simulation never rides along into a process by accident, and
//! the shared runtime stays below every service.
//!
//! Each test states one invariant and, when it fails, names the crates that break it.
//! "Links" means a normal or build dependency, directly or through other crates of the
//! workspace (what ends up in the binary); dev-dependencies only build tests.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// One package of the workspace: its folder (relative to the workspace root) and its
/// dependencies by package name, each with its kind (`None` normal, "dev", "build").
struct Package {
    dir: PathBuf,
    deps: Vec<(String, Option<String>)>,
}

/// The workspace's packages by name.
struct Workspace(BTreeMap<String, Package>);

impl Workspace {
    /// `cargo metadata --no-deps` of the workspace this test belongs to.
    fn read() -> Self {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let out = Command::new(cargo)
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo metadata runs");
        assert!(
            out.status.success(),
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
        let root = PathBuf::from(m["workspace_root"].as_str().expect("workspace_root"));
        let mut packages = BTreeMap::new();
        for p in m["packages"].as_array().expect("packages") {
            let manifest = Path::new(p["manifest_path"].as_str().expect("manifest_path"));
            let dir = manifest
                .parent()
                .and_then(|d| d.strip_prefix(&root).ok())
                .expect("a member below the workspace root")
                .to_path_buf();
            let deps = p["dependencies"]
                .as_array()
                .expect("dependencies")
                .iter()
                .map(|d| {
                    let name = d["name"].as_str().expect("a dependency's name");
                    (name.to_string(), d["kind"].as_str().map(String::from))
                })
                .collect();
            let name = p["name"].as_str().expect("a package's name").to_string();
            packages.insert(name, Package { dir, deps });
        }
        Self(packages)
    }

    fn package(&self, name: &str) -> &Package {
        self.0
            .get(name)
            .unwrap_or_else(|| panic!("{name} is not a package of the workspace"))
    }

    /// The node crates: the packages in `services/<stage>/node`, and any package named
    /// `ddev-<stage>-node` wherever it lives.
    fn nodes(&self) -> Vec<&str> {
        let nodes: Vec<&str> = self
            .0
            .iter()
            .filter(|(name, p)| {
                let in_node_dir = p.dir.starts_with("services")
                    && p.dir.components().count() == 3
                    && p.dir.ends_with("node");
                in_node_dir || (name.starts_with("ddev-") && name.ends_with("-node"))
            })
            .map(|(name, _)| name.as_str())
            .collect();
        // every stage of the pipeline has one: an empty list would make the checks vacuous
        assert!(nodes.len() >= 7, "node crates found: {nodes:?}");
        nodes
    }

    /// The direct normal and build dependencies of `name`.
    fn direct(&self, name: &str) -> BTreeSet<&str> {
        self.package(name)
            .deps
            .iter()
            .filter(|(_, kind)| kind.as_deref() != Some("dev"))
            .map(|(dep, _)| dep.as_str())
            .collect()
    }

    /// Every package `name` links: its normal and build dependencies, and theirs within the
    /// workspace (a crate from a registry ends the walk: `--no-deps` lists none of its own).
    fn links(&self, name: &str) -> BTreeSet<&str> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![name];
        while let Some(n) = todo.pop() {
            if !self.0.contains_key(n) {
                continue;
            }
            for dep in self.direct(n) {
                if seen.insert(dep) {
                    todo.push(dep);
                }
            }
        }
        seen
    }

    /// The packages for which `depends(name)` holds, but those in `allowed`.
    fn offenders(&self, allowed: &[&str], depends: impl Fn(&str) -> bool) -> Vec<&str> {
        self.0
            .keys()
            .map(String::as_str)
            .filter(|n| !allowed.contains(n) && depends(n))
            .collect()
    }
}

/// Architecture Invariant: no node crate but the plant's own links ddev-plant. The plant
/// model is the plant process's alone; a controller node that needs a vehicle model has
/// ddev-vehicle's.
#[test]
fn only_the_plant_node_links_the_plant() {
    let ws = Workspace::read();
    let offenders: Vec<&str> = ws
        .nodes()
        .into_iter()
        .filter(|n| *n != "ddev-plant-node" && ws.links(n).contains("ddev-plant"))
        .collect();
    assert!(
        offenders.is_empty(),
        "node crates that link ddev-plant: {offenders:?}"
    );
}

/// Architecture Invariant: no node crate links ddev-sim, the closed loop in one process
/// (and with it every controller core). A node links its own stage's core only.
#[test]
fn no_node_links_the_simulation() {
    let ws = Workspace::read();
    let offenders: Vec<&str> = ws
        .nodes()
        .into_iter()
        .filter(|n| ws.links(n).contains("ddev-sim"))
        .collect();
    assert!(
        offenders.is_empty(),
        "node crates that link ddev-sim: {offenders:?}"
    );
}

/// Architecture Invariant: the plant process links no controller core, nor the estimator,
/// the simulation or the FMU export. It hosts a vehicle FMU through ddev-fmi-host, never
/// through ddev-fmi, which needs the whole controller stack.
#[test]
fn the_plant_node_links_no_controller() {
    let ws = Workspace::read();
    let links = ws.links("ddev-plant-node");
    let controllers = [
        "ddev-sim",
        "ddev-ampc",
        "ddev-dyc",
        "ddev-allocator",
        "ddev-estimator",
        "ddev-fmi",
    ];
    let offenders: Vec<&str> = controllers
        .into_iter()
        .filter(|c| links.contains(c))
        .collect();
    assert!(offenders.is_empty(), "ddev-plant-node links: {offenders:?}");
}

/// The service crates the runtime may import: the wire types and the configuration.
const RUNTIME_MAY_IMPORT: [&str; 2] = ["ddev-types", "ddev-config"];

/// The runtime's direct imports of the workspace's crates outside `allowed`.
fn runtime_imports_beyond(ws: &Workspace, allowed: &[&str]) -> Vec<String> {
    ws.direct("ddev-runtime")
        .into_iter()
        .filter(|d| ws.0.contains_key(*d) && !allowed.contains(d))
        .map(String::from)
        .collect()
}

/// Architecture Invariant: the runtime (ddev-runtime), which every node shares, imports no
/// service crate other than ddev-types and ddev-config: it is a framework (ports, monitor,
/// stage loop, clocks, rt, systemd), and what names a stage, a config or a sensor lives in
/// ddev-stack above it.
#[test]
fn the_runtime_imports_no_service_crate() {
    let ws = Workspace::read();
    let offenders = runtime_imports_beyond(&ws, &RUNTIME_MAY_IMPORT);
    assert!(
        offenders.is_empty(),
        "ddev-runtime imports service crates beyond ddev-types and ddev-config: {offenders:?}"
    );
    let stack = ws.direct("ddev-stack");
    assert!(
        stack.contains("ddev-runtime"),
        "ddev-stack, the application's spec, sits on the runtime: {stack:?}"
    );
}

/// Architecture Invariant: no node crate imports another node crate; what two processes
/// share lives below them (the runtime, the wire types, the cores).
#[test]
fn no_node_imports_another_node() {
    let ws = Workspace::read();
    let nodes = ws.nodes();
    let mut offenders = Vec::new();
    for n in &nodes {
        for d in ws.direct(n) {
            if d != *n && nodes.contains(&d) {
                offenders.push(format!("{n} -> {d}"));
            }
        }
    }
    assert!(nodes.len() >= 7, "only {} node crates found", nodes.len());
    assert!(
        offenders.is_empty(),
        "node crates importing node crates: {offenders:?}"
    );
}

/// Architecture Invariant: no package but the CLI (`ddev`) depends on clap. Command lines
/// are parsed in one place; a node takes its run spec, a library its arguments.
#[test]
fn only_the_cli_depends_on_clap() {
    let ws = Workspace::read();
    let offenders = ws.offenders(&["ddev"], |n| {
        ws.package(n).deps.iter().any(|(d, _)| d == "clap")
    });
    assert!(
        offenders.is_empty(),
        "packages that depend on clap: {offenders:?}"
    );
}
