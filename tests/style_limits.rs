//! The style rules that a reader of the code relies on, checked over every non-test source
//! file of the workspace (`shared-types/`, `services/`, `benches/`; a file's lines counted up
//! to its `#[cfg(test)]` module; test folders and vendored crates left out): no function
//! over 80 lines, no file over 450, and no code comment citing an issue number, a date or a
//! commit hash (git holds history; a comment says what is and why).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::path::{Path, PathBuf};

const MAX_FN_LINES: usize = 80;
const MAX_FILE_LINES: usize = 450;

/// The workspace's root (this crate is `tests/`).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Every `.rs` file under `dir`, test folders and build output left out.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if !matches!(name.as_str(), "tests" | "target" | "vendor" | "examples") {
                sources(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

fn workspace_sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for top in ["shared-types", "services", "benches"] {
        sources(&root().join(top), &mut files);
    }
    files.sort();
    assert!(files.len() > 100, "only {} source files found", files.len());
    files
}

/// A file's lines before its test module.
fn non_test_lines(text: &str) -> Vec<&str> {
    text.lines()
        .take_while(|l| !l.starts_with("#[cfg(test)]"))
        .collect()
}

/// Each function of `lines` as (name, first line, length in lines): from its `fn` line to the
/// closing brace at the same indentation.
fn functions<'a>(lines: &[&'a str]) -> Vec<(&'a str, usize, usize)> {
    let mut found = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i];
        let body = l.trim_start();
        let indent = l.len() - body.len();
        let Some(name) = fn_name(body) else {
            i += 1;
            continue;
        };
        // the signature may span lines: the function's body opens on the line ending in `{`
        let mut j = i;
        while j < lines.len() && !lines[j].trim_end().ends_with('{') {
            if lines[j].trim_end().ends_with(';') {
                break;
            }
            j += 1;
        }
        if j >= lines.len() || lines[j].trim_end().ends_with(';') {
            i = j + 1;
            continue;
        }
        let close = format!("{}}}", " ".repeat(indent));
        let mut k = j + 1;
        while k < lines.len() && !lines[k].starts_with(&close) {
            k += 1;
        }
        found.push((name, i + 1, k - i + 1));
        i = k + 1;
    }
    found
}

/// The name of the function a line declares, if it does.
fn fn_name(line: &str) -> Option<&str> {
    let mut rest = line;
    for prefix in [
        "pub(crate) ",
        "pub(super) ",
        "pub ",
        "const ",
        "async ",
        "unsafe ",
    ] {
        rest = rest.strip_prefix(prefix).unwrap_or(rest);
    }
    rest = rest.strip_prefix("extern \"C\" ").unwrap_or(rest);
    let after = rest.strip_prefix("fn ")?;
    let end = after.find(|c: char| !(c.is_alphanumeric() || c == '_'))?;
    (end > 0).then(|| &after[..end])
}

/// What in a comment cites history: "issue 12", a date, a commit hash.
fn cites_history(comment: &str) -> Option<String> {
    let lower = comment.to_lowercase();
    if let Some(at) = lower.find("issue ")
        && lower[at + 6..].starts_with(|c: char| c.is_ascii_digit())
    {
        return Some("an issue number".into());
    }
    let words: Vec<&str> = comment
        .split(|c: char| !c.is_ascii_alphanumeric() && c != '-')
        .collect();
    for w in words {
        let b = w.as_bytes();
        let is_date = b.len() == 10
            && b[4] == b'-'
            && b[7] == b'-'
            && w.chars().filter(char::is_ascii_digit).count() == 8
            && w.starts_with("20");
        if is_date {
            return Some(format!("a date ({w})"));
        }
        let hexish = (7..=40).contains(&w.len())
            && w.chars()
                .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())
            && w.chars().any(|c| c.is_ascii_digit())
            && w.chars().any(|c| c.is_ascii_alphabetic());
        if hexish {
            return Some(format!("a commit hash ({w})"));
        }
    }
    None
}

/// The comment part of a line (`//`, `///`, `//!`), if any; a `//` inside a string is rare
/// enough in this code that a line with a quote before it is skipped.
fn comment_of(line: &str) -> Option<&str> {
    let at = line.find("//")?;
    let before = &line[..at];
    before
        .matches('"')
        .count()
        .is_multiple_of(2)
        .then(|| &line[at..])
}

#[test]
fn no_function_over_80_lines_and_no_file_over_450() {
    let root = root();
    let mut long = Vec::new();
    for file in workspace_sources() {
        let text = std::fs::read_to_string(&file).unwrap();
        let lines = non_test_lines(&text);
        let rel = file.strip_prefix(&root).unwrap().display().to_string();
        if lines.len() > MAX_FILE_LINES {
            long.push(format!("{rel}: {} lines", lines.len()));
        }
        for (name, at, len) in functions(&lines) {
            if len > MAX_FN_LINES {
                long.push(format!("{rel}:{at}: fn {name} is {len} lines"));
            }
        }
    }
    assert!(long.is_empty(), "over the limits:\n{}", long.join("\n"));
}

#[test]
fn no_code_comment_cites_an_issue_a_date_or_a_commit() {
    let root = root();
    let mut cited = Vec::new();
    for file in workspace_sources() {
        let text = std::fs::read_to_string(&file).unwrap();
        let rel = file.strip_prefix(&root).unwrap().display().to_string();
        for (n, line) in text.lines().enumerate() {
            if let Some(what) = comment_of(line).and_then(cites_history) {
                cited.push(format!("{rel}:{}: {what}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        cited.is_empty(),
        "comments citing history:\n{}",
        cited.join("\n")
    );
}

#[test]
fn the_checks_find_what_they_look_for() {
    // a function of 3 lines and one of 82, as the scanner sees them
    let mut text = String::from("fn short() {\n    1;\n}\npub fn long(\n    a: u8,\n) {\n");
    text.push_str(&"    a;\n".repeat(79));
    text.push_str("}\n#[cfg(test)]\nfn hidden() {}\n");
    let lines = non_test_lines(&text);
    let fns = functions(&lines);
    assert_eq!(fns, vec![("short", 1, 3), ("long", 4, 83)]);
    assert!(cites_history("// as issue 35 asked").is_some());
    assert!(cites_history("// measured on 2026-12-24").is_some());
    assert!(cites_history("// since 8c5bb65 the log").is_some());
    for fine in [
        "// the issue is the stale figure",
        "// CRC-8/SAE-J1850, check value 0x4B",
        "// 1e300 and defaced frames",
    ] {
        assert_eq!(cites_history(fine), None, "{fine}");
    }
}
