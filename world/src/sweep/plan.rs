//! The sweep's plan: the axes of the command line, their cartesian
//! product, and every run's scenario text, each start checked before
//! anything runs.

use super::axis::{parse_seeds, parse_set, parse_value};
use super::edit::{apply, with_seed};
use super::{Axis, AxisValue, ReadingPreset, Sweep, SweepArgs, LITERAL};
use anyhow::{anyhow, bail, Context, Result};
use flock::scenario::Scenario;
use std::fmt::Write as _;
use std::path::Path;
use toml_edit::DocumentMut;

fn resolve(text: &str, path: &Path, allow_disconnected: bool) -> Result<Scenario> {
    let sc = Scenario::from_str(text, path)?;
    if !allow_disconnected {
        if let Some(p) = sc.initial_graph_problem() {
            bail!("{p} (pass --allow-disconnected to run it anyway)");
        }
    }
    Ok(sc)
}

/// The base scenario's text (a file the user names: bad input if unreadable).
fn read_scenario(path: &Path) -> Result<String> {
    flock_transport::textfile::read_regular(path, flock_transport::textfile::MAX_INPUT_BYTES)
        .map_err(|e| {
            crate::exit::BadInput(format!("cannot read scenario file {}: {e}", path.display()))
                .into()
        })
}

/// The `--reading` axis: each preset once, in the order given.
fn reading_axis(reading: &[ReadingPreset]) -> Axis {
    let mut presets: Vec<ReadingPreset> = Vec::new();
    for p in reading {
        if !presets.contains(p) {
            presets.push(*p);
        }
    }
    Axis {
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
    }
}

/// The axes of the command line: `--reading` first, then every `--set`.
fn axes_of(args: &SweepArgs) -> Result<Vec<Axis>> {
    let mut axes = Vec::new();
    if !args.reading.is_empty() {
        axes.push(reading_axis(&args.reading));
    }
    for s in &args.sets {
        let a = parse_set(s)?;
        if axes.iter().any(|b: &Axis| b.name == a.name) {
            bail!("--set `{s}`: key `{}` is swept twice", a.name);
        }
        axes.push(a);
    }
    Ok(axes)
}

/// Each value on its own, so that an error names its --set (with the
/// first seed, if any: a value may need one, e.g. random.position_jitter).
fn check_values(
    base: &DocumentMut,
    axes: &[Axis],
    first_seed: Option<u64>,
    path: &Path,
) -> Result<()> {
    for a in axes {
        for v in &a.values {
            let mut d = base.clone();
            let what = format!("`{}={}`", a.name, v.label);
            apply(&mut d, v).with_context(|| format!("--set {what}"))?;
            Scenario::from_str(&with_seed(&d, first_seed), path)
                .with_context(|| format!("--set {what} makes {} invalid", path.display()))?;
        }
    }
    Ok(())
}

/// The cartesian product of the axes (value indices), last axis fastest.
fn cartesian(axes: &[Axis]) -> Vec<Vec<usize>> {
    let mut combinations: Vec<Vec<usize>> = vec![Vec::new()];
    for a in axes {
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
    combinations
}

impl Sweep {
    /// Reads the scenario, parses the axes and checks every run's scenario
    /// before anything runs.
    pub fn new(args: &SweepArgs) -> Result<Self> {
        let path = &args.scenario;
        let text = read_scenario(path)?;
        let base: DocumentMut = text
            .parse()
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let base_sc = resolve(&text, path, true)?;
        let axes = axes_of(args)?;
        let seeds = args.seeds.as_deref().map(parse_seeds).transpose()?;
        let first_seed = seeds.as_ref().and_then(|s| s.first().copied());
        check_values(&base, &axes, first_seed, path)?;
        let combinations = cartesian(&axes);
        let mut sweep = Sweep {
            scenario: path.clone(),
            axes,
            seeds,
            combinations: Vec::with_capacity(combinations.len()),
            jobs: Vec::new(),
            skipped: Vec::new(),
            has_leader: base_sc.leader.is_some(),
            shard: None,
            runs_total: 0,
        };
        sweep
            .jobs
            .reserve(combinations.len() * sweep.seed_list().len());
        for c in &combinations {
            sweep.add_combination(&base, c, args)?;
        }
        sweep.runs_total = sweep.jobs.len();
        Ok(sweep)
    }

    /// Every seed, or the scenario's own start (`None`) without `--seeds`.
    fn seed_list(&self) -> Vec<Option<u64>> {
        match &self.seeds {
            Some(s) => s.iter().map(|&s| Some(s)).collect(),
            None => vec![None],
        }
    }

    /// The runs of one combination (value index per axis): one job per
    /// seed whose start passes the checks; a refused start stops the sweep,
    /// or with `--skip-invalid` is left out and noted.
    fn add_combination(&mut self, base: &DocumentMut, c: &[usize], args: &SweepArgs) -> Result<()> {
        let ci = self.combinations.len();
        let mut d = base.clone();
        let labels: Vec<String> = c
            .iter()
            .zip(&self.axes)
            .map(|(&i, a)| a.values[i].label.clone())
            .collect();
        for (&i, a) in c.iter().zip(&self.axes) {
            apply(&mut d, &a.values[i])?;
        }
        for seed in self.seed_list() {
            let t = with_seed(&d, seed);
            match resolve(&t, &self.scenario, args.allow_disconnected) {
                Ok(_) => self.jobs.push((ci, seed, t)),
                Err(e) if args.skip_invalid && seed.is_some() => {
                    self.skipped.push((ci, seed, format!("{e:#}")));
                }
                Err(e) => return Err(e.context(self.refused_start(ci, &labels, seed))),
            }
        }
        self.combinations.push(labels);
        Ok(())
    }

    /// Which start was refused: the combination with its values, the seed.
    fn refused_start(&self, ci: usize, labels: &[String], seed: Option<u64>) -> String {
        let mut m = if self.axes.is_empty() {
            "the scenario".to_string()
        } else {
            let what = self
                .axes
                .iter()
                .zip(labels)
                .map(|(a, l)| format!("{}={l}", a.name))
                .collect::<Vec<_>>()
                .join(" ");
            format!("combination {ci} ({what})")
        };
        if let Some(s) = seed {
            write!(
                m,
                ", seed {s} (pass --skip-invalid to leave such starts out)"
            )
            .ok();
        }
        m
    }
}
