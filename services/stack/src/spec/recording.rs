//! The `[recording]` table of a run spec: what the systemd recorder (`ddev record`, unit
//! `ddev-recorder.service`) writes where, and the disk it may use. Every limit is checked
//! when the spec is read, before a byte is written.

use std::path::PathBuf;

use ddev_config::{FieldError, show};
use serde::{Deserialize, Serialize};

/// The range of every size limit, MiB (64 KiB to 16 TiB).
pub const SIZE_MIB: std::ops::RangeInclusive<f64> = 0.0625..=16_777_216.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recording {
    /// The folder of the recordings (`ddev-<unix time>-<n>.mcap`); made if missing.
    pub dir: PathBuf,
    /// A file is closed (summary and index written) and the next begun once it holds this
    /// much; one compressed chunk more at most.
    pub max_file_mib: f64,
    /// The recordings of `dir` together at most: past it the oldest are deleted.
    pub max_total_mib: f64,
    /// Below this much free space on `dir`'s file system the recorder writes nothing (it
    /// closes its file and counts what it could not record) until space is back.
    pub min_free_mib: f64,
    /// The live Foxglove view's address (`127.0.0.1:8765`); absent: no live view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foxglove: Option<String>,
}

impl Recording {
    pub fn validate(&self) -> Result<(), FieldError> {
        if !self.dir.is_absolute() || self.dir.as_os_str().len() > 200 {
            return Err(FieldError::new(
                "dir",
                self.dir.display(),
                "allowed: an absolute path of at most 200 bytes",
            ));
        }
        for (field, v) in [
            ("max_file_mib", self.max_file_mib),
            ("max_total_mib", self.max_total_mib),
            ("min_free_mib", self.min_free_mib),
        ] {
            if !SIZE_MIB.contains(&v) {
                return Err(FieldError::new(
                    field,
                    show(v),
                    format!("allowed: [{}, {}] (MiB)", SIZE_MIB.start(), SIZE_MIB.end()),
                ));
            }
        }
        if self.max_total_mib < 2.0 * self.max_file_mib {
            return Err(FieldError::new(
                "max_total_mib",
                show(self.max_total_mib),
                "allowed: at least twice max_file_mib (the file being written and one before it)",
            ));
        }
        if let Some(a) = &self.foxglove
            && a.parse::<std::net::SocketAddr>().is_err()
        {
            return Err(FieldError::new(
                "foxglove",
                format!("{a:?}"),
                "allowed: an IP address and port, e.g. \"127.0.0.1:8765\"",
            ));
        }
        Ok(())
    }

    /// A size limit in bytes.
    pub fn bytes(mib: f64) -> u64 {
        (mib * 1024.0 * 1024.0) as u64
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn shipped() -> Recording {
        Recording {
            dir: "/var/lib/ddev/recordings".into(),
            max_file_mib: 256.0,
            max_total_mib: 4096.0,
            min_free_mib: 1024.0,
            foxglove: None,
        }
    }

    #[test]
    fn every_limit_is_checked_naming_the_field() {
        shipped().validate().unwrap();
        type Spoil = (&'static str, fn(&mut Recording));
        let cases: [Spoil; 8] = [
            ("dir", |r| r.dir = "recordings".into()),
            ("max_file_mib", |r| r.max_file_mib = f64::NAN),
            ("max_file_mib", |r| r.max_file_mib = 0.0),
            ("max_total_mib", |r| r.max_total_mib = 1e300),
            ("min_free_mib", |r| r.min_free_mib = -1.0),
            ("max_total_mib", |r| r.max_total_mib = 300.0),
            ("foxglove", |r| r.foxglove = Some("localhost".into())),
            ("foxglove", |r| r.foxglove = Some("127.0.0.1:99999".into())),
        ];
        for (field, spoil) in cases {
            let mut r = shipped();
            spoil(&mut r);
            let e = r.validate().expect_err(field);
            assert_eq!(e.field, field, "{e}");
            assert!(e.allowed.starts_with("allowed:"), "{e}");
        }
        assert_eq!(Recording::bytes(0.0625), 65536);
    }
}
