//! A sweep over several machines: `world sweep … --shard K/N` runs the
//! K-th of N disjoint parts of the sweep (the runs, in job order, whose
//! index is K − 1 modulo N: every run in exactly one part, the parts as
//! even as can be), and `world sweep merge <dirs…> --out D` joins the N
//! folders into the `runs.csv`, `rates.csv` and `sweep.json` one machine
//! would have written, byte for byte.
//!
//! Every shard plans the whole sweep (the same checks, the same skipped
//! starts) and writes the whole sweep's definition in its `sweep.json`,
//! with a `shard` entry (K, N, its number of runs, whether the scenario
//! has a leader). The merge refuses folders of different sweeps (their
//! definitions or scenario files differ), a shard given twice and a
//! missing one.

use super::files::{create_csv, write_rates_csv};
use super::rates::{Rates, RunFacts};
use super::Sweep;
use crate::exit::BadInput;
use anyhow::{Context, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Part `k` of `n` (1 ≤ k ≤ n).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    /// Whether job number `job` (in job order, from 0) is this part's.
    pub fn holds(&self, job: usize) -> bool {
        job % self.n == self.k - 1
    }
}

/// Parses `--shard K/N`.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let bad = || format!("`{s}` is not K/N with 1 ≤ K ≤ N (for example 2/8)");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok(Shard { k, n })
}

impl Sweep {
    /// Keeps only the jobs of `shard` (the plan, and so the definition,
    /// stays the whole sweep's).
    pub fn keep_shard(&mut self, shard: Shard) {
        let jobs = std::mem::take(&mut self.jobs);
        self.jobs = jobs
            .into_iter()
            .enumerate()
            .filter(|(j, _)| shard.holds(*j))
            .map(|(_, job)| job)
            .collect();
        self.shard = Some(shard);
    }
}

/// `world sweep merge`'s command line.
#[derive(clap::Parser, Debug)]
#[command(
    name = "world sweep merge",
    bin_name = "world sweep merge",
    about = "Join the folders of `world sweep … --shard K/N` (every K of 1..N once) into the runs.csv, rates.csv and sweep.json one machine would have written"
)]
pub struct MergeArgs {
    /// The shards' output folders.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder (created; must be empty unless --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite a non-empty output folder.
    #[arg(long)]
    pub force: bool,
}

/// One shard's folder, read.
struct ShardDir {
    dir: PathBuf,
    /// The sweep's definition (its `sweep.json` without `shard`).
    definition: Value,
    shard: Shard,
    runs: usize,
    has_leader: bool,
    scenario: Vec<u8>,
}

fn bad(m: String) -> anyhow::Error {
    BadInput(m).into()
}

fn read_shard_dir(dir: &Path) -> Result<ShardDir> {
    let p = dir.join("sweep.json");
    let text = std::fs::read_to_string(&p)
        .map_err(|e| bad(format!("{}: {e} (is it a sweep's folder?)", p.display())))?;
    let mut definition: Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("{}: not a sweep's definition: {e}", p.display())))?;
    let entry = definition.as_object_mut().and_then(|m| m.remove("shard"));
    let Some(entry) = entry else {
        return Err(bad(format!(
            "{}: not a shard (made without --shard)",
            dir.display()
        )));
    };
    let num = |k: &str| entry[k].as_u64().map(|x| x as usize);
    let (Some(k), Some(n), Some(runs), Some(has_leader)) = (
        num("k"),
        num("n"),
        num("runs"),
        entry["has_leader"].as_bool(),
    ) else {
        return Err(bad(format!("{}: a damaged shard entry", p.display())));
    };
    let s = dir.join("scenario.toml");
    let scenario = std::fs::read(&s).map_err(|e| bad(format!("{}: {e}", s.display())))?;
    Ok(ShardDir {
        dir: dir.to_path_buf(),
        definition,
        shard: Shard { k, n },
        runs,
        has_leader,
        scenario,
    })
}

/// The shards are those of one sweep, each of 1..N exactly once.
fn check_complete(shards: &[ShardDir]) -> Result<()> {
    let first = &shards[0];
    let n = first.shard.n;
    let mut seen: BTreeMap<usize, &Path> = BTreeMap::new();
    for s in shards {
        if s.definition != first.definition || s.scenario != first.scenario || s.shard.n != n {
            return Err(bad(format!(
                "{} and {} are shards of different sweeps (their sweep.json or scenario.toml differ)",
                first.dir.display(),
                s.dir.display()
            )));
        }
        if let Some(other) = seen.insert(s.shard.k, &s.dir) {
            return Err(bad(format!(
                "shard {}/{n} is given twice: {} and {}",
                s.shard.k,
                other.display(),
                s.dir.display()
            )));
        }
    }
    let missing: Vec<String> = (1..=n)
        .filter(|k| !seen.contains_key(k))
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!("shard(s) {} missing", missing.join(", "))));
    }
    Ok(())
}

/// The rows of every shard's runs.csv (one header for all), in job order:
/// combination, then seed.
fn joined_rows(shards: &[ShardDir]) -> Result<(csv::StringRecord, Vec<csv::StringRecord>)> {
    let mut header: Option<csv::StringRecord> = None;
    let mut rows = Vec::new();
    for s in shards {
        let p = s.dir.join("runs.csv");
        let mut r = csv::Reader::from_path(&p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
        let h = r
            .headers()
            .map_err(|e| bad(format!("{}: {e}", p.display())))?
            .clone();
        if header.as_ref().is_some_and(|x| *x != h) {
            return Err(bad(format!(
                "{}: other columns than the first shard's",
                p.display()
            )));
        }
        header = Some(h);
        let before = rows.len();
        for rec in r.records() {
            rows.push(rec.map_err(|e| bad(format!("{}: {e}", p.display())))?);
        }
        if rows.len() - before != s.runs {
            return Err(bad(format!(
                "{}: {} runs, its sweep.json says {} (an unfinished shard?)",
                p.display(),
                rows.len() - before,
                s.runs
            )));
        }
    }
    let header = header.expect("at least one shard");
    let seed_at = header
        .iter()
        .position(|c| c == "seed")
        .ok_or_else(|| bad("runs.csv has no seed column".into()))?;
    let key = |r: &csv::StringRecord| -> Option<(usize, Option<u64>)> {
        let c = r.get(0)?.parse().ok()?;
        let seed = match r.get(seed_at)? {
            "" => None,
            s => Some(s.parse().ok()?),
        };
        Some((c, seed))
    };
    let mut keyed = Vec::with_capacity(rows.len());
    for r in rows {
        let k = key(&r).ok_or_else(|| {
            bad(format!(
                "a row of runs.csv without combination or seed: {r:?}"
            ))
        })?;
        keyed.push((k, r));
    }
    keyed.sort_by_key(|(k, _)| *k);
    if let Some(w) = keyed.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(bad(format!("run {:?} is in two shards", w[0].0)));
    }
    Ok((header, keyed.into_iter().map(|(_, r)| r).collect()))
}

/// What the rates count of a row of runs.csv.
fn facts_of(header: &csv::StringRecord, r: &csv::StringRecord) -> Result<RunFacts> {
    let col = |name: &str| -> Result<&str> {
        header
            .iter()
            .position(|c| c == name)
            .and_then(|i| r.get(i))
            .ok_or_else(|| bad(format!("runs.csv has no column {name}")))
    };
    let flag = |name: &str| -> Result<bool> {
        col(name)?
            .parse()
            .map_err(|_| bad(format!("runs.csv: {name} is not true or false")))
    };
    let opt = |name: &str| -> Result<Option<f64>> {
        match col(name)? {
            "" => Ok(None),
            x => x
                .parse()
                .map(Some)
                .map_err(|_| bad(format!("runs.csv: {name} `{x}` is not a number"))),
        }
    };
    Ok(RunFacts {
        completed: flag("completed")?,
        diverged: flag("diverged")?,
        min_connectivity: opt("min_connectivity")?.unwrap_or(f64::NAN),
        g0_kept: flag("g0_kept")?,
        collisions: col("collisions")?
            .parse()
            .map_err(|_| bad("runs.csv: collisions is not a count".into()))?,
        consensus_time: opt("consensus_time")?,
        leader_consensus_time: opt("leader_consensus_time")?,
    })
}

/// The axes' names and every combination's labels, from the definition
/// (the cartesian product of the axes' values, the last fastest).
fn combinations_of(def: &Value) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let damaged = || bad("sweep.json: damaged axes".into());
    let mut names = Vec::new();
    let mut combinations: Vec<Vec<String>> = vec![Vec::new()];
    for a in def["axes"].as_array().ok_or_else(damaged)? {
        names.push(a["name"].as_str().ok_or_else(damaged)?.to_string());
        let values: Vec<String> = a["values"]
            .as_array()
            .ok_or_else(damaged)?
            .iter()
            .map(|v| v.as_str().map(String::from).ok_or_else(damaged))
            .collect::<Result<_>>()?;
        combinations = combinations
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push(v.clone());
                    c
                })
            })
            .collect();
    }
    if def["combinations"].as_u64() != Some(combinations.len() as u64) {
        return Err(damaged());
    }
    Ok((names, combinations))
}

/// Joins the shards (see the module's documentation); the number of runs.
pub fn merge(args: &MergeArgs) -> Result<usize> {
    let shards: Vec<ShardDir> = args
        .dirs
        .iter()
        .map(|d| read_shard_dir(d))
        .collect::<Result<_>>()?;
    check_complete(&shards)?;
    let (header, rows) = joined_rows(&shards)?;
    let def = &shards[0].definition;
    if def["runs"].as_u64() != Some(rows.len() as u64) {
        return Err(bad(format!(
            "the shards hold {} runs, the sweep has {}",
            rows.len(),
            def["runs"]
        )));
    }
    let (axes, combinations) = combinations_of(def)?;
    let mut facts: Vec<Vec<RunFacts>> = vec![Vec::new(); combinations.len()];
    for r in &rows {
        let c: usize = r[0]
            .parse()
            .map_err(|_| bad("runs.csv: a bad combination".into()))?;
        let slot = facts
            .get_mut(c)
            .ok_or_else(|| bad(format!("runs.csv: no combination {c}")))?;
        slot.push(facts_of(&header, r)?);
    }
    let has_leader = shards[0].has_leader;
    let rates: Vec<Rates> = facts
        .iter()
        .map(|f| Rates::of_facts(f, has_leader))
        .collect();

    let mut lock =
        crate::output::folder::claim(&args.out, args.force).map_err(|e| bad(e.to_string()))?;
    lock.stamp(Some("sweep"))
        .with_context(|| format!("cannot write the lock of {}", args.out.display()))?;
    let mut w = create_csv(&args.out.join("runs.csv"))?;
    w.write_record(&header)?;
    for r in &rows {
        w.write_record(r)?;
    }
    w.flush()?;
    let head: Vec<String> = std::iter::once("combination".to_string())
        .chain(axes)
        .collect();
    write_rates_csv(&args.out.join("rates.csv"), head, &combinations, &rates)?;
    std::fs::write(
        args.out.join("sweep.json"),
        serde_json::to_string_pretty(def)? + "\n",
    )?;
    std::fs::write(args.out.join("scenario.toml"), &shards[0].scenario)?;
    Ok(rows.len())
}

/// `world sweep merge`: returns the exit code (0 done, 2 bad input).
pub fn merge_cli(args: MergeArgs) -> Result<i32> {
    match merge(&args) {
        Ok(n) => {
            println!(
                "{n} runs of {} shards; wrote {}/runs.csv and rates.csv",
                args.dirs.len(),
                args.out.display()
            );
            Ok(crate::exit::OK)
        }
        Err(e) if crate::exit::code_of(&e) == crate::exit::BAD_INPUT => {
            eprintln!("error: {e:#}");
            Ok(crate::exit::BAD_INPUT)
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_is_k_of_n_and_the_parts_hold_every_job_once() {
        assert_eq!(parse_shard("2/8"), Ok(Shard { k: 2, n: 8 }));
        for bad in ["0/3", "4/3", "3", "a/3", "1/0", ""] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
        let n = 3;
        for job in 0..10 {
            let holders = (1..=n).filter(|&k| Shard { k, n }.holds(job)).count();
            assert_eq!(holders, 1, "job {job}");
        }
    }
}
