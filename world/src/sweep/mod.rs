//! Batch studies (`world sweep`): one scenario run over many seeds and
//! parameter values with the in-process engine, in parallel, and the success
//! rates per parameter combination.
//!
//! A sweep is the cartesian product of its axes: the optional `--reading`
//! axis (the SPEC decisions against the literal thesis), then every
//! `--set key=v1,v2,…` in the order given (the last one varies fastest),
//! each combination run for every seed of `--seeds`. A value is applied by
//! editing the parsed TOML document at the scenario file's own key before
//! the scenario is resolved, so any key of the file works, and a bad key or
//! value is refused before anything runs, with the file's own error naming
//! it. A seed sets `[random] seed` and `headings = true`: random initial
//! headings from the documented SplitMix64 (`flock::random`), the same on
//! every machine.
//!
//! Runs are independent; each is the step pipeline of [`crate::run::run`]
//! ([`crate::pipeline::drive`]) with nobody watching ([`run_summary`]).
//! Rows are written in job order (combination, then seed), so the CSVs are
//! the same whatever the number of threads; they hold no wall times.
//!
//! Files of `<out>`: `runs.csv` (one row per run: the combination, its
//! parameter values, the seed and the summary's metrics), `rates.csv` (per
//! combination: the success rates, see [`Rates`]), `sweep.json` (the
//! sweep's definition) and `scenario.toml` (a copy of the base scenario).
//!
//! The pieces: [`axis`] (the command line's seeds and `--set` values),
//! [`edit`] (a value written into the scenario document), [`plan`] (the
//! checked list of runs), [`rates`] (the success rates of a combination),
//! [`files`] (`runs.csv`, `rates.csv`, `sweep.json`), [`table`] (what
//! the command prints) and [`shard`] (a sweep over several machines:
//! `--shard K/N` and `world sweep merge`).

use crate::engine::World;
use crate::report::Summary;
use anyhow::{Context, Result};
use flock::scenario::Scenario;
use rayon::prelude::*;
use std::path::PathBuf;
use toml_edit::Value;

mod axis;
mod edit;
mod files;
mod plan;
mod rates;
mod shard;
mod table;

pub use crate::pipeline::run_summary;
pub use axis::{parse_seeds, parse_set};
pub use edit::set_key;
pub use files::{RATE_COLUMNS, RUN_COLUMNS};
pub use rates::{quantile, Rates, RunFacts};
pub use shard::{merge, merge_cli, parse_shard, MergeArgs, Shard};

/// `world sweep`'s command line.
#[derive(clap::Args, Debug, Clone)]
pub struct SweepArgs {
    /// The base scenario file (TOML).
    pub scenario: PathBuf,
    /// Seeds of the random initial headings: `a..b` (both ends included),
    /// single seeds, or a comma-separated mix (`1..100,200`). Each seed sets
    /// `[random] seed` and `headings = true`. Without it, every combination
    /// runs once with the scenario's own initial state.
    #[arg(long)]
    pub seeds: Option<String>,
    /// A parameter axis: a key of the scenario file and its values,
    /// comma-separated (`gains.gamma_theta=5,10,20`, `apf.argument=euclidean,sigma`,
    /// `reading.sampling=zoh,continuous`, `obstacles[0].radius=0.4,0.8`,
    /// `robots[id=3].theta=0,1`). Values are TOML (a bare word is a
    /// string). Repeat for more axes; the last varies fastest.
    #[arg(long = "set", value_name = "KEY=V1,V2,…")]
    pub sets: Vec<String>,
    /// Readings to compare, comma-separated: `spec` (the scenario as it
    /// is: the SPEC decisions) and `literal` (apf.argument = sigma,
    /// apf.bound = metres, links.hysteresis = 0, reading.heading_wrap =
    /// false, reading.navigation_degree_factor = true,
    /// reading.beta_velocity = scaled); the first axis of the sweep. `--set`
    /// values apply on top.
    #[arg(long, value_delimiter = ',')]
    pub reading: Vec<ReadingPreset>,
    /// Output folder (created; must be empty unless --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite a non-empty output folder.
    #[arg(long)]
    pub force: bool,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar and no table on standard output.
    #[arg(long, short)]
    pub quiet: bool,
    /// Run combinations whose initial proximity graph is not connected (or
    /// whose leader is out of everyone's reach) instead of refusing the sweep.
    #[arg(long)]
    pub allow_disconnected: bool,
    /// Leave out the seeds whose start the scenario checks refuse (jittered
    /// robots that overlap, a disconnected G(0), …) instead of stopping the
    /// sweep: they are not run, not counted in the rates, and listed with
    /// the reason in sweep.json (`skipped`).
    #[arg(long)]
    pub skip_invalid: bool,
    /// Run only part K of N of the sweep (`K/N`, 1 ≤ K ≤ N): the runs
    /// whose index in job order is K − 1 modulo N. The N parts hold every
    /// run once; `world sweep merge <dirs…> --out D` joins their folders
    /// into what one machine would have written.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub shard: Option<Shard>,
}

/// A named bundle of readings (the `--reading` axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReadingPreset {
    /// The scenario file as it is (with the shipped files: the SPEC decisions).
    Spec,
    /// The literal thesis: every key of `LITERAL` set.
    Literal,
}

impl ReadingPreset {
    pub fn name(self) -> &'static str {
        match self {
            ReadingPreset::Spec => "spec",
            ReadingPreset::Literal => "literal",
        }
    }
}

/// The literal thesis reading, as scenario keys (README, "SPEC decisions,
/// and the options that restore the literal thesis"): APF-1 on the σ-norm,
/// APF-2 bounded by R_s in metres, no link hysteresis, raw heading
/// differences, the navigation term times Σ a_ij, Olfati-Saber's scaled
/// β-agent velocity, and no sampled-data safeguard (the thesis has none,
/// docs/model.md §9). A key that does not concern the scenario's algorithm
/// is harmless (APF-1 ignores `apf.bound`, APF-2 `apf.argument`, …). The
/// metrics are left as SPEC §7 defines them (C(t) from the Laplacian), so
/// that the rates of both readings measure the same thing; add
/// `--set reading.connectivity=adjacency` for the literal rank(A).
pub const LITERAL: &[(&str, &str)] = &[
    ("apf.argument", "sigma"),
    ("apf.bound", "metres"),
    ("links.hysteresis", "0.0"),
    ("reading.heading_wrap", "false"),
    ("reading.navigation_degree_factor", "true"),
    ("reading.beta_velocity", "scaled"),
    ("safeguard.enabled", "false"),
];

/// One value of an axis.
#[derive(Debug, Clone)]
pub struct AxisValue {
    /// As it appears in the CSVs (a string without its quotes).
    pub label: String,
    /// The edits it makes (one for a `--set` value, several for a preset).
    pub edits: Vec<(String, Value)>,
}

/// One axis of the sweep.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Column name: the key, or `reading` for the preset axis.
    pub name: String,
    pub values: Vec<AxisValue>,
}

/// A parsed, validated sweep: every run's scenario text, in job order.
#[derive(Debug)]
pub struct Sweep {
    pub scenario: PathBuf,
    pub axes: Vec<Axis>,
    pub seeds: Option<Vec<u64>>,
    /// Labels of each combination (one per axis), in order.
    pub combinations: Vec<Vec<String>>,
    /// (combination index, seed, scenario text), combination-major.
    pub jobs: Vec<(usize, Option<u64>, String)>,
    /// Starts refused with `--skip-invalid`: (combination, seed, why).
    pub skipped: Vec<(usize, Option<u64>, String)>,
    pub has_leader: bool,
    /// With `--shard`: the part of the jobs kept ([`Sweep::keep_shard`]).
    pub shard: Option<Shard>,
    /// The number of runs of the whole sweep (all shards).
    pub runs_total: usize,
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub combination: usize,
    pub seed: Option<u64>,
    pub summary: Summary,
}

impl Sweep {
    /// Runs every job on the current rayon pool, `tick` after each.
    pub fn run(&self, tick: &(dyn Fn() + Sync)) -> Result<Vec<RunResult>> {
        self.jobs
            .par_iter()
            .map(|(c, seed, text)| {
                let sc = Scenario::from_str(text, &self.scenario)?;
                let summary = run_summary(World::new(sc))?;
                tick();
                Ok(RunResult {
                    combination: *c,
                    seed: *seed,
                    summary,
                })
            })
            .collect()
    }
}

/// `world sweep`: returns the exit code (0 done, 2 bad input).
pub fn cli(args: SweepArgs) -> Result<i32> {
    let mut sweep = match Sweep::new(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
    if let Some(shard) = args.shard {
        sweep.keep_shard(shard);
    }
    if args.threads == Some(0) {
        eprintln!("error: --threads must be at least 1");
        return Ok(2);
    }
    // the folder is the sweep's alone while it goes (as a run's is)
    let mut lock = match crate::output::folder::claim(&args.out, args.force) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(2);
        }
    };
    lock.stamp(Some("sweep"))
        .with_context(|| format!("cannot write the lock of {}", args.out.display()))?;
    std::fs::copy(&args.scenario, args.out.join("scenario.toml"))
        .with_context(|| format!("cannot copy the scenario into {}", args.out.display()))?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let total = sweep.jobs.len() as u64;
    let target = if args.quiet {
        indicatif::ProgressDrawTarget::hidden()
    } else {
        indicatif::ProgressDrawTarget::stderr_with_hz(10)
    };
    let bar = indicatif::ProgressBar::with_draw_target(Some(total), target);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} runs (ETA {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let start = std::time::Instant::now();
    let results = pool.install(|| sweep.run(&|| bar.inc(1)))?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let rates = sweep.rates(&results);
    sweep.write(&args.out, &results, &rates)?;
    if !args.quiet {
        print!("{}", sweep.table(&rates));
        println!(
            "{} runs ({} combinations × {} seeds) on {} threads in {wall:.1} s; wrote {}/runs.csv and rates.csv",
            results.len(),
            sweep.combinations.len(),
            sweep.seeds.as_ref().map_or(1, |s| s.len()),
            pool.current_num_threads(),
            args.out.display()
        );
    }
    if !sweep.skipped.is_empty() {
        eprintln!(
            "warning: {} start(s) refused and left out (--skip-invalid); the reasons are in {}",
            sweep.skipped.len(),
            args.out.join("sweep.json").display()
        );
    }
    Ok(0)
}
