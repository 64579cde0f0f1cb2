//! The `.fmu` archive (a zip): `modelDescription.xml`, `binaries/linux64/ddev_fmu.so`,
//! `binaries/win64/ddev_fmu.dll` when the Windows library was built, and the configuration
//! files under `resources/`.

use std::io::Write;
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;

use crate::description::MODEL_IDENTIFIER;

#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    #[error(
        "the FMU's shared library was not found (looked at {looked}); build it with \
         `cargo build --profile fmu -p ddev-fmu`, or name it with --library"
    )]
    NoLibrary { looked: String },
    #[error("{0}: the Windows library named with --windows-library does not exist")]
    NoWindowsLibrary(PathBuf),
    #[error("FMI 2.0 names binaries for x86_64 Linux (linux64) here; this is {0}")]
    Platform(&'static str),
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {cause}")]
    Zip {
        path: PathBuf,
        cause: zip::result::ZipError,
    },
}

/// The library's file name (`libddev_fmu.so`, as cargo builds it).
pub fn library_file_name() -> String {
    format!("lib{MODEL_IDENTIFIER}.so")
}

/// The Rust target the Windows DLL is cross-compiled for (mingw-w64: no MSVC needed).
pub const WINDOWS_TARGET: &str = "x86_64-pc-windows-gnu";

/// The command that builds the Windows DLL where [`find_windows_library`] looks.
pub const WINDOWS_BUILD: &str =
    "cargo build --profile fmu -p ddev-fmu --target x86_64-pc-windows-gnu";

/// The Windows library's file name (`ddev_fmu.dll`: Windows names a DLL without `lib`).
pub fn windows_library_file_name() -> String {
    format!("{MODEL_IDENTIFIER}.dll")
}

/// The libraries of one archive: the Linux one always, the Windows one when it was built.
#[derive(Debug, Clone, Copy)]
pub struct Binaries<'a> {
    pub linux64: &'a Path,
    pub win64: Option<&'a Path>,
}

/// The FMI 2.0 platform folder of this machine.
pub fn platform_dir() -> Result<&'static str, PackageError> {
    if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        Ok("linux64")
    } else {
        Err(PackageError::Platform(std::env::consts::ARCH))
    }
}

/// `explicit`, or the library cargo built beside the running `ddev`: `target/fmu/` (the
/// `fmu` profile: release with unwinding, so a panic can be caught at the C boundary), then
/// the executable's own folder (a debug or test build).
pub fn find_library(explicit: Option<&Path>, exe_dir: &Path) -> Result<PathBuf, PackageError> {
    let name = library_file_name();
    let candidates: Vec<PathBuf> = match explicit {
        Some(p) => vec![p.to_path_buf()],
        None => vec![exe_dir.join("../fmu").join(&name), exe_dir.join(&name)],
    };
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| PackageError::NoLibrary {
            looked: candidates
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// `explicit` (which must exist), or the DLL [`WINDOWS_BUILD`] writes beside the running
/// `ddev`'s build, `target/x86_64-pc-windows-gnu/fmu/` (None when it was not built).
pub fn find_windows_library(
    explicit: Option<&Path>,
    exe_dir: &Path,
) -> Result<Option<PathBuf>, PackageError> {
    match explicit {
        Some(p) if p.is_file() => Ok(Some(p.to_path_buf())),
        Some(p) => Err(PackageError::NoWindowsLibrary(p.to_path_buf())),
        None => Ok(Some(
            exe_dir
                .join("..")
                .join(WINDOWS_TARGET)
                .join("fmu")
                .join(windows_library_file_name()),
        )
        .filter(|p| p.is_file())),
    }
}

/// Write the archive to `out` (through a temporary file beside it: an interrupted export
/// leaves no half-written `.fmu`).
pub fn write_fmu(
    out: &Path,
    model_description: &str,
    binaries: Binaries,
    resources: &[(&str, &str)],
) -> Result<(), PackageError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |cause| PackageError::Io { path, cause }
    };
    let zip_err = |cause| PackageError::Zip {
        path: out.to_path_buf(),
        cause,
    };
    let platform = platform_dir()?;
    let mut libraries = vec![(
        format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"),
        std::fs::read(binaries.linux64).map_err(io(binaries.linux64))?,
    )];
    if let Some(dll) = binaries.win64 {
        libraries.push((
            format!("binaries/win64/{}", windows_library_file_name()),
            std::fs::read(dll).map_err(io(dll))?,
        ));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let tmp = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    let mut z = zip::ZipWriter::new(file);
    let deflated =
        SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let mut add = |name: &str, bytes: &[u8], mode: u32| -> Result<(), PackageError> {
        z.start_file(name, deflated.unix_permissions(mode))
            .map_err(zip_err)?;
        z.write_all(bytes).map_err(io(out))
    };
    add("modelDescription.xml", model_description.as_bytes(), 0o644)?;
    for (name, bytes) in &libraries {
        add(name, bytes, 0o755)?;
    }
    for (name, text) in resources {
        add(&format!("resources/{name}"), text.as_bytes(), 0o644)?;
    }
    z.finish().map_err(zip_err)?;
    std::fs::rename(&tmp, out).map_err(io(out))
}
