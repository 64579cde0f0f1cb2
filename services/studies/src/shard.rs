//! Studies larger than one machine: `--shard I/N` runs the I-th of N deterministic parts of a
//! study's runs (`ddev compare`, `ddev limits`, `ddev tune-ampc`) and writes their results to a shard file;
//! `ddev merge` reads the N files and writes the study's tables and figures, byte-identical
//! to an unsharded run. A cluster's scheduler distributes the N parts (a Slurm job array, a
//! Kubernetes indexed Job); nothing here schedules.
//!
//! The shards may be written to different places (an array job's node-local scratch): their
//! arguments must agree but for the output location, and the merge writes to its own `--out`
//! or, without one, to the first shard file's output location.
//!
//! Run `j` of a study belongs to shard `j mod N` (round robin: the slow runs of a study, e.g.
//! the high speeds of a bisection, spread over the shards instead of landing in one).

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The shard files' format; a file of another is refused.
pub const FORMAT: &str = "ddev-shard 2";
/// At most this many shards (a larger N only makes empty shards).
pub const MAX_SHARDS: usize = 10_000;
/// At most this many runs in a study a merge accepts (checked before anything is allocated).
pub const MAX_RUNS: usize = 1_000_000;

/// `--shard I/N`: part I (from 0) of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "{s:?}: expected I/N with 0 <= I < N <= {MAX_SHARDS}, e.g. 0/3 1/3 2/3 \
                 (I counts from 0, as SLURM_ARRAY_TASK_ID=0-2 and JOB_COMPLETION_INDEX)"
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Whether run `job` of the study is this shard's.
    pub fn owns(&self, job: usize) -> bool {
        job % self.count == self.index
    }

    /// The runs of a study of `jobs` runs that `shard` does (all without a shard).
    pub fn select(shard: Option<Shard>, jobs: usize) -> Vec<usize> {
        (0..jobs)
            .filter(|j| shard.is_none_or(|s| s.owns(*j)))
            .collect()
    }
}

/// One shard's results: the study's arguments (as given, without `--shard`), its number of
/// runs, and the results of this shard's runs by run index.
#[derive(Debug, Serialize, Deserialize)]
pub struct ShardFile<A, R> {
    pub format: String,
    pub command: String,
    pub shard: Shard,
    pub runs: usize,
    pub args: A,
    pub results: Vec<(usize, R)>,
}

/// What `ddev merge` reads first, to know the study.
#[derive(Deserialize)]
struct Header {
    format: String,
    command: String,
}

/// Write shard `shard`'s results of `command` (the runs `select` gave, in that order) to
/// `dir/<command>.shard-I-of-N.json`; prints where, and how to merge.
pub fn write<A: Serialize, R: Serialize>(
    dir: &Path,
    command: &str,
    shard: Shard,
    runs: usize,
    args: &A,
    results: Vec<(usize, R)>,
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let path = dir.join(format!(
        "{command}.shard-{}-of-{}.json",
        shard.index, shard.count
    ));
    let done = results.len();
    let file = ShardFile {
        format: FORMAT.to_string(),
        command: command.to_string(),
        shard,
        runs,
        args,
        results,
    };
    let text = serde_json::to_string(&file)?;
    // written whole, then renamed: a shard killed while writing leaves no file that merges
    let tmp = path.with_extension("json.partial");
    std::fs::write(&tmp, text).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("{}: cannot write", path.display()))?;
    ddev_runtime::outln!(
        "  shard {shard}: {done} of {runs} runs in {}\n  when all {} shards are done: ddev merge {}/{command}.shard-*-of-{}.json",
        path.display(),
        shard.count,
        dir.display(),
        shard.count
    );
    Ok(path)
}

/// The study (`command`) of a set of shard files.
pub fn command_of(files: &[PathBuf]) -> anyhow::Result<String> {
    let first = files.first().context("no shard files given")?;
    let h: Header = serde_json::from_str(&read(first)?)
        .with_context(|| format!("{}: not a shard file", first.display()))?;
    check_format(first, &h.format)?;
    Ok(h.command)
}

/// A study's arguments as its shard files keep them. The output location says where a
/// shard was written, not what it ran: the shards of an array job on node-local scratch
/// differ in it alone, and merge; every other argument must agree.
pub trait Arguments {
    /// Puts `out` in place of the output location (a folder, or `tune-ampc`'s file) and
    /// returns the one there was; none stands for the study's default location.
    fn replace_out(&mut self, out: Option<PathBuf>) -> Option<PathBuf>;
}

/// The first shard file of a merge, which the others are checked against.
struct First<A> {
    args: A,
    /// Its arguments without the output location, as JSON.
    what: serde_json::Value,
    out: Option<PathBuf>,
    shard: Shard,
    runs: usize,
}

/// Every run's result of a study from its N shard files — each shard once, each run once,
/// all of the same arguments but for their output locations — in run order, with those
/// arguments. Their output location is `out` when given, else the first file's (a line
/// says so when the files' locations differ).
pub fn read_all<A, R>(
    files: &[PathBuf],
    command: &str,
    out: Option<PathBuf>,
) -> anyhow::Result<(A, Vec<R>)>
where
    A: DeserializeOwned + Serialize + Arguments,
    R: DeserializeOwned,
{
    let mut first: Option<First<A>> = None;
    let mut seen: Vec<Option<PathBuf>> = Vec::new();
    let mut results: Vec<Option<R>> = Vec::new();
    let mut outs_differ = false;
    for path in files {
        let mut f: ShardFile<A, R> = open(path, command)?;
        let place = f.args.replace_out(None);
        let what = serde_json::to_value(&f.args)?;
        match &first {
            None => {
                seen = vec![None; f.shard.count];
                results = (0..f.runs).map(|_| None).collect();
                let (shard, runs) = (f.shard, f.runs);
                let (args, out) = (f.args, place);
                first = Some(First {
                    args,
                    what,
                    out,
                    shard,
                    runs,
                });
            }
            Some(one) => {
                agree(path, &files[0], one, (f.shard, f.runs), &what)?;
                outs_differ |= place != one.out;
            }
        }
        if let Some(other) = &seen[f.shard.index] {
            anyhow::bail!(
                "{} and {}: both are shard {}",
                other.display(),
                path.display(),
                f.shard
            );
        }
        seen[f.shard.index] = Some(path.clone());
        for (j, r) in f.results {
            anyhow::ensure!(
                j < results.len() && f.shard.owns(j) && results[j].is_none(),
                "{}: run {j} is not shard {}'s, or appears twice",
                path.display(),
                f.shard
            );
            results[j] = Some(r);
        }
    }
    let First {
        mut args,
        out: first_out,
        shard,
        ..
    } = first.context("no shard files given")?;
    let missing: Vec<String> = (0..shard.count)
        .filter(|i| seen[*i].is_none())
        .map(|i| format!("{i}/{}", shard.count))
        .collect();
    anyhow::ensure!(missing.is_empty(), "shards missing: {}", missing.join(" "));
    let results: Option<Vec<R>> = results.into_iter().collect();
    let results = results.context("a shard file lacks some of its runs' results")?;
    args.replace_out(merged_out(out, first_out, outs_differ));
    Ok((args, results))
}

/// Where a merge writes: to `out` when given, else where the first shard was written — and
/// when the shards were written to different places, a line says which one that is.
fn merged_out(out: Option<PathBuf>, first: Option<PathBuf>, differ: bool) -> Option<PathBuf> {
    if out.is_none() && differ {
        ddev_runtime::outln!(
            "  the shards were written to different places: the merge writes to the first's, {} \
             (ddev merge --out chooses another)",
            first
                .as_deref()
                .map_or_else(|| "its default".into(), |p| p.display().to_string())
        );
    }
    out.or(first)
}

/// A shard file of `command`, of this format and within the limits.
fn open<A: DeserializeOwned, R: DeserializeOwned>(
    path: &Path,
    command: &str,
) -> anyhow::Result<ShardFile<A, R>> {
    let f: ShardFile<A, R> = serde_json::from_str(&read(path)?)
        .with_context(|| format!("{}: not a {command} shard file", path.display()))?;
    check_format(path, &f.format)?;
    anyhow::ensure!(
        f.command == command,
        "{}: a shard of `ddev {}`, not of `ddev {command}`",
        path.display(),
        f.command
    );
    anyhow::ensure!(
        f.runs <= MAX_RUNS && f.shard.count <= MAX_SHARDS && f.shard.index < f.shard.count,
        "{}: {} runs in shard {}: allowed at most {MAX_RUNS} runs, {MAX_SHARDS} shards",
        path.display(),
        f.runs,
        f.shard
    );
    Ok(f)
}

/// Whether the shard file at `path`, of `shard` and `runs` and arguments `what` (without
/// their output location), belongs to the study of `first` (the file `first_path`).
fn agree<A>(
    path: &Path,
    first_path: &Path,
    first: &First<A>,
    (shard, runs): (Shard, usize),
    what: &serde_json::Value,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        shard.count == first.shard.count && runs == first.runs,
        "{}: shard {shard} of {runs} runs, but {} is shard {} of {} runs",
        path.display(),
        first_path.display(),
        first.shard,
        first.runs
    );
    let mut fields = Vec::new();
    differing(&first.what, what, "", &mut fields);
    anyhow::ensure!(
        fields.is_empty(),
        "{}: its study's arguments differ from those of {} in {} (shards of one study may \
         differ in their output location only)",
        path.display(),
        first_path.display(),
        fields.join(", ")
    );
    Ok(())
}

/// The fields, as dotted paths, in which two arguments' JSON differ.
fn differing(a: &serde_json::Value, b: &serde_json::Value, at: &str, into: &mut Vec<String>) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let only_b = y.keys().filter(|k| !x.contains_key(*k));
            for k in x.keys().chain(only_b) {
                let field = match at {
                    "" => k.clone(),
                    _ => format!("{at}.{k}"),
                };
                let (u, v) = (x.get(k), y.get(k));
                differing(
                    u.unwrap_or(&Value::Null),
                    v.unwrap_or(&Value::Null),
                    &field,
                    into,
                );
            }
        }
        _ if a != b => into.push(match at {
            "" => "their value".to_string(),
            _ => at.to_string(),
        }),
        _ => {}
    }
}

/// A result carried bit for bit (NaN, −0 and every float exactly): JSON has no NaN, so the
/// value goes as the hex of its postcard encoding (`ddev compare`'s closed-loop rows).
#[derive(Debug, Clone, PartialEq)]
pub struct Exact<T>(pub T);

impl<T: Serialize> Serialize for Exact<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let bytes = postcard::to_stdvec(&self.0).map_err(S::Error::custom)?;
        let mut hex = String::with_capacity(2 * bytes.len());
        for b in bytes {
            hex.push(char::from(HEX[usize::from(b >> 4)]));
            hex.push(char::from(HEX[usize::from(b & 0xf)]));
        }
        s.serialize_str(&hex)
    }
}

impl<'de, T: DeserializeOwned> Deserialize<'de> for Exact<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let hex = String::deserialize(d)?;
        let digit = |c: u8| match c {
            b'0'..=b'9' => Ok(c - b'0'),
            b'a'..=b'f' => Ok(c - b'a' + 10),
            _ => Err(D::Error::custom("not lower-case hex")),
        };
        let h = hex.as_bytes();
        if h.len() % 2 != 0 {
            return Err(D::Error::custom("hex of odd length"));
        }
        let bytes = h
            .chunks_exact(2)
            .map(|p| Ok((digit(p[0])? << 4) | digit(p[1])?))
            .collect::<Result<Vec<u8>, D::Error>>()?;
        postcard::from_bytes(&bytes)
            .map(Exact)
            .map_err(D::Error::custom)
    }
}

const HEX: &[u8; 16] = b"0123456789abcdef";

/// The largest shard file read (a compare shard carries its variants' whole time series).
const MAX_SHARD_BYTES: u64 = 1 << 30;

fn read(path: &Path) -> anyhow::Result<String> {
    Ok(ddev_vehicle::config::bounded::read_text(
        path,
        MAX_SHARD_BYTES,
    )?)
}

fn check_format(path: &Path, format: &str) -> anyhow::Result<()> {
    anyhow::ensure!(
        format == FORMAT,
        "{}: shard format {format:?}, this ddev reads {FORMAT:?}",
        path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_parses_from_i_of_n_and_bad_ones_say_why() {
        assert_eq!("1/3".parse(), Ok(Shard { index: 1, count: 3 }));
        for bad in ["3/3", "0/0", "1", "-1/3", "a/b", "0/10001"] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("I/N"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_shards_of_a_study_take_every_run_once() {
        let n = 3;
        let mut all: Vec<usize> = (0..n)
            .flat_map(|i| Shard::select(Some(Shard { index: i, count: n }), 10))
            .collect();
        all.sort();
        assert_eq!(all, Shard::select(None, 10));
    }

    /// A study's arguments: what it runs, and where it writes.
    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Args {
        what: String,
        out: PathBuf,
    }

    impl Arguments for Args {
        fn replace_out(&mut self, out: Option<PathBuf>) -> Option<PathBuf> {
            Some(std::mem::replace(&mut self.out, out.unwrap_or_default()))
        }
    }

    /// The `n` shards of a study of `runs` runs, shard `i` written (and told to write) to
    /// `dirs[i % dirs.len()]`.
    fn write_shards(dirs: &[&Path], what: &str, n: usize, runs: usize) -> Vec<PathBuf> {
        (0..n)
            .map(|i| {
                let s = Shard { index: i, count: n };
                let results: Vec<(usize, u64)> = Shard::select(Some(s), runs)
                    .into_iter()
                    .map(|j| (j, 10 * j as u64))
                    .collect();
                let dir = dirs[i % dirs.len()];
                let args = Args {
                    what: what.into(),
                    out: dir.to_path_buf(),
                };
                write(dir, "limits", s, runs, &args, results).unwrap()
            })
            .collect()
    }

    #[test]
    fn an_exact_value_comes_back_bit_for_bit_nan_included() {
        let v = vec![
            f64::NAN,
            -0.0,
            0.1 + 0.2,
            f64::MIN_POSITIVE / 3.0,
            f64::INFINITY,
        ];
        let text = serde_json::to_string(&Exact(v.clone())).unwrap();
        let back: Exact<Vec<f64>> = serde_json::from_str(&text).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        assert_eq!(bits(&back.0), bits(&v));
        for bad in ["\"0\"", "\"zz\"", "\"0A\""] {
            assert!(
                serde_json::from_str::<Exact<Vec<f64>>>(bad).is_err(),
                "{bad}"
            );
        }
    }

    #[test]
    fn merging_gives_every_result_in_order_and_refuses_an_incomplete_or_mixed_set() {
        let dir = std::env::temp_dir().join(format!("ddev-shard-{}", std::process::id()));
        let files = write_shards(&[&dir], "a", 3, 8);
        assert_eq!(command_of(&files).unwrap(), "limits");
        let (args, got) = read_all::<Args, u64>(&files, "limits", None).unwrap();
        assert_eq!((args.what.as_str(), args.out), ("a", dir.clone()));
        assert_eq!(got, (0..8).map(|j| 10 * j).collect::<Vec<u64>>());
        let e = read_all::<Args, u64>(&files[..2], "limits", None).unwrap_err();
        assert!(e.to_string().contains("shards missing: 2/3"), "{e}");
        let twice = [files[0].clone(), files[0].clone(), files[2].clone()];
        let e = read_all::<Args, u64>(&twice, "limits", None).unwrap_err();
        assert!(e.to_string().contains("both are shard 0/3"), "{e}");
        let e = read_all::<Args, u64>(&files, "tune-ampc", None).unwrap_err();
        assert!(e.to_string().contains("not of `ddev tune-ampc`"), "{e}");
        let other = dir.join("other");
        let mixed = [
            files[0].clone(),
            files[1].clone(),
            write_shards(&[&other], "b", 3, 8)[2].clone(),
        ];
        let e = read_all::<Args, u64>(&mixed, "limits", None).unwrap_err();
        assert!(e.to_string().contains("arguments differ"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn shards_written_to_different_folders_merge_and_differing_arguments_do_not() {
        let dir = std::env::temp_dir().join(format!("ddev-shard-nodes-{}", std::process::id()));
        let nodes: Vec<PathBuf> = (0..3).map(|i| dir.join(format!("node{i}"))).collect();
        let nodes: Vec<&Path> = nodes.iter().map(PathBuf::as_path).collect();
        let files = write_shards(&nodes, "a", 3, 8);
        // the output location is the first file's, or the merge's --out
        let (args, got) = read_all::<Args, u64>(&files, "limits", None).unwrap();
        assert_eq!(
            (args.what.as_str(), args.out),
            ("a", nodes[0].to_path_buf())
        );
        assert_eq!(got, (0..8).map(|j| 10 * j).collect::<Vec<u64>>());
        let reversed: Vec<PathBuf> = files.iter().rev().cloned().collect();
        let (args, _) = read_all::<Args, u64>(&reversed, "limits", None).unwrap();
        assert_eq!(args.out, nodes[2]);
        let merged = dir.join("merged");
        let (args, _) = read_all::<Args, u64>(&files, "limits", Some(merged.clone())).unwrap();
        assert_eq!(args.out, merged);
        // a shard of another study in a folder of its own is still refused, and the field
        // that differs is named
        let other = write_shards(&[&dir.join("other")], "b", 3, 8);
        let mixed = [files[0].clone(), files[1].clone(), other[2].clone()];
        let e = read_all::<Args, u64>(&mixed, "limits", None).unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("arguments differ") && e.contains(" in what "),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
