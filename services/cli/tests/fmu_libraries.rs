//! The libraries `ddev export-fmu` packs, as a user meets them: the Windows DLL, which a
//! small C master compiled with mingw-w64 loads under Wine and drives through the 72 km/h
//! double lane change to the commands of the Linux library; and what export-fmu says and does
//! when a library is not built (it builds the Linux one when run from the source tree's build,
//! and says the FMU is for Linux only without the DLL).
//!
//! The Windows check needs mingw-w64's gcc, Wine and Rust's `x86_64-pc-windows-gnu` target
//! (`.ci/run` installs them); without them it prints why and passes, except under `CI`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ddev_sim::Simulation;

mod common;
use common::fmu_inputs::{input_columns, setup};
use common::{root, target_dir};

const WINDOWS_TARGET: &str = "x86_64-pc-windows-gnu";
const MINGW_GCC: &str = "x86_64-w64-mingw32-gcc";

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn runs(program: &str, arg: &str) -> bool {
    Command::new(program)
        .arg(arg)
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Wine's command, or why the Windows check cannot run here.
fn windows_tools() -> Result<&'static str, String> {
    if !runs(MINGW_GCC, "--version") {
        return Err(format!(
            "{MINGW_GCC} not found (Debian: gcc-mingw-w64-x86-64)"
        ));
    }
    let wine = ["wine64", "wine"]
        .into_iter()
        .find(|w| runs(w, "--version"))
        .ok_or("wine not found (Debian: wine64)")?;
    let libdir = Command::new("rustc")
        .args(["--print", "target-libdir", "--target", WINDOWS_TARGET])
        .output()
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
    if !libdir.is_ok_and(|d| d.is_dir()) {
        return Err(format!(
            "Rust's {WINDOWS_TARGET} target not installed (rustup target add {WINDOWS_TARGET})"
        ));
    }
    Ok(wine)
}

/// Wine's command; None (the check skipped, saying why) where the tools are missing, unless
/// `CI` is set: CI installs them, so there their absence fails.
fn wine_or_skip() -> Option<&'static str> {
    match windows_tools() {
        Ok(wine) => Some(wine),
        Err(why) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "{why}: .ci/run installs it"
            );
            println!("skipped: {why}");
            None
        }
    }
}

/// The FMU's libraries as a user builds them, `cargo build --profile fmu -p ddev-fmu` for
/// Linux and for Windows (`.ci/run` has built both: here cargo only finds them up to date),
/// where `ddev export-fmu` looks for them beside the test build.
fn fmu_libraries() -> (PathBuf, PathBuf) {
    static BUILT: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    BUILT.get_or_init(build_fmu_libraries);
    (
        target_dir().join("fmu/libddev_fmu.so"),
        target_dir().join(WINDOWS_TARGET).join("fmu/ddev_fmu.dll"),
    )
}

fn build_fmu_libraries() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    for target in [None, Some(WINDOWS_TARGET)] {
        let mut c = Command::new(&cargo);
        c.args([
            "build",
            "--profile",
            "fmu",
            "-p",
            "ddev-fmu",
            "--target-dir",
        ])
        .arg(target_dir())
        .current_dir(root());
        if let Some(t) = target {
            c.args(["--target", t]);
        }
        let o = c.output().unwrap();
        assert!(
            o.status.success(),
            "the FMU's library for {target:?}: {}",
            text(&o)
        );
    }
}

/// `ddev export-fmu FLAGS --out FMU` with the libraries it finds itself; its stdout.
fn export_fmu(flags: &[&str], fmu: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .arg("export-fmu")
        .args(flags)
        .arg("--out")
        .arg(fmu)
        .output()
        .unwrap();
    assert!(o.status.success(), "export-fmu {flags:?}: {}", text(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The archive's files by name.
fn entries(fmu: &Path) -> HashMap<String, Vec<u8>> {
    let mut z = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut bytes = Vec::new();
            f.read_to_end(&mut bytes).unwrap();
            (f.name().unwrap().to_string(), bytes)
        })
        .collect()
}

/// `fmu` unpacked into `dir`, as a master does before it loads the library.
fn unpack(fmu: &Path, dir: &Path) -> ddev_fmi_host::Description {
    for (name, bytes) in entries(fmu) {
        let path = dir.join(&name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let xml = std::fs::read_to_string(dir.join("modelDescription.xml")).unwrap();
    ddev_fmi_host::parse(&xml).unwrap()
}

/// A variable as the C master names it: `r12` (Real 12), `i3`, `b7`.
fn typed(md: &ddev_fmi_host::Description, name: &str) -> String {
    let v = &md.variables[name];
    let kind = match v.kind.as_str() {
        "Real" => 'r',
        "Integer" => 'i',
        "Boolean" => 'b',
        k => panic!("{name}: {k} is not an input the master sets"),
    };
    format!("{kind}{}", v.value_reference)
}

/// One input or output value as the C master reads and writes it: a Real as the hex digits
/// of its bits, an integer as it is.
fn cell(kind: &str, value: &str) -> String {
    if kind.starts_with('r') {
        format!("{:016x}", value.parse::<f64>().unwrap().to_bits())
    } else {
        value.to_string()
    }
}

/// The master's inputs file: `t_s` and `columns` per step (names and decimal text).
fn inputs_csv(md: &ddev_fmi_host::Description, steps: &[(f64, Vec<(String, String)>)]) -> String {
    let kinds: Vec<String> = steps[0].1.iter().map(|(n, _)| typed(md, n)).collect();
    let mut csv = format!("t_s,{}\n", kinds.join(","));
    for (t, cols) in steps {
        let cells: Vec<String> = kinds
            .iter()
            .zip(cols)
            .map(|(k, (_, v))| cell(k, v))
            .collect();
        csv += &format!("{:016x},{}\n", t.to_bits(), cells.join(","));
    }
    csv
}

/// The outputs' names, in the description's order.
fn output_names(md: &ddev_fmi_host::Description) -> Vec<String> {
    let mut outs: Vec<(u32, String)> = md
        .variables
        .iter()
        .filter(|(_, v)| v.causality == "output")
        .map(|(n, v)| (v.value_reference, n.clone()))
        .collect();
    outs.sort();
    outs.into_iter().map(|(_, n)| n).collect()
}

/// Where the C master and the DLL run: Linux natively, or Windows under Wine.
enum Platform<'a> {
    Linux,
    Wine { wine: &'a str, prefix: PathBuf },
}

impl Platform<'_> {
    /// `path` as the master's system names it (Wine's drive Z: is the Linux root).
    fn path(&self, path: &Path) -> String {
        match self {
            Platform::Linux => path.display().to_string(),
            Platform::Wine { .. } => format!("Z:{}", path.display()).replace('/', "\\"),
        }
    }

    fn resource_uri(&self, dir: &Path) -> String {
        match self {
            Platform::Linux => format!("file://{}", dir.join("resources").display()),
            Platform::Wine { .. } => format!("file:///Z:{}", dir.join("resources").display()),
        }
    }

    /// tests/data/fmu_host.c compiled for this platform into `dir`.
    fn compile_host(&self, dir: &Path) -> PathBuf {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fmu_host.c");
        let (cc, exe, libs) = match self {
            Platform::Linux => ("cc", dir.join("fmu_host"), vec!["-ldl"]),
            Platform::Wine { .. } => (MINGW_GCC, dir.join("fmu_host.exe"), vec![]),
        };
        let o = Command::new(cc)
            .args(["-O1", "-Wall", "-Werror", "-o"])
            .arg(&exe)
            .arg(&src)
            .args(libs)
            .output()
            .unwrap();
        assert!(o.status.success(), "{cc}: {}", text(&o));
        exe
    }

    /// The master on the FMU unpacked in `dir` with `library`: each step's outputs.
    fn drive(
        &self,
        dir: &Path,
        library: &Path,
        guid: &str,
        inputs: &Path,
        outs: &[String],
    ) -> Vec<Vec<f64>> {
        let host = self.compile_host(dir);
        let outputs = dir.join("outputs.csv");
        let mut o = self.run_host(&host, dir, library, guid, inputs, &outputs, outs);
        if matches!(self, Platform::Wine { .. }) && text(&o).contains("(error 126)") {
            // a DLL the library imports is missing: Wine 8.0 has no bcryptprimitives.dll
            // (Windows 10 does); its stand-in goes beside the master, which loads it first
            println!(
                "this Wine lacks bcryptprimitives.dll: tests/data/bcryptprimitives.c stands in"
            );
            let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bcryptprimitives.c");
            let c = Command::new(MINGW_GCC)
                .args(["-shared", "-O1", "-Wall", "-Werror", "-o"])
                .arg(dir.join("bcryptprimitives.dll"))
                .arg(&src)
                .arg("-ladvapi32")
                .output()
                .unwrap();
            assert!(c.status.success(), "{MINGW_GCC}: {}", text(&c));
            o = self.run_host(&host, dir, library, guid, inputs, &outputs, outs);
        }
        assert!(o.status.success(), "fmu_host: {}", text(&o));
        let csv = std::fs::read_to_string(&outputs).unwrap();
        csv.lines()
            .skip(1)
            .map(|line| {
                line.split(',')
                    .zip(outs)
                    .map(|(v, k)| match k.starts_with('r') {
                        true => f64::from_bits(u64::from_str_radix(v, 16).unwrap()),
                        false => v.parse::<f64>().unwrap(),
                    })
                    .collect()
            })
            .collect()
    }

    #[allow(clippy::too_many_arguments)]
    fn run_host(
        &self,
        host: &Path,
        dir: &Path,
        library: &Path,
        guid: &str,
        inputs: &Path,
        outputs: &Path,
        outs: &[String],
    ) -> Output {
        let mut cmd = match self {
            Platform::Linux => Command::new(host),
            Platform::Wine { wine, prefix } => {
                let mut c = Command::new(wine);
                c.arg(host)
                    .env("WINEPREFIX", prefix)
                    .env("WINEDEBUG", "-all")
                    // a fresh prefix would offer to install Mono and Gecko: nothing here needs them
                    .env("WINEDLLOVERRIDES", "mscoree,mshtml=")
                    .env_remove("DISPLAY");
                c
            }
        };
        cmd.arg(self.path(library))
            .arg(self.resource_uri(dir))
            .arg(guid)
            .arg(format!("{:016x}", 0.01_f64.to_bits()))
            .arg(self.path(inputs))
            .arg(self.path(outputs))
            .args(outs)
            .output()
            .unwrap()
    }
}

/// `fmu` through the C master on Linux (its linux64 library) and under Wine (its win64 DLL),
/// on the same inputs: each platform's output rows, and the outputs' names.
fn on_both(
    fmu: &Path,
    dir: &Path,
    wine: &str,
    steps: &[(f64, Vec<(String, String)>)],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<String>) {
    let (linux_dir, win_dir) = (dir.join("linux"), dir.join("win"));
    let md = unpack(fmu, &linux_dir);
    unpack(fmu, &win_dir);
    let names = output_names(&md);
    let outs: Vec<String> = names.iter().map(|n| typed(&md, n)).collect();
    let inputs = dir.join("inputs.csv");
    std::fs::write(&inputs, inputs_csv(&md, steps)).unwrap();
    let so = linux_dir.join("binaries/linux64/ddev_fmu.so");
    let linux = Platform::Linux.drive(&linux_dir, &so, &md.guid, &inputs, &outs);
    let wine = Platform::Wine {
        wine,
        prefix: dir.join("wineprefix"),
    };
    let dll = win_dir.join("binaries/win64/ddev_fmu.dll");
    let windows = wine.drive(&win_dir, &dll, &md.guid, &inputs, &outs);
    assert_eq!(linux.len(), steps.len(), "a row per step on Linux");
    assert_eq!(windows.len(), steps.len(), "a row per step under Wine");
    (linux, windows, names)
}

/// The largest |a − b| over every value of every row (a NaN on one side only is infinite);
/// and how many values are bit for bit the same.
fn largest_difference(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, usize, usize) {
    let (mut worst, mut same, mut n) = (0.0_f64, 0, 0);
    for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
        n += 1;
        if x.to_bits() == y.to_bits() {
            same += 1;
        } else {
            let d = (x - y).abs();
            worst = worst.max(if d.is_nan() { f64::INFINITY } else { d });
        }
    }
    (worst, same, n)
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ddev-fmu-lib-{tag}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The export names both libraries, and the archive carries them as they were built.
fn assert_ships(printed: &str, fmu: &Path, (so, dll): &(PathBuf, PathBuf)) {
    for (platform, file) in [("linux64", "libddev_fmu.so"), ("win64", "ddev_fmu.dll")] {
        let line = printed
            .lines()
            .find(|l| l.starts_with(&format!("  {platform} ")))
            .unwrap_or_else(|| panic!("no {platform} line in {printed}"));
        assert!(line.ends_with(file), "{printed}");
    }
    let files = entries(fmu);
    assert_eq!(
        files["binaries/linux64/ddev_fmu.so"],
        std::fs::read(so).unwrap()
    );
    assert_eq!(
        files["binaries/win64/ddev_fmu.dll"],
        std::fs::read(dll).unwrap()
    );
}

#[test]
fn the_controller_dll_under_wine_commands_what_the_linux_library_does_in_the_72_kmh_dlc() {
    let Some(wine) = wine_or_skip() else { return };
    let dir = temp("ctl");
    let libraries = fmu_libraries();
    let fmu = dir.join("ddev_controller.fmu");
    assert_ships(&export_fmu(&["--dyc"], &fmu), &fmu, &libraries);

    // what the controllers read at each tick of `ddev sim --dyc`, and what they commanded
    let mut sim = Simulation::new(setup()).unwrap();
    let (mut steps, mut expected) = (Vec::new(), Vec::new());
    for _ in 0..sim.ticks() {
        let row = sim.step();
        let (s, view) = *sim.controller_input();
        steps.push((
            s.t_s,
            input_columns(&s, view.available, view.steering_failed),
        ));
        expected.push(row);
    }
    let (linux, windows, names) = on_both(&fmu, &dir, wine, &steps);
    let col = |name: &str| names.iter().position(|n| n == name).unwrap();
    // the master drives the Linux library to ddev sim's commands: its Windows twin is
    // compared with a run that is right
    for (got, row) in linux.iter().zip(&expected) {
        let mut want = vec![
            ("delta_cmd_rad", row.ampc.delta_rad),
            ("mz_nm", row.dyc.mz_nm),
        ];
        for i in 0..4 {
            want.push((
                [
                    "torque_cmd_nm[1]",
                    "torque_cmd_nm[2]",
                    "torque_cmd_nm[3]",
                    "torque_cmd_nm[4]",
                ][i],
                row.torque_nm[i],
            ));
        }
        for (name, w) in want {
            let g = got[col(name)];
            assert!(
                (g - w).abs() <= 1e-9,
                "tick {}: {name} = {g}, ddev sim {w}",
                row.tick
            );
        }
    }
    assert!(
        expected
            .iter()
            .any(|r| r.dyc.active && r.dyc.mz_nm.abs() > 100.0),
        "DYC acted"
    );
    let (worst, same, n) = largest_difference(&linux, &windows);
    println!(
        "controller: {} steps, {n} outputs: largest |Windows − Linux| {worst:e}, {same} bit for bit",
        steps.len()
    );
    assert!(worst <= 1e-9, "Windows DLL vs Linux library: {worst:e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_plant_dll_under_wine_follows_the_linux_library_on_the_commands_of_ddev_sim() {
    let Some(wine) = wine_or_skip() else { return };
    let dir = temp("plant");
    let libraries = fmu_libraries();
    let fmu = dir.join("ddev_plant.fmu");
    assert_ships(&export_fmu(&["--plant"], &fmu), &fmu, &libraries);

    // the commands `ddev sim --dyc` held over each tick, and the plant's state after it
    let mut sim = Simulation::new(setup()).unwrap();
    let (mut steps, mut states) = (Vec::new(), Vec::new());
    for _ in 0..sim.ticks() {
        let row = sim.step();
        let u = *sim.commands();
        let mut cols: Vec<(String, String)> = (0..4)
            .map(|i| {
                (
                    format!("torque_cmd_nm[{}]", i + 1),
                    format!("{:?}", u.torque_nm[i]),
                )
            })
            .collect();
        cols.push(("delta_cmd_rad".into(), format!("{:?}", u.delta_rad)));
        steps.push((row.plant.state.t_s, cols));
        states.push(row.plant.state);
    }
    // each step's outputs are the state after it: the next tick's
    states.remove(0);
    states.push(sim.step().plant.state);
    let (linux, windows, names) = on_both(&fmu, &dir, wine, &steps);
    let col = |name: &str| names.iter().position(|n| n == name).unwrap();
    for (got, s) in linux.iter().zip(&states) {
        for (name, w) in [
            ("x_m", s.x_m),
            ("y_m", s.y_m),
            ("yaw_rate_radps", s.yaw_rate_radps),
        ] {
            assert_eq!(
                got[col(name)].to_bits(),
                w.to_bits(),
                "t = {}: {name}",
                s.t_s
            );
        }
    }
    let (worst, same, n) = largest_difference(&linux, &windows);
    println!(
        "plant: {} steps, {n} outputs: largest |Windows − Linux| {worst:e}, {same} bit for bit",
        steps.len()
    );
    assert!(worst <= 1e-9, "Windows DLL vs Linux library: {worst:e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The test build's `ddev` in a folder laid out as a cargo target folder of its own
/// (`<dir>/target/release/ddev`, `CACHEDIR.TAG`): it looks for the FMU's libraries there.
fn own_build(dir: &Path) -> (PathBuf, PathBuf) {
    let target = dir.join("target");
    std::fs::create_dir_all(target.join("release")).unwrap();
    std::fs::write(
        target.join("CACHEDIR.TAG"),
        "Signature: 8a477f597d28d172789f06886806bc55\n",
    )
    .unwrap();
    let exe = target.join("release/ddev");
    let built = Path::new(env!("CARGO_BIN_EXE_ddev"));
    // a hard link where the file system allows one (the test binary is large)
    if std::fs::hard_link(built, &exe).is_err() {
        std::fs::copy(built, &exe).unwrap();
    }
    (target, exe)
}

/// In `CARGO_TARGET_TMPDIR`, beside the test build (a hard link cannot cross file systems).
fn build_dir(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("fmu-lib-{tag}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn export(exe: &Path, args: &[&str], env: &[(&str, &Path)]) -> Output {
    let mut c = Command::new(exe);
    c.arg("export-fmu").args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

#[test]
fn without_the_windows_dll_export_fmu_says_the_fmu_is_for_linux_only_and_what_builds_the_dll() {
    let dir = build_dir("win");
    let (target, exe) = own_build(&dir);
    std::fs::create_dir_all(target.join("fmu")).unwrap();
    std::fs::write(target.join("fmu/libddev_fmu.so"), "linux library").unwrap();
    let fmu = dir.join("c.fmu");
    let o = export(&exe, &["--out", fmu.to_str().unwrap()], &[]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("  win64     not built: this FMU runs on Linux only;")
            && out.contains(
                "run `cargo build --profile fmu -p ddev-fmu --target x86_64-pc-windows-gnu`"
            ),
        "{out}"
    );
    let files = entries(&fmu);
    assert_eq!(files["binaries/linux64/ddev_fmu.so"], b"linux library");
    assert!(
        !files.keys().any(|k| k.contains("win64")),
        "{:?}",
        files.keys()
    );

    // built where that command puts it: both FMUs carry it
    let dll = target.join("x86_64-pc-windows-gnu/fmu/ddev_fmu.dll");
    std::fs::create_dir_all(dll.parent().unwrap()).unwrap();
    std::fs::write(&dll, "windows library").unwrap();
    for (flags, name) in [(&[][..], "c2.fmu"), (&["--plant"][..], "p.fmu")] {
        let fmu = dir.join(name);
        let o = export(
            &exe,
            &[flags, &["--out", fmu.to_str().unwrap()]].concat(),
            &[],
        );
        assert!(o.status.success(), "{}", text(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains(&format!(
                "  win64     {}",
                target
                    .join("release/../x86_64-pc-windows-gnu/fmu/ddev_fmu.dll")
                    .display()
            )),
            "{out}"
        );
        assert_eq!(
            entries(&fmu)["binaries/win64/ddev_fmu.dll"],
            b"windows library"
        );
    }

    let o = export(
        &exe,
        &[
            "--windows-library",
            "no_such.dll",
            "--out",
            dir.join("x.fmu").to_str().unwrap(),
        ],
        &[],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains(
            "no_such.dll: the Windows library named with --windows-library does not exist"
        ),
        "{}",
        text(&o)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A stand-in for cargo: it notes where and how it was run and writes a library where
/// `--target-dir` (the last argument) says, or fails when `fail` is given.
fn fake_cargo(dir: &Path, fail: bool) -> PathBuf {
    let path = dir.join(if fail { "failing-cargo" } else { "cargo" });
    let build = if fail {
        "echo 'error: could not compile' >&2; exit 101"
    } else {
        "for a; do last=$a; done; mkdir -p \"$last/fmu\" && printf built > \"$last/fmu/libddev_fmu.so\""
    };
    std::fs::write(
        &path,
        format!("#!/bin/sh\necho \"$(pwd -P) $*\" >> \"$0.log\"\n{build}\n"),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    path
}

#[test]
fn a_missing_linux_library_is_built_first_when_ddev_runs_from_the_source_trees_build() {
    let dir = build_dir("build");
    let (target, exe) = own_build(&dir);
    let cargo = fake_cargo(&dir, false);
    let fmu = dir.join("c.fmu");
    let o = export(
        &exe,
        &["--out", fmu.to_str().unwrap()],
        &[("CARGO", &cargo)],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(
            "ddev export-fmu: the FMU's library is not built yet; building it once (cargo build --profile fmu -p ddev-fmu,"
        ),
        "{}",
        text(&o)
    );
    let log = std::fs::read_to_string(dir.join("cargo.log")).unwrap();
    let want = format!(
        "{} build --profile fmu -p ddev-fmu --target-dir {}\n",
        root().canonicalize().unwrap().display(),
        target.display()
    );
    assert_eq!(log, want);
    assert_eq!(entries(&fmu)["binaries/linux64/ddev_fmu.so"], b"built");
    // built once: the next export finds it
    let o = export(
        &exe,
        &["--plant", "--out", dir.join("p.fmu").to_str().unwrap()],
        &[("CARGO", &cargo)],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(dir.join("cargo.log")).unwrap(),
        want
    );

    // a build that fails ends the export with what to do
    std::fs::remove_file(target.join("fmu/libddev_fmu.so")).unwrap();
    let failing = fake_cargo(&dir, true);
    let o = export(
        &exe,
        &["--out", dir.join("x.fmu").to_str().unwrap()],
        &[("CARGO", &failing)],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("error: could not compile")
            && err.contains("`cargo build --profile fmu -p ddev-fmu` in ")
            && err.contains("failed (exit status: 101); fix what it printed and run it, or name a library with --library"),
        "{err}"
    );
    assert!(!dir.join("x.fmu").exists());

    // a ddev outside a cargo target folder (copied, installed) builds nothing: it says what to
    std::fs::remove_file(target.join("CACHEDIR.TAG")).unwrap();
    let o = export(
        &exe,
        &["--out", dir.join("y.fmu").to_str().unwrap()],
        &[("CARGO", &cargo)],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains(
            "build it with `cargo build --profile fmu -p ddev-fmu`, or name it with --library"
        ),
        "{}",
        text(&o)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("cargo.log")).unwrap(),
        want,
        "not run"
    );
    std::fs::remove_dir_all(&dir).ok();
}
