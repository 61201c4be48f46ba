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

use crate::engine::World;
use crate::report::Summary;
use anyhow::{anyhow, bail, Context, Result};
use flock::scenario::Scenario;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use toml_edit::{DocumentMut, Item, Table, TableLike, Value};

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
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub combination: usize,
    pub seed: Option<u64>,
    pub summary: Summary,
}

// ---------------------------------------------------------------- parsing

/// Parses `--seeds`: `a..b` (inclusive), single seeds, comma-separated;
/// sorted, without repeats.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        if part.is_empty() {
            bail!("--seeds `{s}`: empty item");
        }
        let num = |x: &str| -> Result<u64> {
            x.trim()
                .parse::<u64>()
                .map_err(|_| anyhow!("--seeds `{s}`: `{x}` is not a seed (a whole number ≥ 0)"))
        };
        if let Some((a, b)) = part.split_once("..") {
            let b = b.strip_prefix('=').unwrap_or(b);
            let (a, b) = (num(a)?, num(b)?);
            if b < a {
                bail!("--seeds `{s}`: the range {a}..{b} is empty (both ends are included)");
            }
            if b - a >= 10_000_000 {
                bail!("--seeds `{s}`: more than 10⁷ seeds");
            }
            out.extend(a..=b);
        } else {
            out.push(num(part)?);
        }
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Splits `v1,v2,…` at the commas outside brackets, braces and quotes (so
/// that `leader.p=[3.5,2.5],[4,2]` has two values).
fn split_values(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut cur = String::new();
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out
}

/// A value as TOML; a bare word that is not TOML is a string (`sigma`).
fn parse_value(text: &str) -> (Value, String) {
    let t = text.trim();
    match t.parse::<Value>() {
        Ok(v) => {
            let label = match v.as_str() {
                Some(s) => s.to_string(),
                None => t.to_string(),
            };
            (v.decorated("", ""), label)
        }
        Err(_) => (Value::from(t), t.to_string()),
    }
}

/// Parses one `--set key=v1,v2,…`.
pub fn parse_set(s: &str) -> Result<Axis> {
    // the first `=` outside brackets (`robots[id=3].theta=0,1`)
    let mut depth = 0i32;
    let eq = s.char_indices().find_map(|(i, c)| {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            '=' if depth == 0 => return Some(i),
            _ => {}
        }
        None
    });
    let Some((key, values)) = eq.map(|i| (&s[..i], &s[i + 1..])) else {
        bail!("--set `{s}`: expected KEY=V1,V2,… (for example gains.gamma_theta=5,10)");
    };
    let key = key.trim();
    parse_key(key).map_err(|m| anyhow!("--set `{s}`: key `{key}`: {m}"))?;
    if key == "random.seed" {
        bail!("--set `{s}`: give the seeds with --seeds");
    }
    let mut vals = Vec::new();
    for v in split_values(values) {
        if v.trim().is_empty() {
            bail!("--set `{s}`: empty value");
        }
        let (value, label) = parse_value(&v);
        vals.push(AxisValue {
            label,
            edits: vec![(key.to_string(), value)],
        });
    }
    Ok(Axis {
        name: key.to_string(),
        values: vals,
    })
}

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Key(String),
    Index(String, usize),
    Id(String, i64),
}

/// `a.b`, `robots[id=3].theta`, `obstacles[0].radius`.
fn parse_key(key: &str) -> Result<Vec<Seg>, String> {
    if key.is_empty() {
        return Err("empty key".into());
    }
    let mut segs = Vec::new();
    for seg in key.split('.') {
        let ok = |n: &str| {
            !n.is_empty()
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        match seg.find('[') {
            None if ok(seg) => segs.push(Seg::Key(seg.to_string())),
            Some(p) if ok(&seg[..p]) && seg.ends_with(']') => {
                let name = seg[..p].to_string();
                let sel = &seg[p + 1..seg.len() - 1];
                if let Some(id) = sel.strip_prefix("id=") {
                    let id = id
                        .parse()
                        .map_err(|_| format!("`{seg}`: `{id}` is not an id"))?;
                    segs.push(Seg::Id(name, id));
                } else {
                    let i = sel
                        .parse()
                        .map_err(|_| format!("`{seg}`: `{sel}` is not an index"))?;
                    segs.push(Seg::Index(name, i));
                }
            }
            _ => {
                return Err(format!(
                    "`{seg}` is not a key part (name, name[i] or name[id=N])"
                ))
            }
        }
    }
    if !matches!(segs.last(), Some(Seg::Key(_))) {
        return Err("must end with a key, not a table".into());
    }
    Ok(segs)
}

/// Sets `key` to `value` in the document, creating missing tables. A whole
/// number replacing a float stays a float.
pub fn set_key(doc: &mut DocumentMut, key: &str, value: &Value) -> Result<(), String> {
    let segs = parse_key(key)?;
    let mut table: &mut dyn TableLike = doc.as_table_mut();
    let mut path = String::new();
    for (n, seg) in segs.iter().enumerate() {
        if n > 0 {
            path.push('.');
        }
        match seg {
            Seg::Key(name) if n + 1 == segs.len() => {
                path.push_str(name);
                let mut v = value.clone();
                if let (Some(Item::Value(Value::Float(_))), Value::Integer(i)) =
                    (table.get(name), &v)
                {
                    v = Value::from(*i.value() as f64);
                }
                if let Some(Item::Table(_) | Item::ArrayOfTables(_)) = table.get(name) {
                    return Err(format!("`{path}` is a table, not a value"));
                }
                table.insert(name, Item::Value(v.decorated(" ", "")));
                return Ok(());
            }
            Seg::Key(name) => {
                path.push_str(name);
                if table.get(name).is_none() {
                    let mut t = Table::new();
                    t.set_implicit(false);
                    table.insert(name, Item::Table(t));
                }
                let item = table.get_mut(name).expect("just inserted");
                table = item
                    .as_table_like_mut()
                    .ok_or_else(|| format!("`{path}` is not a table"))?;
            }
            Seg::Index(name, _) | Seg::Id(name, _) => {
                path.push_str(name);
                let Some(Item::ArrayOfTables(a)) = table.get_mut(name) else {
                    return Err(format!("`{path}` is not an array of tables ([[{path}]])"));
                };
                let found = match seg {
                    Seg::Index(_, i) => a.get_mut(*i),
                    Seg::Id(_, id) => a
                        .iter_mut()
                        .find(|t| t.get("id").and_then(|v| v.as_integer()) == Some(*id)),
                    Seg::Key(_) => unreachable!(),
                };
                let Some(t) = found else {
                    let sel = match seg {
                        Seg::Index(_, i) => format!("{i}"),
                        Seg::Id(_, id) => format!("id={id}"),
                        Seg::Key(_) => unreachable!(),
                    };
                    return Err(format!("the file has no `{path}[{sel}]`"));
                };
                table = t;
            }
        }
    }
    Ok(())
}

fn resolve(text: &str, path: &Path, allow_disconnected: bool) -> Result<Scenario> {
    let sc = Scenario::from_str(text, path)?;
    if !allow_disconnected {
        if let Some(p) = sc.initial_graph_problem() {
            bail!("{p} (pass --allow-disconnected to run it anyway)");
        }
    }
    Ok(sc)
}

fn apply(doc: &mut DocumentMut, v: &AxisValue) -> Result<()> {
    for (k, val) in &v.edits {
        set_key(doc, k, val).map_err(|m| anyhow!("key `{k}`: {m}"))?;
    }
    Ok(())
}

fn with_seed(doc: &DocumentMut, seed: Option<u64>) -> String {
    let mut d = doc.clone();
    if let Some(s) = seed {
        let s = i64::try_from(s).unwrap_or(i64::MAX);
        set_key(&mut d, "random.seed", &Value::from(s)).expect("random is a table");
        set_key(&mut d, "random.headings", &Value::from(true)).expect("random is a table");
    }
    d.to_string()
}

impl Sweep {
    /// Reads the scenario, parses the axes and checks every run's scenario
    /// before anything runs.
    pub fn new(args: &SweepArgs) -> Result<Self> {
        let path = &args.scenario;
        let text = flock_transport::textfile::read_regular(
            path,
            flock_transport::textfile::MAX_INPUT_BYTES,
        )
        .map_err(|e| {
            crate::exit::BadInput(format!("cannot read scenario file {}: {e}", path.display()))
        })?;
        let base: DocumentMut = text
            .parse()
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let base_sc = resolve(&text, path, true)?;
        let mut axes = Vec::new();
        if !args.reading.is_empty() {
            let mut presets: Vec<ReadingPreset> = Vec::new();
            for p in &args.reading {
                if !presets.contains(p) {
                    presets.push(*p);
                }
            }
            axes.push(Axis {
                name: "reading".into(),
                values: presets
                    .iter()
                    .map(|p| AxisValue {
                        label: p.name().into(),
                        edits: match p {
                            ReadingPreset::Spec => Vec::new(),
                            ReadingPreset::Literal => LITERAL
                                .iter()
                                .map(|(k, v)| (k.to_string(), parse_value(v).0))
                                .collect(),
                        },
                    })
                    .collect(),
            });
        }
        for s in &args.sets {
            let a = parse_set(s)?;
            if axes.iter().any(|b: &Axis| b.name == a.name) {
                bail!("--set `{s}`: key `{}` is swept twice", a.name);
            }
            axes.push(a);
        }
        let seeds = args.seeds.as_deref().map(parse_seeds).transpose()?;
        // each value on its own, so that an error names its --set (with the
        // first seed, if any: a value may need one, e.g. random.position_jitter)
        let first_seed = seeds.as_ref().and_then(|s| s.first().copied());
        for a in &axes {
            for v in &a.values {
                let mut d = base.clone();
                let what = format!("`{}={}`", a.name, v.label);
                apply(&mut d, v).with_context(|| format!("--set {what}"))?;
                Scenario::from_str(&with_seed(&d, first_seed), path)
                    .with_context(|| format!("--set {what} makes {} invalid", path.display()))?;
            }
        }
        // the cartesian product, last axis fastest
        let mut combinations: Vec<Vec<usize>> = vec![Vec::new()];
        for a in &axes {
            combinations = combinations
                .into_iter()
                .flat_map(|c| {
                    (0..a.values.len()).map(move |i| {
                        let mut c = c.clone();
                        c.push(i);
                        c
                    })
                })
                .collect();
        }
        let seed_list: Vec<Option<u64>> = match &seeds {
            Some(s) => s.iter().map(|&s| Some(s)).collect(),
            None => vec![None],
        };
        let mut jobs = Vec::with_capacity(combinations.len() * seed_list.len());
        let mut skipped = Vec::new();
        let mut labels = Vec::with_capacity(combinations.len());
        for (ci, c) in combinations.iter().enumerate() {
            let mut d = base.clone();
            let lab: Vec<String> = c
                .iter()
                .zip(&axes)
                .map(|(&i, a)| a.values[i].label.clone())
                .collect();
            let what = || {
                axes.iter()
                    .zip(&lab)
                    .map(|(a, l)| format!("{}={l}", a.name))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            for (&i, a) in c.iter().zip(&axes) {
                apply(&mut d, &a.values[i])?;
            }
            for &seed in &seed_list {
                let t = with_seed(&d, seed);
                match resolve(&t, path, args.allow_disconnected) {
                    Ok(_) => jobs.push((ci, seed, t)),
                    Err(e) if args.skip_invalid && seed.is_some() => {
                        skipped.push((ci, seed, format!("{e:#}")));
                    }
                    Err(e) => {
                        let mut m = if axes.is_empty() {
                            "the scenario".to_string()
                        } else {
                            format!("combination {ci} ({})", what())
                        };
                        if let Some(s) = seed {
                            write!(
                                m,
                                ", seed {s} (pass --skip-invalid to leave such starts out)"
                            )
                            .ok();
                        }
                        return Err(e.context(m));
                    }
                }
            }
            labels.push(lab);
        }
        Ok(Sweep {
            scenario: path.clone(),
            axes,
            seeds,
            combinations: labels,
            jobs,
            skipped,
            has_leader: base_sc.leader.is_some(),
        })
    }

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

// ---------------------------------------------------------------- running

pub use crate::pipeline::run_summary;

// ---------------------------------------------------------------- rates

/// The success rates of one combination (`rates.csv`). A run that diverged
/// counts as a failure in every success column.
#[derive(Debug, Clone, PartialEq)]
pub struct Rates {
    pub runs: usize,
    /// Ran to the end (no divergence).
    pub completed: f64,
    /// Completed with min C(t) = 1.
    pub connectivity_kept: f64,
    /// Completed with every edge of G(0) kept.
    pub g0_kept: f64,
    /// Completed without collision.
    pub no_collision: f64,
    /// Completed with every flock consensus error below 0.01 from some time on.
    pub consensus: f64,
    /// Median, first and third quartile of that time, over the runs that reached it.
    pub consensus_time: Option<[f64; 3]>,
    /// The same against the leader (scenarios with a leader).
    pub leader_consensus: Option<f64>,
    pub leader_consensus_time: Option<[f64; 3]>,
    /// All of the above at once.
    pub success: f64,
    pub diverged: f64,
}

/// Quantile p of sorted values, linear between closest ranks (R's type 7,
/// numpy's default).
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

fn quartiles(mut xs: Vec<f64>) -> Option<[f64; 3]> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    Some([quantile(&xs, 0.5), quantile(&xs, 0.25), quantile(&xs, 0.75)])
}

impl Rates {
    pub fn of(runs: &[&Summary], has_leader: bool) -> Self {
        let n = runs.len();
        let frac = |f: &dyn Fn(&Summary) -> bool| {
            if n == 0 {
                0.0
            } else {
                runs.iter().filter(|s| f(s)).count() as f64 / n as f64
            }
        };
        let done = |s: &Summary| s.completed && s.diverged.is_none();
        let conn = |s: &Summary| done(s) && s.min_connectivity >= 1.0 - 1e-12;
        let g0 = |s: &Summary| done(s) && s.g0_kept;
        let nocol = |s: &Summary| done(s) && s.collisions == 0;
        let cons = |s: &Summary| done(s) && s.consensus_time.is_some();
        let lcons = |s: &Summary| done(s) && s.leader_consensus_time.is_some();
        let all =
            |s: &Summary| conn(s) && g0(s) && nocol(s) && cons(s) && (!has_leader || lcons(s));
        Rates {
            runs: n,
            completed: frac(&done),
            connectivity_kept: frac(&conn),
            g0_kept: frac(&g0),
            no_collision: frac(&nocol),
            consensus: frac(&cons),
            consensus_time: quartiles(
                runs.iter()
                    .filter(|s| cons(s))
                    .filter_map(|s| s.consensus_time)
                    .collect(),
            ),
            leader_consensus: has_leader.then(|| frac(&lcons)),
            leader_consensus_time: if has_leader {
                quartiles(
                    runs.iter()
                        .filter(|s| lcons(s))
                        .filter_map(|s| s.leader_consensus_time)
                        .collect(),
                )
            } else {
                None
            },
            success: frac(&all),
            diverged: frac(&|s: &Summary| s.diverged.is_some()),
        }
    }
}

// ---------------------------------------------------------------- output

/// Shortest text that reads back to the same f64.
fn num(x: f64) -> String {
    format!("{x:?}")
}

fn opt(x: Option<f64>) -> String {
    x.map(num).unwrap_or_default()
}

/// The columns of `runs.csv` after the combination, the axes and the seed.
pub const RUN_COLUMNS: &[&str] = &[
    "completed",
    "t_end",
    "steps_logged",
    "min_connectivity",
    "g0_edges",
    "g0_kept",
    "collisions",
    "collision_steps",
    "min_pair_distance",
    "min_obstacle_clearance",
    "min_obstacle_clearance_t",
    "max_cohesive_radius",
    "final_err_v",
    "final_err_omega",
    "final_err_theta",
    "final_leader_err_v",
    "final_leader_err_omega",
    "final_leader_err_theta",
    "consensus_time",
    "leader_consensus_time",
    "non_finite",
    "diverged",
    "diverged_t",
    "diverged_robot",
    "diverged_quantity",
];

fn run_fields(s: &Summary) -> Vec<String> {
    let fc = s.final_consensus;
    let lc = s.final_leader_consensus;
    let d = s.diverged.as_ref();
    vec![
        s.completed.to_string(),
        num(s.t_end),
        s.steps_logged.to_string(),
        num(s.min_connectivity),
        s.g0_edges.to_string(),
        s.g0_kept.to_string(),
        s.collisions.to_string(),
        s.collision_steps.to_string(),
        opt(s.min_pair_distance),
        opt(s.min_obstacle_clearance),
        opt(s.min_obstacle_clearance_t),
        num(s.max_cohesive_radius),
        opt(fc.map(|c| c.v)),
        opt(fc.map(|c| c.omega)),
        opt(fc.map(|c| c.theta)),
        opt(lc.map(|c| c.v)),
        opt(lc.map(|c| c.omega)),
        opt(lc.map(|c| c.theta)),
        opt(s.consensus_time),
        opt(s.leader_consensus_time),
        s.non_finite.to_string(),
        d.is_some().to_string(),
        opt(d.map(|d| d.t)),
        d.map(|d| d.robot.to_string()).unwrap_or_default(),
        d.map(|d| d.quantity.clone()).unwrap_or_default(),
    ]
}

/// The columns of `rates.csv` after the combination and the axes.
pub const RATE_COLUMNS: &[&str] = &[
    "runs",
    "completed",
    "connectivity_kept",
    "g0_kept",
    "no_collision",
    "consensus",
    "consensus_time_median",
    "consensus_time_q1",
    "consensus_time_q3",
    "leader_consensus",
    "leader_consensus_time_median",
    "leader_consensus_time_q1",
    "leader_consensus_time_q3",
    "success",
    "diverged",
];

fn rate_fields(r: &Rates) -> Vec<String> {
    let f = |x: f64| format!("{x:.4}");
    let q = |x: Option<[f64; 3]>, i: usize| x.map(|q| format!("{:.3}", q[i])).unwrap_or_default();
    vec![
        r.runs.to_string(),
        f(r.completed),
        f(r.connectivity_kept),
        f(r.g0_kept),
        f(r.no_collision),
        f(r.consensus),
        q(r.consensus_time, 0),
        q(r.consensus_time, 1),
        q(r.consensus_time, 2),
        r.leader_consensus.map(f).unwrap_or_default(),
        q(r.leader_consensus_time, 0),
        q(r.leader_consensus_time, 1),
        q(r.leader_consensus_time, 2),
        f(r.success),
        f(r.diverged),
    ]
}

impl Sweep {
    /// The rates of every combination, in order.
    pub fn rates(&self, results: &[RunResult]) -> Vec<Rates> {
        (0..self.combinations.len())
            .map(|c| {
                let runs: Vec<&Summary> = results
                    .iter()
                    .filter(|r| r.combination == c)
                    .map(|r| &r.summary)
                    .collect();
                Rates::of(&runs, self.has_leader)
            })
            .collect()
    }

    fn head(&self) -> Vec<String> {
        std::iter::once("combination".to_string())
            .chain(self.axes.iter().map(|a| a.name.clone()))
            .collect()
    }

    /// Writes `runs.csv`, `rates.csv` and `sweep.json` into `dir`.
    pub fn write(&self, dir: &Path, results: &[RunResult], rates: &[Rates]) -> Result<()> {
        let p = dir.join("runs.csv");
        let mut w =
            csv::Writer::from_path(&p).with_context(|| format!("cannot create {}", p.display()))?;
        let mut h = self.head();
        h.push("seed".into());
        h.extend(RUN_COLUMNS.iter().map(|s| s.to_string()));
        w.write_record(&h)?;
        for r in results {
            let mut row = vec![r.combination.to_string()];
            row.extend(self.combinations[r.combination].iter().cloned());
            row.push(r.seed.map(|s| s.to_string()).unwrap_or_default());
            row.extend(run_fields(&r.summary));
            w.write_record(&row)?;
        }
        w.flush()?;
        let p = dir.join("rates.csv");
        let mut w =
            csv::Writer::from_path(&p).with_context(|| format!("cannot create {}", p.display()))?;
        let mut h = self.head();
        h.extend(RATE_COLUMNS.iter().map(|s| s.to_string()));
        w.write_record(&h)?;
        for (c, r) in rates.iter().enumerate() {
            let mut row = vec![c.to_string()];
            row.extend(self.combinations[c].iter().cloned());
            row.extend(rate_fields(r));
            w.write_record(&row)?;
        }
        w.flush()?;
        let def = serde_json::json!({
            "scenario": self.scenario.to_string_lossy(),
            "axes": self.axes.iter().map(|a| serde_json::json!({
                "name": a.name,
                "values": a.values.iter().map(|v| v.label.clone()).collect::<Vec<_>>(),
                "edits": a.values.iter().map(|v| v.edits.iter()
                    .map(|(k, x)| format!("{k} = {x}")).collect::<Vec<_>>()).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "seeds": self.seeds,
            "combinations": self.combinations.len(),
            "runs": self.jobs.len(),
            "skipped": self.skipped.iter().map(|(c, s, why)| serde_json::json!({
                "combination": c, "seed": s, "why": why,
            })).collect::<Vec<_>>(),
        });
        std::fs::write(
            dir.join("sweep.json"),
            serde_json::to_string_pretty(&def)? + "\n",
        )?;
        Ok(())
    }

    /// The rates as a text table (what `world sweep` prints).
    pub fn table(&self, rates: &[Rates]) -> String {
        let pct = |x: f64| format!("{:.1}", 100.0 * x);
        let q = |x: Option<[f64; 3]>| {
            x.map(|q| format!("{:.2} [{:.2}, {:.2}]", q[0], q[1], q[2]))
                .unwrap_or_else(|| "—".into())
        };
        let mut head: Vec<String> = vec!["#".into()];
        head.extend(self.axes.iter().map(|a| a.name.clone()));
        head.extend(
            [
                "runs",
                "done %",
                "C=1 %",
                "G(0) %",
                "no coll. %",
                "consensus %",
                "t [s] median [IQR]",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        if self.has_leader {
            head.push("leader cons. %".into());
            head.push("t_leader [s] median [IQR]".into());
        }
        head.push("all %".into());
        head.push("diverged %".into());
        let mut rows = vec![head];
        for (c, r) in rates.iter().enumerate() {
            let mut row = vec![c.to_string()];
            row.extend(self.combinations[c].iter().cloned());
            row.extend([
                r.runs.to_string(),
                pct(r.completed),
                pct(r.connectivity_kept),
                pct(r.g0_kept),
                pct(r.no_collision),
                pct(r.consensus),
                q(r.consensus_time),
            ]);
            if self.has_leader {
                row.push(r.leader_consensus.map(pct).unwrap_or_default());
                row.push(q(r.leader_consensus_time));
            }
            row.push(pct(r.success));
            row.push(pct(r.diverged));
            rows.push(row);
        }
        let widths: Vec<usize> = (0..rows[0].len())
            .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
            .collect();
        let mut o = String::new();
        for r in &rows {
            let line: Vec<String> = r
                .iter()
                .zip(&widths)
                .map(|(c, &w)| format!("{c:>w$}"))
                .collect();
            writeln!(o, "{}", line.join("  ").trim_end()).ok();
        }
        o
    }
}

/// `world sweep`: returns the exit code (0 done, 2 bad input).
pub fn cli(args: SweepArgs) -> Result<i32> {
    let sweep = match Sweep::new(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e:#}");
            return Ok(2);
        }
    };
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
