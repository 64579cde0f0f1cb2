//! How an observer's output (a run's CSV, its MCAP file) fails: the first error is named once
//! with the path, every failure is counted, and nothing is raised (the run goes on).

use std::path::{Path, PathBuf};

pub struct OutputErrors {
    pub path: PathBuf,
    pub failed: u64,
    pub error: Option<String>,
}

impl OutputErrors {
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            failed: 0,
            error: None,
        }
    }

    pub fn fail(&mut self, e: &dyn std::fmt::Display) {
        self.failed += 1;
        if self.error.is_none() {
            let text = format!("{}: {e}", self.path.display());
            ddev_runtime::errln!("ddev: {text} (control goes on; further failures are counted)");
            self.error = Some(text);
        }
    }
}
