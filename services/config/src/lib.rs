//! TOML configuration in one place: loading with one-line errors, range validation that
//! names the field, and the defaults compiled into the binaries ([`embedded`]).
//!
//! Every config struct is `#[serde(deny_unknown_fields)]` and implements [`Validate`]. Errors
//! read `file:line: field: problem; allowed: range`, one line, so a user knows what to fix.

pub mod bounded;
pub mod embedded;
pub mod output;

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A value outside its allowed range, found by [`Validate::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {allowed}")]
pub struct FieldError {
    /// Dotted path of the field, e.g. `chassis.mass_kg`.
    pub field: String,
    /// The offending value as written.
    pub value: String,
    /// What is allowed, e.g. `allowed: (0, 10000]`.
    pub allowed: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// Prefix the field path with the name of the enclosing table.
    pub fn within(mut self, table: &str) -> Self {
        self.field = format!("{table}.{}", self.field);
        self
    }
}

/// A number as an error message shows it: as written for ordinary magnitudes, in exponent
/// form for huge or tiny ones (`1e300`, not 301 digits).
pub fn show(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Why a config file could not be used. Display is one line naming file and field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {cause}")]
    Read {
        file: PathBuf,
        cause: std::io::Error,
    },
    #[error("{file}:{line}: {field}: {message}")]
    Parse {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    #[error("{file}: {cause}")]
    Invalid { file: PathBuf, cause: FieldError },
}

/// Range checks of a deserialised config.
pub trait Validate {
    fn validate(&self) -> Result<(), FieldError>;
}

/// Every validated config loads the same way: `XConfig::load(path)`.
pub trait Load: DeserializeOwned + Validate {
    /// Read, parse and validate `path`.
    fn load(path: &Path) -> Result<Self, ConfigError> {
        load_toml(path)
    }
}

impl<T: DeserializeOwned + Validate> Load for T {}

/// The largest config file read (the biggest shipped one is a few KiB).
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

/// Read, parse and validate a TOML file (at most [`MAX_CONFIG_BYTES`], a regular file).
pub fn load_toml<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, ConfigError> {
    let text = bounded::read_text(path, MAX_CONFIG_BYTES).map_err(|e| ConfigError::Read {
        file: path.to_path_buf(),
        cause: match e {
            bounded::ReadError::Io { cause, .. } => cause,
            other => std::io::Error::other(strip_file(&other.to_string(), path)),
        },
    })?;
    parse_toml(&text, path)
}

/// `message` without the leading `file: ` a [`bounded::ReadError`] starts with (the
/// config error names the file itself).
fn strip_file(message: &str, path: &Path) -> String {
    let prefix = format!("{}: ", path.display());
    message.strip_prefix(&prefix).unwrap_or(message).to_string()
}

/// Parse and validate TOML text; `origin` names it in errors.
pub fn parse_toml<T: DeserializeOwned + Validate>(
    text: &str,
    origin: &Path,
) -> Result<T, ConfigError> {
    let value: T = toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        let (mut line, mut field) = locate(text, offset);
        // Tagged enums report a wrong type at their table, not at the key: find the key
        // whose value is the literal the message quotes.
        if field.starts_with('[')
            && let Some(found) = find_literal_key(text, line, e.message())
        {
            (line, field) = found;
        }
        ConfigError::Parse {
            file: origin.to_path_buf(),
            line,
            field,
            message: e.message().replace('\n', " "),
        }
    })?;
    value.validate().map_err(|cause| ConfigError::Invalid {
        file: origin.to_path_buf(),
        cause,
    })?;
    Ok(value)
}

/// Line number (1-based) and dotted key path of the key or table at byte `offset`.
fn locate(text: &str, offset: usize) -> (usize, String) {
    let mut table = String::new();
    let mut pos = 0;
    for (i, raw) in text.lines().enumerate() {
        let end = pos + raw.len() + 1;
        let line = raw.trim();
        if line.starts_with('[') {
            table = line
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
        }
        if offset < end {
            let key = line
                .split_once('=')
                .map(|(k, _)| k.trim().trim_matches('"').to_string())
                .filter(|k| !k.is_empty() && !line.starts_with('['));
            let field = match (table.is_empty(), key) {
                (_, Some(k)) if table.is_empty() => k,
                (_, Some(k)) => format!("{table}.{k}"),
                (true, None) => "(top level)".to_string(),
                (false, None) => format!("[{table}]"),
            };
            return (i + 1, field);
        }
        pos = end;
    }
    (text.lines().count().max(1), "(end of file)".to_string())
}

/// For `invalid type: string "x", expected …`, the first key below table line `table_line`
/// (in the same table) whose value is that literal.
fn find_literal_key(text: &str, table_line: usize, message: &str) -> Option<(usize, String)> {
    let rest = message.strip_prefix("invalid type: ")?;
    let literal = rest.split(", expected").next()?;
    let literal = literal
        .strip_prefix("string ")
        .or_else(|| literal.split_once(' ').map(|(_, v)| v))?
        .trim_matches('`');
    let table = text
        .lines()
        .nth(table_line.checked_sub(1)?)?
        .trim()
        .trim_matches(|c| c == '[' || c == ']')
        .to_string();
    for (i, raw) in text.lines().enumerate().skip(table_line) {
        let l = raw.trim();
        if l.starts_with('[') {
            break;
        }
        if let Some((k, v)) = l.split_once('=') {
            let v = v.split('#').next().unwrap_or("").trim();
            if v == literal {
                return Some((i + 1, format!("{table}.{}", k.trim())));
            }
        }
    }
    None
}

/// `min < value <= max` (use `f64::INFINITY` for no upper bound).
pub fn check_positive(field: &str, value: f64, max: f64) -> Result<(), FieldError> {
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            value,
            format!("allowed: (0, {max}]"),
        ))
    }
}

/// `min <= value <= max`.
pub fn check_range(field: &str, value: f64, min: f64, max: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            value,
            format!("allowed: [{min}, {max}]"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        mass_kg: f64,
    }
    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        name: String,
        chassis: Inner,
    }
    impl Validate for Outer {
        fn validate(&self) -> Result<(), FieldError> {
            check_positive("mass_kg", self.chassis.mass_kg, 1e5).map_err(|e| e.within("chassis"))
        }
    }

    fn err(text: &str) -> String {
        parse_toml::<Outer>(text, Path::new("x.toml"))
            .map(|_| ())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn errors_are_one_line_and_name_file_and_field() {
        let cases = [
            (
                "name = \"a\"\n[chassis]\nmass_kg = 1.0\nmas_kg = 2.0\n",
                "x.toml:4: chassis.mas_kg: unknown field",
            ),
            (
                "name = \"a\"\n[chassis]\n",
                "x.toml:2: [chassis]: missing field `mass_kg`",
            ),
            (
                "name = \"a\"\n[chassis]\nmass_kg = \"heavy\"\n",
                "x.toml:3: chassis.mass_kg: invalid type",
            ),
            (
                "name = \"a\"\n[chassis]\nmass_kg = -5.0\n",
                "x.toml: chassis.mass_kg = -5: allowed: (0, 100000]",
            ),
        ];
        for (text, want) in cases {
            let got = err(text);
            assert!(got.starts_with(want), "got {got:?}, want prefix {want:?}");
            assert!(!got.contains('\n'), "one line: {got:?}");
        }
    }

    #[test]
    fn a_valid_file_loads() {
        let v: Outer = parse_toml(
            "name = \"a\"\n[chassis]\nmass_kg = 1860.0\n",
            Path::new("x"),
        )
        .unwrap();
        assert_eq!(v.chassis.mass_kg, 1860.0);
        assert_eq!(v.name, "a");
    }
}
