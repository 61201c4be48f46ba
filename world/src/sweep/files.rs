//! The sweep's files: `runs.csv` (one row per run), `rates.csv` (one row
//! per combination) and `sweep.json` (the sweep's definition).

use super::{Rates, RunResult, Sweep};
use crate::report::Summary;
use anyhow::{Context, Result};
use std::path::Path;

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

/// A CSV file, created (or truncated).
pub(super) fn create_csv(p: &Path) -> Result<csv::Writer<std::fs::File>> {
    csv::Writer::from_path(p).with_context(|| format!("cannot create {}", p.display()))
}

/// `rates.csv`: under `head` (the combination column and the axes), each
/// combination's number, labels and rates.
pub(super) fn write_rates_csv(
    p: &Path,
    mut head: Vec<String>,
    combinations: &[Vec<String>],
    rates: &[Rates],
) -> Result<()> {
    let mut w = create_csv(p)?;
    head.extend(RATE_COLUMNS.iter().map(|s| s.to_string()));
    w.write_record(&head)?;
    for (c, r) in rates.iter().enumerate() {
        let mut row = vec![c.to_string()];
        row.extend(combinations[c].iter().cloned());
        row.extend(rate_fields(r));
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

impl Sweep {
    fn head(&self) -> Vec<String> {
        std::iter::once("combination".to_string())
            .chain(self.axes.iter().map(|a| a.name.clone()))
            .collect()
    }

    /// Writes `runs.csv`, `rates.csv` and `sweep.json` into `dir`.
    pub fn write(&self, dir: &Path, results: &[RunResult], rates: &[Rates]) -> Result<()> {
        self.write_runs(&dir.join("runs.csv"), results)?;
        self.write_rates(&dir.join("rates.csv"), rates)?;
        std::fs::write(
            dir.join("sweep.json"),
            serde_json::to_string_pretty(&self.definition())? + "\n",
        )?;
        Ok(())
    }

    /// `runs.csv`: the combination, its labels, the seed, the summary.
    fn write_runs(&self, p: &Path, results: &[RunResult]) -> Result<()> {
        let mut w = create_csv(p)?;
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
        Ok(())
    }

    /// `rates.csv`: the combination, its labels, its rates.
    fn write_rates(&self, p: &Path, rates: &[Rates]) -> Result<()> {
        write_rates_csv(p, self.head(), &self.combinations, rates)
    }

    /// `sweep.json`: the scenario, the axes, the seeds, what was skipped.
    fn definition(&self) -> serde_json::Value {
        let mut def = serde_json::json!({
            "scenario": self.scenario.to_string_lossy(),
            "axes": self.axes.iter().map(|a| serde_json::json!({
                "name": a.name,
                "values": a.values.iter().map(|v| v.label.clone()).collect::<Vec<_>>(),
                "edits": a.values.iter().map(|v| v.edits.iter()
                    .map(|(k, x)| format!("{k} = {x}")).collect::<Vec<_>>()).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "seeds": self.seeds,
            "combinations": self.combinations.len(),
            "runs": self.runs_total,
            "skipped": self.skipped.iter().map(|(c, s, why)| serde_json::json!({
                "combination": c, "seed": s, "why": why,
            })).collect::<Vec<_>>(),
        });
        if let Some(shard) = self.shard {
            def["shard"] = serde_json::json!({
                "k": shard.k,
                "n": shard.n,
                "runs": self.jobs.len(),
                "has_leader": self.has_leader,
            });
        }
        def
    }
}
