//! Where a run's iceoryx2 files live: one folder that only the stack's user may enter (0700),
//! on tmpfs. Every segment, socket and node file of a run is a file in it (see
//! [`super::events`]), so no other user can see, read, create or pre-create a name the stack
//! will use, and a run's leftovers are one folder.
//!
//! - `ddev run` makes a folder of its own for each run, `/dev/shm/ddev-<uid>-<random>`, with
//!   an owner file naming the supervisor process; the run removes it when it ends, and any
//!   later run (or `ddev clean`) removes the folder of a run whose supervisor is gone.
//! - The systemd units name theirs in the run spec (`iceoryx2_root = "/run/ddev/iceoryx2"`,
//!   made by tmpfiles.d for the `ddev` user alone); iceoryx2 reclaims a dead node's files
//!   there when the next node starts.
//! - A process that names none (a test, a bench, a tool on its own) uses the user's folder
//!   `/dev/shm/ddev-<uid>`.
//!
//! A folder that is in the way (another user's, or open to others) is refused with an error
//! naming it and its owner; the stack never uses it.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Where the per-run and per-user folders are made.
const BASE: &str = "/dev/shm";

/// The file in a run's folder that names its supervisor: `pid start_ticks`.
const OWNER_FILE: &str = ".owner";

/// Why a folder cannot be a run's iceoryx2 root.
#[derive(Debug, thiserror::Error)]
pub enum RootError {
    #[error("iceoryx2 root {dir}: {cause}")]
    Io { dir: PathBuf, cause: std::io::Error },
    #[error(
        "iceoryx2 root {dir}: owned by {owner}, not by this user (uid {uid}): another user's folder is never used; remove it as root, or name another folder"
    )]
    NotOurs {
        dir: PathBuf,
        owner: String,
        uid: u32,
    },
    #[error("iceoryx2 root {dir}: not a folder ({kind})")]
    NotAFolder { dir: PathBuf, kind: String },
}

fn uid() -> u32 {
    // SAFETY: getuid(2) has no preconditions.
    unsafe { libc::getuid() }
}

/// A user for an error message: `uid N (name)` from /etc/passwd, or `uid N`.
pub fn describe_user(uid: u32) -> String {
    let name = crate::identity::read_bounded_text("/etc/passwd", 1 << 20).and_then(|t| {
        t.lines().find_map(|l| {
            let mut f = l.split(':');
            let name = f.next()?;
            let id: u32 = f.nth(1)?.parse().ok()?;
            (id == uid).then(|| name.to_string())
        })
    });
    match name {
        Some(n) => format!("uid {uid} ({n})"),
        None => format!("uid {uid}"),
    }
}

/// Make `dir` this user's private folder if it is not there, or check that it is one: a
/// folder (not a link to one) owned by this user, which nobody else may enter (a folder of
/// ours that is open to others is closed to 0700).
pub fn ensure_private(dir: &Path) -> Result<(), RootError> {
    let io = |cause| RootError::Io {
        dir: dir.to_path_buf(),
        cause,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            // the parent is missing (e.g. /run/ddev under a staged install): make the path
            std::fs::DirBuilder::new()
                .mode(0o700)
                .recursive(true)
                .create(dir)
                .map_err(io)?;
        }
        Err(e) => return Err(io(e)),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(io)?;
    if !meta.is_dir() {
        let kind = if meta.file_type().is_symlink() {
            "a symbolic link"
        } else {
            "a file"
        };
        return Err(RootError::NotAFolder {
            dir: dir.to_path_buf(),
            kind: kind.into(),
        });
    }
    if meta.uid() != uid() {
        return Err(RootError::NotOurs {
            dir: dir.to_path_buf(),
            owner: describe_user(meta.uid()),
            uid: uid(),
        });
    }
    if meta.mode() & 0o077 != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(io)?;
    }
    Ok(())
}

/// The folder of a process that names none: `/dev/shm/ddev-<uid>`, checked.
pub fn user_folder() -> Result<PathBuf, RootError> {
    let dir = Path::new(BASE).join(format!("ddev-{}", uid()));
    ensure_private(&dir)?;
    Ok(dir)
}

/// A new folder for one run, `/dev/shm/ddev-<uid>-<16 random hex digits>` (a name no one can
/// guess, made with O_EXCL semantics: a folder already there is never taken over), owned by
/// this process: it holds an exclusive lock on the folder's owner file for as long as it
/// lives (the kernel drops the lock when the process dies, whatever its PID namespace).
pub fn new_run_folder() -> Result<RunFolder, RootError> {
    loop {
        let dir = Path::new(BASE).join(format!("ddev-{}-{:016x}", uid(), random_u64()));
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => {
                let io = |cause| RootError::Io {
                    dir: dir.clone(),
                    cause,
                };
                let owner = lock_owner_file(&dir).map_err(io)?;
                ensure_private(&dir)?;
                return Ok(RunFolder { dir, _owner: owner });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(cause) => return Err(RootError::Io { dir, cause }),
        }
    }
}

/// The owner file of a new run folder, locked, then filled with `pid start_ticks` (for
/// people: the lock is what tells a live run).
fn lock_owner_file(dir: &Path) -> std::io::Result<std::fs::File> {
    use std::io::Write;
    use std::os::fd::AsRawFd;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(dir.join(OWNER_FILE))?;
    // SAFETY: flock(2) on a descriptor we own.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let me = std::process::id() as i32;
    writeln!(f, "{me} {}", start_ticks(me).unwrap_or(0))?;
    Ok(f)
}

fn random_u64() -> u64 {
    let mut bytes = [0u8; 8];
    // SAFETY: getrandom(2) writes at most `len` bytes into the buffer we own.
    let n = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), 0) };
    if n == 8 {
        return u64::from_ne_bytes(bytes);
    }
    // no getrandom: the clock and the pid, still not guessable to the nanosecond
    crate::clock::realtime_ns() ^ (u64::from(std::process::id()) << 40)
}

fn start_ticks(pid: i32) -> Option<u64> {
    crate::identity::start_ticks(pid)
}

/// Every run folder of this user (live or not), oldest name first.
pub fn run_folders() -> Vec<PathBuf> {
    let head = format!("ddev-{}-", uid());
    let Ok(entries) = std::fs::read_dir(BASE) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&head))
        .filter(|e| {
            std::fs::symlink_metadata(e.path()).is_ok_and(|m| m.is_dir() && m.uid() == uid())
        })
        .map(|e| e.path())
        .collect();
    dirs.sort();
    dirs
}

/// Whether the supervisor that made run folder `dir` still runs: it holds the lock on the
/// folder's owner file. A folder whose owner file is missing or empty and not locked is a
/// run being set up for [`SETUP_GRACE`] after it was made, then a dead one (a run killed in
/// its first milliseconds).
pub fn run_is_alive(dir: &Path) -> bool {
    use std::os::fd::AsRawFd;
    let owner = dir.join(OWNER_FILE);
    if let Ok(f) = std::fs::File::open(&owner) {
        // SAFETY: flock(2) on a descriptor we own (released when it is closed).
        if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } != 0 {
            return true;
        }
        if f.metadata().is_ok_and(|m| m.len() > 0) {
            return false;
        }
    }
    std::fs::metadata(dir)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age < SETUP_GRACE)
}

/// How long a run folder without a locked owner file counts as being set up.
pub const SETUP_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

/// Remove the folders of this user's runs whose supervisor is gone (a `kill -9` of `ddev
/// run` leaves its folder); a live run's folder is never touched. Returns what was removed.
pub fn reclaim_dead_runs() -> Vec<PathBuf> {
    run_folders()
        .into_iter()
        .filter(|d| !run_is_alive(d))
        .filter(|d| std::fs::remove_dir_all(d).is_ok())
        .collect()
}

/// A run's folder, removed when dropped (drop it once every node of the run has been reaped
/// and this process's own nodes are gone); its owner file stays locked until then.
#[derive(Debug)]
pub struct RunFolder {
    dir: PathBuf,
    _owner: std::fs::File,
}

impl RunFolder {
    /// A new folder ([`new_run_folder`]).
    pub fn new() -> Result<Self, RootError> {
        new_run_folder()
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for RunFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The folder that holds `prefix`'s files, among this user's run folders, the user's folder
/// and `also` (e.g. the units' /run/ddev/iceoryx2): where a tool finds a run it is told only
/// the prefix of.
pub fn find_prefix(prefix: &str, also: &[&Path]) -> Option<PathBuf> {
    let user = Path::new(BASE).join(format!("ddev-{}", uid()));
    run_folders()
        .into_iter()
        .chain([user])
        .chain(also.iter().map(|p| p.to_path_buf()))
        .find(|dir| holds_prefix(dir, prefix))
}

/// Whether `dir` holds an iceoryx2 file of `prefix` other than its management segment.
pub fn holds_prefix(dir: &Path, prefix: &str) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(prefix) && !name.ends_with(".global_mgmt")
        })
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_run_folder_is_private_owned_and_reclaimed_only_when_its_owner_is_gone() {
        let folder = new_run_folder().unwrap();
        let dir = folder.path().to_path_buf();
        let meta = std::fs::metadata(&dir).unwrap();
        assert_eq!(meta.mode() & 0o777, 0o700);
        assert!(run_is_alive(&dir), "this process holds its lock");
        assert!(run_folders().contains(&dir));
        assert!(
            !reclaim_dead_runs().contains(&dir),
            "a live run's folder stays"
        );
        assert!(dir.exists());
        drop(folder);
        assert!(!dir.exists(), "removed with its run");
        // a folder whose owner file names a process but is not locked: its supervisor is
        // gone (the kernel drops a lock with the process, whatever its PID namespace)
        let dead = Path::new(BASE).join(format!("ddev-{}-{:016x}", uid(), random_u64()));
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dead)
            .unwrap();
        std::fs::write(dead.join(OWNER_FILE), format!("{} 1\n", std::process::id())).unwrap();
        assert!(!run_is_alive(&dead));
        assert!(reclaim_dead_runs().contains(&dead));
        assert!(!dead.exists());
    }

    #[test]
    fn a_folder_killed_in_its_set_up_is_reclaimed_after_the_grace() {
        let dir = Path::new(BASE).join(format!("ddev-{}-{:016x}", uid(), random_u64()));
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        assert!(run_is_alive(&dir), "no owner file yet: being set up");
        std::fs::write(dir.join(OWNER_FILE), "").unwrap();
        assert!(run_is_alive(&dir), "an empty owner file, just made");
        // made before the grace: dead
        let old = std::time::SystemTime::now() - SETUP_GRACE - std::time::Duration::from_secs(1);
        std::fs::File::open(&dir)
            .unwrap()
            .set_modified(old)
            .unwrap();
        assert!(!run_is_alive(&dir));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_folder_in_the_way_is_named_with_its_kind() {
        let link = std::env::temp_dir().join(format!("ddev-root-link-{}", std::process::id()));
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink("/tmp", &link).unwrap();
        let e = ensure_private(&link).unwrap_err().to_string();
        assert!(e.ends_with("not a folder (a symbolic link)"), "{e}");
        std::fs::remove_file(&link).ok();
        let open = std::env::temp_dir().join(format!("ddev-root-open-{}", std::process::id()));
        std::fs::create_dir_all(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        ensure_private(&open).unwrap();
        let mode = std::fs::metadata(&open).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o700, "an open folder of ours is closed");
        std::fs::remove_dir_all(&open).ok();
    }
}
