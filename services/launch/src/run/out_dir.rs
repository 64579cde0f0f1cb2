//! The output folder of a run. Its nodes read their configs from it and write their logs and
//! records into it, so a folder another user can change is a way to configure the stack (swap
//! `bridge.toml` before the bridge reads it) or to make the stack's user overwrite a file of
//! its own (a link planted where `can.log` goes). A folder is taken only when no other user
//! can change it: it and what it holds belong to this user, the folders above it belong to
//! this user or root and are not writable by others unless sticky (as `/tmp` is), and no
//! link on the way to it belongs to another user.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Component, Path, PathBuf};

use anyhow::Context;

/// Make or take `out` for a run, with the run's `umask` applied to what is ours there;
/// returns its canonical path.
pub fn prepare(out: &Path, umask: u32) -> anyhow::Result<PathBuf> {
    let me = euid();
    no_foreign_link(out, me)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let dir =
        std::fs::canonicalize(out).with_context(|| format!("{}: cannot resolve", out.display()))?;
    for above in dir.ancestors().skip(1) {
        trusted_above(above, me)?;
    }
    let m = std::fs::metadata(&dir).with_context(|| format!("{}: cannot read", dir.display()))?;
    if m.uid() != me {
        anyhow::bail!(
            "--out {}: the folder belongs to uid {}, not to this user (uid {me}): another user could change what the run reads and writes there; choose a folder of your own",
            dir.display(),
            m.uid()
        );
    }
    restrict(&dir, umask);
    foreign_entries(&dir, me, 2)?;
    Ok(dir)
}

/// No link on the way to `out` (as given) belongs to another user than this one or root.
fn no_foreign_link(out: &Path, me: u32) -> anyhow::Result<()> {
    let mut path = if out.is_absolute() {
        PathBuf::new()
    } else {
        std::env::current_dir().context("the current folder")?
    };
    for c in out.components() {
        match c {
            Component::ParentDir => {
                path.pop();
            }
            Component::CurDir => {}
            other => path.push(other),
        }
        if let Ok(m) = std::fs::symlink_metadata(&path)
            && m.file_type().is_symlink()
            && m.uid() != me
            && m.uid() != 0
        {
            anyhow::bail!(
                "--out {}: {} is a link of uid {}: another user chooses where the run writes; give the folder itself",
                out.display(),
                path.display(),
                m.uid()
            );
        }
    }
    Ok(())
}

/// A folder above the output folder: this user's or root's, and not open to others' writes
/// unless sticky (where no one may rename or remove another's entry).
fn trusted_above(above: &Path, me: u32) -> anyhow::Result<()> {
    let m =
        std::fs::metadata(above).with_context(|| format!("{}: cannot read", above.display()))?;
    let mode = m.mode();
    let sticky = mode & 0o1000 != 0;
    if m.uid() != me && m.uid() != 0 {
        anyhow::bail!(
            "--out: {} belongs to uid {}: that user could replace the run's folder; choose a folder of your own",
            above.display(),
            m.uid()
        );
    }
    if mode & 0o022 != 0 && !sticky {
        anyhow::bail!(
            "--out: {} is writable by other users (mode {:04o}): they could replace the run's folder; choose a folder of your own",
            above.display(),
            mode & 0o7777
        );
    }
    Ok(())
}

/// Refuse an entry of another user in `dir` (and in its folders, `depth` levels down).
fn foreign_entries(dir: &Path, me: u32, depth: u32) -> anyhow::Result<()> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot list", dir.display()))?;
    for e in entries.flatten() {
        let Ok(m) = std::fs::symlink_metadata(e.path()) else {
            continue;
        };
        if m.uid() != me {
            anyhow::bail!(
                "--out: {} belongs to uid {}, not to this user: remove it or choose another folder",
                e.path().display(),
                m.uid()
            );
        }
        if depth > 1 && m.is_dir() {
            foreign_entries(&e.path(), me, depth - 1)?;
        }
    }
    Ok(())
}

/// A folder of ours made before this run (an earlier run's), and what it holds, take the
/// run's mask too (a file written anew keeps the mode it had).
fn restrict(dir: &Path, umask: u32) {
    let me = euid();
    let entries = std::fs::read_dir(dir).into_iter().flatten().flatten();
    for path in std::iter::once(dir.to_path_buf()).chain(entries.map(|e| e.path())) {
        // not through a link: only what is ours, here
        if let Ok(m) = std::fs::symlink_metadata(&path)
            && m.uid() == me
            && !m.file_type().is_symlink()
        {
            let mode = (m.mode() & 0o7777) & !umask;
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode));
        }
    }
}

fn euid() -> u32 {
    // SAFETY: geteuid(2) has no preconditions.
    unsafe { libc::geteuid() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_open_to_others_above_is_refused_and_a_sticky_one_taken() {
        let base = std::env::temp_dir().join(format!("ddev-outdir-{}", std::process::id()));
        let open = base.join("open");
        std::fs::create_dir_all(&open).unwrap();
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = prepare(&open.join("run"), 0o027).unwrap_err().to_string();
        assert!(e.contains("writable by other users (mode 0777)"), "{e}");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o1777)).unwrap();
        let dir = prepare(&open.join("run"), 0o027).unwrap();
        let mode = std::fs::metadata(&dir).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o750);
        std::fs::remove_dir_all(&base).unwrap();
    }
}
