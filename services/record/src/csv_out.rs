//! The recorder's CSV file.

use std::path::Path;

use crate::output_errors::OutputErrors;

/// The recorder's CSV: each row written and flushed at once (a killed run leaves whole rows);
/// a failure is named once (with the path) and counted, never raised.
pub struct CsvOut {
    w: Option<csv::Writer<std::fs::File>>,
    pub errors: OutputErrors,
}

impl CsvOut {
    pub fn create(path: &Path) -> Self {
        let mut out = Self {
            w: None,
            errors: OutputErrors::new(path),
        };
        match csv::Writer::from_path(path) {
            Ok(w) => out.w = Some(w),
            Err(e) => out.errors.fail(&e),
        }
        out
    }

    pub fn write<I: AsRef<[u8]>>(&mut self, record: impl IntoIterator<Item = I>) {
        let r = match &mut self.w {
            Some(w) => w.write_record(record).and_then(|()| Ok(w.flush()?)),
            None => Err(csv::Error::from(std::io::Error::other("not open"))),
        };
        if let Err(e) = r {
            self.errors.fail(&e);
        }
    }
}
