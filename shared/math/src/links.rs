//! Robot links with hysteresis (SPEC §2 **[decision]**).
//!
//! At t = 0 every pair closer than R_s is linked. Afterwards a new link forms
//! only below `R_s − Δ`, and a link breaks when the distance reaches R_s.
//! With Δ = 0 this is the literal proximity graph of the thesis.

use crate::grid::{dist, Grid};

/// Symmetric link set as sorted adjacency lists (indices from 0).
#[derive(Debug, Clone, Default)]
pub struct Links {
    adj: Vec<Vec<u32>>,
    grid: Grid,
    r_s: f64,
    delta: f64,
    fresh: Vec<(u32, u32)>,
}

impl Links {
    /// Links every pair closer than `r_s` among the active points.
    pub fn initial(
        points: &[[f64; 2]],
        r_s: f64,
        delta: f64,
        active: impl Fn(usize) -> bool + Copy,
    ) -> Self {
        let mut l = Self {
            adj: vec![Vec::new(); points.len()],
            grid: Grid::new(r_s),
            r_s,
            delta,
            fresh: Vec::new(),
        };
        l.grid.rebuild(points, active);
        let adj = &mut l.adj;
        l.grid.for_each_pair_within(points, r_s, |i, j, _| {
            adj[i].push(j as u32);
            adj[j].push(i as u32);
        });
        for a in &mut l.adj {
            a.sort_unstable();
        }
        l
    }

    /// One update of the hysteresis rule at new positions. `active` says which
    /// points take part (a removed robot keeps no link). Calls `pair` for
    /// every pair closer than R_s (for metrics that want them).
    pub fn update(
        &mut self,
        points: &[[f64; 2]],
        active: impl Fn(usize) -> bool + Copy,
        mut pair: impl FnMut(usize, usize, f64),
    ) {
        let r_s = self.r_s;
        // break: distance reached R_s, or an end left the world
        for (i, a) in self.adj.iter_mut().enumerate() {
            if !active(i) {
                a.clear();
                continue;
            }
            a.retain(|&j| active(j as usize) && dist(points[i], points[j as usize]) < r_s);
        }
        // form: distance below R_s − Δ (collected first: the lists must stay
        // sorted while they are searched)
        self.grid.rebuild(points, active);
        let form = r_s - self.delta;
        let adj = &self.adj;
        let fresh = &mut self.fresh;
        fresh.clear();
        self.grid.for_each_pair_within(points, r_s, |i, j, d| {
            pair(i, j, d);
            if d < form && adj[i].binary_search(&(j as u32)).is_err() {
                fresh.push((i as u32, j as u32));
            }
        });
        for &(i, j) in &self.fresh {
            self.adj[i as usize].push(j);
            self.adj[j as usize].push(i);
        }
        for &(i, j) in &self.fresh {
            for k in [i, j] {
                let a = &mut self.adj[k as usize];
                if !a.is_sorted() {
                    a.sort_unstable();
                }
            }
        }
    }

    /// The grid built at the last update (positions of that update).
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Sorted neighbour indices of robot `i`.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        &self.adj[i]
    }

    pub fn are_linked(&self, i: usize, j: usize) -> bool {
        self.adj[i].binary_search(&(j as u32)).is_ok()
    }

    pub fn len(&self) -> usize {
        self.adj.len()
    }

    pub fn is_empty(&self) -> bool {
        self.adj.is_empty()
    }

    /// Every link once, as (i, j) with i < j, in order.
    pub fn edges(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.adj.iter().enumerate().flat_map(|(i, a)| {
            a.iter()
                .map(move |&j| (i, j as usize))
                .filter(|&(i, j)| i < j)
        })
    }

    pub fn edge_count(&self) -> usize {
        self.adj.iter().map(Vec::len).sum::<usize>() / 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis_rules() {
        let all = |_: usize| true;
        // two robots 2.9 m apart: linked at t = 0 (strictly below R_s)
        let mut pts = vec![[0.0, 0.0], [2.9, 0.0], [10.0, 0.0]];
        let mut l = Links::initial(&pts, 3.0, 0.3, all);
        assert!(l.are_linked(0, 1));
        assert!(!l.are_linked(1, 2));
        // an existing link survives up to just below R_s
        pts[1][0] = 2.999;
        l.update(&pts, all, |_, _, _| {});
        assert!(l.are_linked(0, 1) && l.are_linked(1, 0));
        // and breaks when the distance reaches R_s
        pts[1][0] = 3.0;
        l.update(&pts, all, |_, _, _| {});
        assert!(!l.are_linked(0, 1));
        // inside the disc again but not below R_s − Δ: no new link
        pts[1][0] = 2.8;
        l.update(&pts, all, |_, _, _| {});
        assert!(!l.are_linked(0, 1));
        pts[1][0] = 2.7000001;
        l.update(&pts, all, |_, _, _| {});
        assert!(!l.are_linked(0, 1));
        // below R_s − Δ: it forms
        pts[1][0] = 2.69;
        l.update(&pts, all, |_, _, _| {});
        assert!(l.are_linked(0, 1) && l.are_linked(1, 0));
        assert_eq!(l.edge_count(), 1);
        assert_eq!(l.edges().collect::<Vec<_>>(), vec![(0, 1)]);
    }

    #[test]
    fn many_links_forming_at_once_are_not_duplicated() {
        let all = |_: usize| true;
        // a far-apart line that collapses into a tight cluster in one update
        let mut pts: Vec<[f64; 2]> = (0..12).map(|i| [i as f64 * 10.0, 0.0]).collect();
        let mut l = Links::initial(&pts, 3.0, 0.3, all);
        assert_eq!(l.edge_count(), 0);
        for (i, p) in pts.iter_mut().enumerate() {
            *p = [0.1 * i as f64, 0.05 * (i % 3) as f64];
        }
        l.update(&pts, all, |_, _, _| {});
        assert_eq!(l.edge_count(), 66);
        for i in 0..12 {
            let n = l.neighbours(i);
            assert_eq!(n.len(), 11);
            assert!(n.windows(2).all(|w| w[0] < w[1]), "{n:?}");
        }
        // a second update changes nothing
        l.update(&pts, all, |_, _, _| {});
        assert_eq!(l.edge_count(), 66);
    }

    #[test]
    fn without_hysteresis_it_is_the_proximity_graph() {
        let all = |_: usize| true;
        let mut pts = vec![[0.0, 0.0], [3.5, 0.0]];
        let mut l = Links::initial(&pts, 3.0, 0.0, all);
        assert!(!l.are_linked(0, 1));
        pts[1][0] = 2.9999;
        l.update(&pts, all, |_, _, _| {});
        assert!(l.are_linked(0, 1));
    }

    #[test]
    fn inactive_robots_lose_their_links() {
        let pts = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let mut l = Links::initial(&pts, 3.0, 0.3, |_| true);
        assert_eq!(l.edge_count(), 3);
        l.update(&pts, |i| i != 1, |_, _, _| {});
        assert_eq!(l.neighbours(0), &[2]);
        assert!(l.neighbours(1).is_empty());
    }
}
