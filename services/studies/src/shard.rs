//! Studies larger than one machine: `--shard I/N` runs the I-th of N deterministic parts of a
//! study's runs (`ddev compare`, `ddev limits`, `ddev tune-ampc`) and writes their results to a shard file;
//! `ddev merge` reads the N files and writes the study's tables and figures, byte-identical
//! to an unsharded run. A cluster's scheduler distributes the N parts (a Slurm job array, a
//! Kubernetes indexed Job); nothing here schedules.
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

/// Every run's result of a study from its N shard files — each shard once, each run once,
/// all of the same arguments — in run order, with those arguments.
pub fn read_all<A, R>(files: &[PathBuf], command: &str) -> anyhow::Result<(A, Vec<R>)>
where
    A: DeserializeOwned + Serialize,
    R: DeserializeOwned,
{
    let mut study: Option<(A, serde_json::Value, Shard, usize)> = None;
    let mut seen: Vec<Option<PathBuf>> = Vec::new();
    let mut results: Vec<Option<R>> = Vec::new();
    for path in files {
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
        let args_value = serde_json::to_value(&f.args)?;
        match &study {
            None => {
                seen = vec![None; f.shard.count];
                results = (0..f.runs).map(|_| None).collect();
                study = Some((f.args, args_value, f.shard, f.runs));
            }
            Some((_, first_args, first_shard, runs)) => {
                anyhow::ensure!(
                    f.shard.count == first_shard.count && f.runs == *runs,
                    "{}: shard {} of {} runs, but {} is shard {} of {runs} runs",
                    path.display(),
                    f.shard,
                    f.runs,
                    files[0].display(),
                    first_shard
                );
                anyhow::ensure!(
                    args_value == *first_args,
                    "{}: its study's arguments differ from those of {}",
                    path.display(),
                    files[0].display()
                );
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
    let (args, _, shard, _) = study.context("no shard files given")?;
    let missing: Vec<String> = (0..shard.count)
        .filter(|i| seen[*i].is_none())
        .map(|i| format!("{i}/{}", shard.count))
        .collect();
    anyhow::ensure!(missing.is_empty(), "shards missing: {}", missing.join(" "));
    let results: Option<Vec<R>> = results.into_iter().collect();
    let results = results.context("a shard file lacks some of its runs' results")?;
    Ok((args, results))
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

    fn write_shards(dir: &Path, args: &str, n: usize, runs: usize) -> Vec<PathBuf> {
        (0..n)
            .map(|i| {
                let s = Shard { index: i, count: n };
                let results: Vec<(usize, u64)> = Shard::select(Some(s), runs)
                    .into_iter()
                    .map(|j| (j, 10 * j as u64))
                    .collect();
                write(dir, "limits", s, runs, &args.to_string(), results).unwrap()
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
        let files = write_shards(&dir, "a", 3, 8);
        assert_eq!(command_of(&files).unwrap(), "limits");
        let (args, got) = read_all::<String, u64>(&files, "limits").unwrap();
        assert_eq!(args, "a");
        assert_eq!(got, (0..8).map(|j| 10 * j).collect::<Vec<u64>>());
        let e = read_all::<String, u64>(&files[..2], "limits").unwrap_err();
        assert!(e.to_string().contains("shards missing: 2/3"), "{e}");
        let twice = [files[0].clone(), files[0].clone(), files[2].clone()];
        let e = read_all::<String, u64>(&twice, "limits").unwrap_err();
        assert!(e.to_string().contains("both are shard 0/3"), "{e}");
        let e = read_all::<String, u64>(&files, "tune-ampc").unwrap_err();
        assert!(e.to_string().contains("not of `ddev tune-ampc`"), "{e}");
        let other = dir.join("other");
        let mixed = [
            files[0].clone(),
            files[1].clone(),
            write_shards(&other, "b", 3, 8)[2].clone(),
        ];
        let e = read_all::<String, u64>(&mixed, "limits").unwrap_err();
        assert!(e.to_string().contains("arguments differ"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
