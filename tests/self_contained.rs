//! The README's test command must pass on a clone of the repository alone: no test may read
//! a file outside it (the shared reference data lives in `tests/data/` of the crate that reads
//! it, copied with its origin).

#![allow(clippy::unwrap_used)]

use std::path::Path;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let name = e.file_name();
        if name == "target" || name == ".git" {
            continue;
        }
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_source_reads_a_file_beside_the_repository() {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut files = Vec::new();
    rust_files(root, &mut files);
    assert!(files.len() > 50, "the walk found the workspace's sources");
    // a path out of the repository into the shared folder beside it
    let escape = ["../", "shared/"].concat();
    let offenders: Vec<String> = files
        .iter()
        .filter(|f| std::fs::read_to_string(f).unwrap().contains(&escape))
        .map(|f| f.strip_prefix(root).unwrap().display().to_string())
        .collect();
    assert!(
        offenders.is_empty(),
        "read files outside the repository: {offenders:?}"
    );
    for f in [
        "services/vehicle/tests/data/lqr_golden.json",
        "services/vehicle/tests/data/brush_tire_golden.json",
        "services/vehicle/tests/data/dlc_paths.json",
        "services/dyc/core/tests/data/lqr_golden.json",
        "services/allocator/core/tests/data/alloc_golden.json",
        "services/ampc/core/tests/data/paper_results.toml",
    ] {
        let p = root.join(f);
        assert!(p.is_file(), "{} is in the repository", p.display());
    }
}
