//! The shared libraries `ddev export-fmu` packs: the Linux one, which cargo builds on first
//! use when this `ddev` runs from a build of the source tree (so that the README's set-up is
//! all an export needs), and the Windows DLL when it was cross-compiled.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use ddev_fmi::package::{
    PackageError, WINDOWS_BUILD, WINDOWS_TARGET, find_library, find_windows_library,
};

/// The command that builds the Linux library (into the target folder of the running `ddev`).
pub const LINUX_BUILD: &str = "cargo build --profile fmu -p ddev-fmu";

/// The libraries found (or built) for one export.
pub struct Libraries {
    pub linux64: PathBuf,
    pub win64: Option<PathBuf>,
}

/// Where this `ddev` was built from: the workspace it was compiled in and the cargo target
/// folder it runs from. None for a `ddev` copied or installed elsewhere.
struct SourceTree {
    root: PathBuf,
    target: PathBuf,
}

/// The tree when both are still there: the workspace with the FMU's crate, and the folder
/// above the executable's marked by cargo as its target folder (`CACHEDIR.TAG`).
fn source_tree(exe_dir: &Path) -> Option<SourceTree> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let target = exe_dir.parent()?.to_path_buf();
    let ours = root.join("services/fmu/Cargo.toml").is_file();
    (ours && target.join("CACHEDIR.TAG").is_file()).then_some(SourceTree { root, target })
}

/// `linux` and `windows` as named, or the libraries cargo built beside this `ddev`; a missing
/// Linux library is built first when this `ddev` runs from the source tree's build.
pub fn libraries(linux: Option<&Path>, windows: Option<&Path>) -> anyhow::Result<Libraries> {
    let exe = std::env::current_exe().context("where is this executable")?;
    let exe_dir = exe.parent().unwrap_or(Path::new("."));
    let linux64 = match find_library(linux, exe_dir) {
        Ok(found) => found,
        Err(missing @ PackageError::NoLibrary { .. }) => match (linux, source_tree(exe_dir)) {
            (None, Some(tree)) => {
                build_linux(&tree)?;
                find_library(None, exe_dir)?
            }
            _ => return Err(missing.into()),
        },
        Err(e) => return Err(e.into()),
    };
    let win64 = find_windows_library(windows, exe_dir)?;
    Ok(Libraries { linux64, win64 })
}

/// Run cargo (the one that ran this `ddev`, else the one on PATH) to build the Linux library
/// into this `ddev`'s target folder, its progress on the terminal.
fn build_linux(tree: &SourceTree) -> anyhow::Result<()> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    ddev_runtime::errln!(
        "ddev export-fmu: the FMU's library is not built yet; building it once ({LINUX_BUILD}, \
         a few minutes)"
    );
    let status = Command::new(&cargo)
        .args([
            "build",
            "--profile",
            "fmu",
            "-p",
            "ddev-fmu",
            "--target-dir",
        ])
        .arg(&tree.target)
        .current_dir(&tree.root)
        .status()
        .with_context(|| format!("{}: cannot run cargo", Path::new(&cargo).display()))?;
    anyhow::ensure!(
        status.success(),
        "`{LINUX_BUILD}` in {} failed ({status}); fix what it printed and run it, or name a \
         library with --library",
        tree.root.display()
    );
    Ok(())
}

/// The summary's lines of the libraries packed; without a Windows DLL, what builds one.
pub fn print(libs: &Libraries) {
    ddev_runtime::outln!("  linux64   {}", libs.linux64.display());
    match &libs.win64 {
        Some(dll) => ddev_runtime::outln!("  win64     {}", dll.display()),
        None => ddev_runtime::outln!(
            "  win64     not built: this FMU runs on Linux only; for Windows too, `rustup \
             target add {WINDOWS_TARGET}`, install mingw-w64's gcc (Debian: \
             gcc-mingw-w64-x86-64), run `{WINDOWS_BUILD}` and export again"
        ),
    }
}
