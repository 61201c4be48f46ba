//! The success rates of one combination of the sweep (`rates.csv`).

use super::{RunResult, Sweep};
use crate::report::Summary;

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

/// What the rates count of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunFacts {
    pub completed: bool,
    pub diverged: bool,
    pub min_connectivity: f64,
    pub g0_kept: bool,
    pub collisions: u64,
    pub consensus_time: Option<f64>,
    pub leader_consensus_time: Option<f64>,
}

impl RunFacts {
    pub fn of(s: &Summary) -> Self {
        RunFacts {
            completed: s.completed,
            diverged: s.diverged.is_some(),
            min_connectivity: s.min_connectivity,
            g0_kept: s.g0_kept,
            collisions: s.collisions,
            consensus_time: s.consensus_time,
            leader_consensus_time: s.leader_consensus_time,
        }
    }
}

impl Rates {
    pub fn of(runs: &[&Summary], has_leader: bool) -> Self {
        let facts: Vec<RunFacts> = runs.iter().map(|s| RunFacts::of(s)).collect();
        Self::of_facts(&facts, has_leader)
    }

    /// The rates of runs known by what they count (the summaries of a
    /// sweep, or the rows of runs.csv read back: `world sweep merge`).
    pub fn of_facts(runs: &[RunFacts], has_leader: bool) -> Self {
        let n = runs.len();
        let frac = |f: &dyn Fn(&RunFacts) -> bool| {
            if n == 0 {
                0.0
            } else {
                runs.iter().filter(|s| f(s)).count() as f64 / n as f64
            }
        };
        let done = |s: &RunFacts| s.completed && !s.diverged;
        let conn = |s: &RunFacts| done(s) && s.min_connectivity >= 1.0 - 1e-12;
        let g0 = |s: &RunFacts| done(s) && s.g0_kept;
        let nocol = |s: &RunFacts| done(s) && s.collisions == 0;
        let cons = |s: &RunFacts| done(s) && s.consensus_time.is_some();
        let lcons = |s: &RunFacts| done(s) && s.leader_consensus_time.is_some();
        let all =
            |s: &RunFacts| conn(s) && g0(s) && nocol(s) && cons(s) && (!has_leader || lcons(s));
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
            diverged: frac(&|s: &RunFacts| s.diverged),
        }
    }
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
}
