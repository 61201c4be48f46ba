//! The reader of `trajectory.csv`: one pass, step by step, keeping the
//! robots drawn as curves (thinned in time) and the snapshots asked for.

use super::{
    columns, csv_error, damaged, field, line, num, open, Pose, Series, Snapshot, Trajectory,
};
use crate::plot::PlotError;
use std::collections::HashMap;
use std::path::Path;

/// What is kept of `trajectory.csv` while it is read, step by step.
struct TrajAcc<'a> {
    times: &'a [Option<f64>],
    max_robots: usize,
    max_points: usize,
    steps: usize,
    n_robots: usize,
    /// id → index into `series` of the robots drawn as curves
    chosen: HashMap<u32, usize>,
    series: Vec<(u32, Series)>,
    /// Only every `stride`-th step goes into `series`.
    stride: usize,
    kept_last: bool,
    snaps: Vec<Option<Snapshot>>,
}

impl<'a> TrajAcc<'a> {
    /// Nothing read yet.
    fn new(times: &'a [Option<f64>], max_robots: usize, max_points: usize) -> Self {
        TrajAcc {
            times,
            max_robots,
            max_points: max_points.max(4),
            steps: 0,
            n_robots: 0,
            chosen: HashMap::new(),
            series: Vec::new(),
            stride: 1,
            kept_last: false,
            snaps: vec![None; times.len()],
        }
    }

    /// Folds a completed step into what is kept.
    fn end_step(&mut self, t: f64, rows: &[(u32, [f64; 5])]) {
        if self.steps == 0 {
            let mut ids: Vec<u32> = rows.iter().map(|r| r.0).collect();
            ids.sort_unstable();
            ids.dedup();
            self.n_robots = ids.len();
            let m = self.max_robots.max(1);
            let pick: Vec<u32> = if ids.len() <= m {
                ids
            } else {
                (0..m).map(|a| ids[a * ids.len() / m]).collect()
            };
            for (a, id) in pick.into_iter().enumerate() {
                self.chosen.insert(id, a);
                self.series.push((id, Series::default()));
            }
        }
        for (s, want) in self.snaps.iter_mut().zip(self.times) {
            let better = match (s.as_ref(), want) {
                (None, _) | (Some(_), None) => true,
                (Some(b), Some(w)) => (t - w).abs() < (b.t - w).abs(),
            };
            if better {
                *s = Some(Snapshot {
                    t,
                    robots: rows
                        .iter()
                        .map(|&(id, v)| Pose {
                            id,
                            x: v[0],
                            y: v[1],
                            theta: v[2],
                        })
                        .collect(),
                });
            }
        }
        self.kept_last = self.steps.is_multiple_of(self.stride);
        if self.kept_last {
            self.add(t, rows);
            if self.series.iter().any(|s| s.1.len() > 2 * self.max_points) {
                for s in self.series.iter_mut() {
                    s.1.halve();
                }
                self.stride *= 2;
            }
        }
        self.steps += 1;
    }

    fn add(&mut self, t: f64, rows: &[(u32, [f64; 5])]) {
        for &(id, v) in rows {
            if let Some(&a) = self.chosen.get(&id) {
                self.series[a].1.push(t, v);
            }
        }
    }
}

/// A row of `trajectory.csv` past its time: the robot's id and its
/// x, y, θ, v, ω (`cols`: the columns of t, id, x, y, theta, v, omega).
fn robot_row(
    path: &Path,
    rec: &csv::StringRecord,
    cols: &[usize; 7],
) -> Result<(u32, [f64; 5]), PlotError> {
    let id_s = field(path, rec, cols[1], "id")?;
    let id: u32 = id_s.parse().map_err(|_| {
        damaged(
            path,
            format!("line {}: field `id` is `{id_s}`, not a robot id", line(rec)),
        )
    })?;
    let mut v = [0.0; 5];
    for (k, name) in ["x", "y", "theta", "v", "omega"].into_iter().enumerate() {
        v[k] = num(path, rec, cols[2 + k], name)?;
    }
    Ok((id, v))
}

/// Reads `trajectory.csv`. `times` are the snapshot times asked for
/// (`None`: the last step).
pub fn read_trajectory(
    path: &Path,
    times: &[Option<f64>],
    max_robots: usize,
    max_points: usize,
) -> Result<Trajectory, PlotError> {
    let mut r = open(path)?;
    let cols = columns(path, &mut r, ["t", "id", "x", "y", "theta", "v", "omega"])?;
    let mut acc = TrajAcc::new(times, max_robots, max_points);
    // the step being read
    let mut cur_t: Option<f64> = None;
    let mut cur: Vec<(u32, [f64; 5])> = Vec::new();
    let mut cur_line = 0u64;
    let mut first: Option<f64> = None;
    let mut rec = csv::StringRecord::new();
    loop {
        let more = r.read_record(&mut rec).map_err(|e| csv_error(path, e))?;
        let t = if more {
            Some(num(path, &rec, cols[0], "t")?)
        } else {
            None
        };
        if let Some(ct) = cur_t {
            if t != cur_t {
                if let Some(t) = t {
                    if t.is_nan() || t < ct {
                        return Err(damaged(
                            path,
                            format!(
                                "line {}: time t = {t} comes after t = {ct} (line {cur_line})",
                                line(&rec)
                            ),
                        ));
                    }
                }
                acc.end_step(ct, &cur);
                if t.is_some() {
                    cur.clear();
                }
            }
        }
        let Some(t) = t else { break };
        first.get_or_insert(t);
        cur_t = Some(t);
        cur_line = line(&rec);
        cur.push(robot_row(path, &rec, &cols)?);
    }
    let (Some(t_first), Some(t_last)) = (first, cur_t) else {
        return Err(damaged(path, "no rows after the header"));
    };
    if !acc.kept_last {
        acc.add(t_last, &cur);
    }
    Ok(Trajectory {
        n_robots: acc.n_robots,
        robots: acc.series,
        snapshots: acc.snaps.into_iter().flatten().collect(),
        t_first,
        t_last,
        steps: acc.steps,
    })
}
