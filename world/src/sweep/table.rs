//! The rates as the text table `world sweep` prints.

use super::{Rates, Sweep};
use std::fmt::Write as _;

impl Sweep {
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
