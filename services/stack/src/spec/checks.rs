//! The limits of a run spec's values, checked before anything is sized by them.

use ddev_config::FieldError;

/// The most ticks a bounded run may ask for (about 317 years of 10 ms ticks); leave `ticks`
/// out to run until stopped.
pub const MAX_TICKS: u64 = 1_000_000_000_000;
/// The longest run prefix: iceoryx2 puts it in front of every file name of the run.
pub const MAX_PREFIX_LEN: usize = 40;
/// The control period's allowed range, ms.
pub const PERIOD_MS: std::ops::RangeInclusive<u32> = 1..=1000;

/// A control period in [`PERIOD_MS`]; `field` names it (`period_ms`, `--period-ms`).
pub fn check_period_ms(field: &str, period_ms: u32) -> Result<(), FieldError> {
    if !PERIOD_MS.contains(&period_ms) {
        return Err(FieldError::new(
            field,
            period_ms,
            format!("allowed: {}..={} (ms)", PERIOD_MS.start(), PERIOD_MS.end()),
        ));
    }
    Ok(())
}

/// A run prefix: 1 to [`MAX_PREFIX_LEN`] characters of `A-Z a-z 0-9 _ -` (it becomes part of
/// file names in /dev/shm and the iceoryx2 root path: no `/`, no dots).
pub fn check_prefix(field: &str, prefix: &str) -> Result<(), FieldError> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if prefix.is_empty() || prefix.len() > MAX_PREFIX_LEN || !prefix.chars().all(ok_char) {
        return Err(FieldError::new(
            field,
            format!("{prefix:?}"),
            format!("allowed: 1 to {MAX_PREFIX_LEN} characters of A-Z a-z 0-9 _ -"),
        ));
    }
    Ok(())
}
