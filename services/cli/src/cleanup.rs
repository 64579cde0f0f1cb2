//! What `ddev run` leaves behind, on every exit path (done, failed start, signal): nothing of
//! its own iceoryx2 prefix. A node that was killed leaves its files; creating one more node
//! under the prefix has iceoryx2 reclaim every dead node's resources (its
//! `cleanup-dead-nodes-on-creation`), and the 16-byte management segment iceoryx2 keeps per
//! prefix by design is removed last.

/// Reclaim the run's dead nodes and remove its management segment. Only once every process of
/// the run has exited (the supervisor has reaped them all).
pub fn remove_run_files(prefix: &str, events: ddev_runtime::EventKind) {
    if let Ok(node) = ddev_runtime::create_node_with("cleanup", prefix, events) {
        drop(node);
    }
    for path in ddev_runtime::ports::management_segments(prefix) {
        let _ = std::fs::remove_file(path);
    }
}
