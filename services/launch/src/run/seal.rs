//! The configuration a run's nodes read, fixed at the start. A node reads its spec and
//! config files when it starts, and again when it is restarted mid-run; a file in the output
//! folder (or one the user named) can be changed in between, and a restarted controller
//! would then run on what is there. So the supervisor reads each file once, at the start,
//! into a sealed memory file (memfd with every write, grow and shrink sealed: no process,
//! this user's included, can change it), and every node, restarts included, reads those:
//! their spec names them as `/proc/self/fd/N`, inherited from the supervisor. The files in
//! the output folder stay as they were written, for people to read.

use std::fs::File;
use std::io::Write;
use std::os::fd::{AsRawFd, FromRawFd};
use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_stack::RunSpec;

/// The sealed files of a run (open for as long as the supervisor may start a node).
pub struct Sealed {
    files: Vec<File>,
    /// The spec the nodes are started with (its config paths the sealed files).
    spec_path: PathBuf,
    names: Names,
}

/// Each sealed file's path as the nodes see it, and the file it was read from.
#[derive(Clone, Default)]
pub struct Names(Vec<(String, String)>);

impl Names {
    /// `text` (a node's error, say) with each sealed file called by the file it came from.
    pub fn name_files(&self, text: &str) -> String {
        // the longest first: /proc/self/fd/12 before /proc/self/fd/1
        let mut names = self.0.clone();
        names.sort_by_key(|(s, _)| std::cmp::Reverse(s.len()));
        names
            .iter()
            .fold(text.to_string(), |t, (s, f)| t.replace(s, f))
    }
}

impl Sealed {
    /// Seal every config file `spec` names, and the spec itself with those paths in it.
    pub fn of(spec: &RunSpec) -> anyhow::Result<(Self, RunSpec)> {
        let mut sealed = Self {
            files: Vec::new(),
            spec_path: PathBuf::new(),
            names: Names::default(),
        };
        let mut node_spec = spec.clone();
        for path in config_paths(&mut node_spec) {
            let bytes =
                ddev_vehicle::config::bounded::read(path, ddev_vehicle::config::MAX_CONFIG_BYTES)?;
            let name = path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
            let sealed_path = sealed.add(&name, &bytes)?;
            sealed.names.0.push((
                sealed_path.display().to_string(),
                path.display().to_string(),
            ));
            *path = sealed_path;
        }
        let text = toml::to_string(&node_spec)?;
        sealed.spec_path = sealed.add("run.toml", text.as_bytes())?;
        Ok((sealed, node_spec))
    }

    /// The spec to start a node with.
    pub fn spec_path(&self) -> &Path {
        &self.spec_path
    }

    /// The sealed files' names, to put in a node's error.
    pub fn names(&self) -> Names {
        self.names.clone()
    }

    /// A sealed memory file holding `bytes`, inherited by the nodes (not close-on-exec).
    fn add(&mut self, name: &str, bytes: &[u8]) -> anyhow::Result<PathBuf> {
        let c_name = std::ffi::CString::new(format!("ddev {name}")).unwrap_or_default();
        // SAFETY: memfd_create(2) with a valid C string; the descriptor is owned by the File.
        let fd = unsafe { libc::memfd_create(c_name.as_ptr(), libc::MFD_ALLOW_SEALING) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error())
                .context("memfd_create for the run's configs");
        }
        // SAFETY: fd is a new descriptor no one else owns.
        let mut file = unsafe { File::from_raw_fd(fd) };
        file.write_all(bytes).context("write a sealed config")?;
        let seals =
            libc::F_SEAL_SHRINK | libc::F_SEAL_GROW | libc::F_SEAL_WRITE | libc::F_SEAL_SEAL;
        // SAFETY: fcntl(2) on the descriptor the File owns.
        if unsafe { libc::fcntl(file.as_raw_fd(), libc::F_ADD_SEALS, seals) } != 0 {
            return Err(std::io::Error::last_os_error()).context("seal the run's configs");
        }
        let path = PathBuf::from(format!("/proc/self/fd/{}", file.as_raw_fd()));
        self.files.push(file);
        Ok(path)
    }
}

/// The config files a node reads, as paths to replace.
fn config_paths(spec: &mut RunSpec) -> Vec<&mut PathBuf> {
    let mut paths = vec![
        &mut spec.scenario,
        &mut spec.mpc,
        &mut spec.dyc,
        &mut spec.allocator,
        &mut spec.bridge,
    ];
    paths.extend(spec.vehicle.as_mut());
    paths.extend(spec.estimator.as_mut());
    paths
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_config_reads_back_and_cannot_be_changed() {
        let mut s = Sealed {
            files: Vec::new(),
            spec_path: PathBuf::new(),
            names: Names::default(),
        };
        let path = s.add("dyc.toml", b"r_mz = 1e-6\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"r_mz = 1e-6\n");
        // neither a write through a new opening nor a truncation gets in
        let w = std::fs::OpenOptions::new().write(true).open(&path);
        assert!(w.is_err() || w.unwrap().write_all(b"r_mz = 1e-9").is_err());
        assert!(
            std::fs::OpenOptions::new()
                .write(true)
                .truncate(true)
                .open(&path)
                .is_err()
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"r_mz = 1e-6\n");
        s.names
            .0
            .push((path.display().to_string(), "/x/dyc.toml".into()));
        assert_eq!(
            s.names().name_files(&format!("{}: bad", path.display())),
            "/x/dyc.toml: bad"
        );
    }
}
