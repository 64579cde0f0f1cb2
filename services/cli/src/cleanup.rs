//! What `ddev run` leaves behind, on every exit path (done, failed start, signal): nothing of
//! its own iceoryx2 prefix. A node that was killed leaves its files; creating one more node
//! under the prefix has iceoryx2 reclaim every dead node's resources (its
//! `cleanup-dead-nodes-on-creation`), and the 16-byte management segment iceoryx2 keeps per
//! prefix by design is removed last.

/// Reclaim the run's dead nodes and remove its management segment. Only once every process of
/// the run has exited (the supervisor has reaped them all).
///
/// iceoryx2 reclaims a dead node with the concepts of the node that finds it: a node killed
/// in a run of the other event kind under the same prefix (`--prefix` reused) leaves its
/// event files (a semaphore listener's `.event_mgmt` segment). Whatever of the prefix is
/// still in /dev/shm once the run is over is therefore removed too: the prefix is the run's.
pub fn remove_run_files(prefix: &str, events: ddev_runtime::EventKind) {
    if let Ok(node) = ddev_runtime::create_node_with("cleanup", prefix, events) {
        drop(node);
    }
    for path in ddev_runtime::ports::management_segments(prefix) {
        let _ = std::fs::remove_file(path);
    }
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            let own = is_iceoryx2_file_of(&e.file_name().to_string_lossy(), prefix);
            if own && e.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// After a tool looked on (`ddev echo`): the prefix's management segment, if nothing else of
/// the prefix is left (no run there, or it has ended) — never a running stack's files.
pub fn remove_if_unused(prefix: &str) {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    let in_use = entries.flatten().any(|e| {
        let name = e.file_name();
        let name = name.to_string_lossy();
        is_iceoryx2_file_of(&name, prefix) && !name.ends_with(".global_mgmt")
    });
    if !in_use {
        for path in ddev_runtime::ports::management_segments(prefix) {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Whether `name` is one of iceoryx2's files under `prefix`: the prefix, then iceoryx2's
/// 40-hex-digit hash and `_` (so a short prefix never matches another program's files).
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
