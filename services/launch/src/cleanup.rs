//! What a process that made iceoryx2 nodes under a prefix of its own leaves behind: nothing.
//! A `ddev run` or `ddev replay` has a run folder of its own (`ports::root::RunFolder`),
//! removed as a whole when it ends. A bench or a tool that works in the user's folder cleans
//! its prefix there: creating one more node under the prefix has iceoryx2 reclaim every dead
//! node's resources (its `cleanup-dead-nodes-on-creation`), then what is left of the prefix
//! (the management segment iceoryx2 keeps per prefix by design) is removed.

use std::path::Path;

/// Reclaim `prefix`'s dead nodes in this process's root folder and remove its leftover
/// files. Only once every process under the prefix has exited.
pub fn remove_prefix_files(prefix: &str, events: ddev_runtime::EventKind) {
    if let Ok(node) = ddev_runtime::create_node_with("cleanup", prefix, events) {
        drop(node);
    }
    if let Ok(root) = ddev_runtime::ports::process_root() {
        remove_files_of(&root, prefix);
    }
}

/// After a tool looked on (`ddev echo`): the prefix's management segment in `root`, if
/// nothing else of the prefix is left there (no run, or it has ended) — never a running
/// stack's files.
pub fn remove_if_unused(root: &Path, prefix: &str) {
    if !ddev_runtime::ports::root::holds_prefix(root, prefix) {
        for path in ddev_runtime::ports::management_segments(root, prefix) {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Every iceoryx2 file of `prefix` in `root` and its node and service folders.
fn remove_files_of(root: &Path, prefix: &str) {
    for dir in [
        root.to_path_buf(),
        root.join("nodes"),
        root.join("services"),
    ] {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            if is_iceoryx2_file_of(&e.file_name().to_string_lossy(), prefix) {
                let _ =
                    std::fs::remove_file(e.path()).or_else(|_| std::fs::remove_dir_all(e.path()));
            }
        }
    }
}

/// Whether `name` is one of iceoryx2's files under `prefix`: the prefix, then iceoryx2's
/// 40-hex-digit hash and `_` (so a short prefix never matches another prefix's files).
fn is_iceoryx2_file_of(name: &str, prefix: &str) -> bool {
    name.strip_prefix(prefix)
        .and_then(|rest| rest.get(..41))
        .is_some_and(|h| h.ends_with('_') && h[..40].bytes().all(|b| b.is_ascii_hexdigit()))
}

#[cfg(test)]
mod tests {
    use super::is_iceoryx2_file_of;

    #[test]
    fn only_iceoryx2_files_of_the_prefix_are_swept() {
        let hash = "ab8ac41da13d94ecbca0bad6b9dd636261ec071b";
        assert!(is_iceoryx2_file_of(
            &format!("ddev_7_{hash}_31691.event_mgmt"),
            "ddev_7_"
        ));
        assert!(is_iceoryx2_file_of(
            &format!("a{hash}_node.0_10_0.global_mgmt"),
            "a"
        ));
        // another program's file, another run's prefix, a short name
        assert!(!is_iceoryx2_file_of("alsa-shm-1234", "a"));
        assert!(!is_iceoryx2_file_of(
            &format!("ddev_71_{hash}_1.event_mgmt"),
            "ddev_7_"
        ));
        assert!(!is_iceoryx2_file_of("ddev_7_abc", "ddev_7_"));
    }
}
