//! `ddev clean`: what runs that could not clean up left (a `kill -9` of `ddev run`, a node
//! killed outside a run), never a live run's files: the iceoryx2 folders of this user's runs
//! whose supervisor is gone, and in the user's folder the files of `ddev_<pid>_` prefixes
//! whose process is gone. `ddev run` does the first at every start.

use std::path::Path;

pub fn run() -> anyhow::Result<()> {
    let live = ddev_runtime::ports::root::run_folders()
        .iter()
        .filter(|d| ddev_runtime::ports::root::run_is_alive(d))
        .count();
    let removed = ddev_runtime::ports::root::reclaim_dead_runs();
    for d in &removed {
        ddev_runtime::outln!("  removed {} (its run's supervisor is gone)", d.display());
    }
    let mut files = 0;
    if let Ok(user) = ddev_runtime::ports::root::user_folder() {
        for dir in [user.clone(), user.join("nodes"), user.join("services")] {
            files += remove_dead_prefix_files(&dir);
        }
    }
    ddev_runtime::outln!(
        "ddev clean: {} run folder(s) and {files} file(s) of dead processes removed; {live} live run(s) left alone",
        removed.len()
    );
    Ok(())
}

/// Remove the entries of `dir` named `ddev_<pid>_…` whose process is gone; how many.
fn remove_dead_prefix_files(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| pid_of(&e.file_name().to_string_lossy()).is_some_and(|p| !alive(p)))
        .filter(|e| {
            std::fs::remove_file(e.path())
                .or_else(|_| std::fs::remove_dir_all(e.path()))
                .is_ok()
        })
        .count()
}

/// The PID of a default prefix (`ddev_<pid>_…`).
fn pid_of(name: &str) -> Option<i32> {
    let rest = name.strip_prefix("ddev_")?;
    let (pid, _) = rest.split_once('_')?;
    pid.parse().ok().filter(|p| *p > 0)
}

fn alive(pid: i32) -> bool {
    // SAFETY: kill(2) with signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

#[cfg(test)]
mod tests {
    #[test]
    fn only_default_prefixes_name_a_process() {
        assert_eq!(super::pid_of("ddev_4242_abc.data"), Some(4242));
        assert_eq!(super::pid_of("ddev_vehicle_abc"), None);
        assert_eq!(super::pid_of("ddevtest_x_1_"), None);
        assert_eq!(super::pid_of("ddev_0_x"), None);
    }
}
