//! Robot links with hysteresis (SPEC §2 **[decision]**).
//!
//! At t = 0 every pair closer than R_s is linked. Afterwards a new link forms
//! only below `R_s − Δ`, and a link breaks when the distance reaches R_s.
//! With Δ = 0 this is the literal proximity graph of the thesis.
//!
//! The pairs are searched in a Verlet list: every pair closer than R_s + s
//! (s the skin) when the list was built. Until some point has moved s/2
//! from where it was then, no pair outside the list can have come closer
//! than R_s (each end moved less than s/2), so the list is reused and the
//! grid is rebuilt only then. The links come out the same as a fresh
//! search at every step would give, in the same (sorted) order.

use crate::grid::{dist, Grid};

/// The Verlet skin s as a fraction of R_s.
pub const SKIN_OF_R_S: f64 = 0.1;

/// Symmetric link set as sorted adjacency lists (indices from 0).
#[derive(Debug, Clone, Default)]
pub struct Links {
    adj: Vec<Vec<u32>>,
    /// The previous step's lists (kept for their allocations).
    old: Vec<Vec<u32>>,
    r_s: f64,
    delta: f64,
    verlet: Verlet,
}

/// The pair candidates and where the points were when they were found.
#[derive(Debug, Clone, Default)]
struct Verlet {
    skin: f64,
    grid: Grid,
    /// Every pair i < j of finite points closer than R_s + skin at `anchor`,
    /// in lexicographic order.
    pairs: Vec<(u32, u32)>,
    anchor: Vec<[f64; 2]>,
    builds: u64,
}

impl Verlet {
    fn new(r_s: f64) -> Self {
        let skin = SKIN_OF_R_S * r_s;
        Verlet {
            skin,
            grid: Grid::new(r_s + skin),
            ..Default::default()
        }
    }

    /// Whether some point moved too far since the list was built (or a
    /// position is not finite, or there is no list yet).
    fn stale(&self, points: &[[f64; 2]]) -> bool {
        if self.anchor.len() != points.len() || self.builds == 0 {
            return true;
        }
        // a hair below s/2, so that rounding cannot let a pair slip by
        let lim = 0.5 * self.skin * (1.0 - 1e-9);
        let lim2 = lim * lim;
        !points.iter().zip(&self.anchor).all(|(p, a)| {
            let (dx, dy) = (p[0] - a[0], p[1] - a[1]);
            dx * dx + dy * dy <= lim2
        })
    }

    /// Rebuilds the list at `points` (every point, active or not: the
    /// activity is asked when the list is used).
    fn build(&mut self, points: &[[f64; 2]], r_s: f64) {
        self.grid.rebuild(points, |_| true);
        let pairs = &mut self.pairs;
        pairs.clear();
        self.grid
            .for_each_pair_within(points, r_s + self.skin, |i, j, _| {
                pairs.push((i as u32, j as u32));
            });
        pairs.sort_unstable();
        self.anchor.clear();
        self.anchor.extend_from_slice(points);
        self.builds += 1;
    }
}

impl Links {
    /// Links every pair closer than `r_s` among the active points.
    pub fn initial(
        points: &[[f64; 2]],
        r_s: f64,
        delta: f64,
        active: impl Fn(usize) -> bool + Copy,
    ) -> Self {
        Self::initial_with_pairs(points, r_s, delta, active, |_, _, _| {})
    }

    /// [`Links::initial`], calling `pair` for every pair closer than R_s
    /// among the active points (as [`Links::update`]).
    pub fn initial_with_pairs(
        points: &[[f64; 2]],
        r_s: f64,
        delta: f64,
        active: impl Fn(usize) -> bool + Copy,
        pair: impl FnMut(usize, usize, f64),
    ) -> Self {
        let mut l = Self {
            adj: vec![Vec::new(); points.len()],
            old: vec![Vec::new(); points.len()],
            r_s,
            delta,
            verlet: Verlet::new(r_s),
        };
        // at t = 0 a pair links below R_s: the form distance is R_s
        l.relink(points, active, r_s, pair);
        l
    }

    /// One update of the hysteresis rule at new positions. `active` says which
    /// points take part (a removed robot keeps no link). Calls `pair` for
    /// every pair closer than R_s (for metrics that want them), in no
    /// promised order.
    pub fn update(
        &mut self,
        points: &[[f64; 2]],
        active: impl Fn(usize) -> bool + Copy,
        pair: impl FnMut(usize, usize, f64),
    ) {
        self.relink(points, active, self.r_s - self.delta, pair);
    }

    /// The links at `points`: every active pair closer than R_s that was
    /// linked before (it did not reach R_s: no break) or is closer than
    /// `form` (it forms).
    fn relink(
        &mut self,
        points: &[[f64; 2]],
        active: impl Fn(usize) -> bool + Copy,
        form: f64,
        mut pair: impl FnMut(usize, usize, f64),
    ) {
        let r_s = self.r_s;
        if self.verlet.stale(points) {
            self.verlet.build(points, r_s);
        }
        std::mem::swap(&mut self.adj, &mut self.old);
        self.adj.resize_with(points.len(), Vec::new);
        for a in &mut self.adj {
            a.clear();
        }
        let (adj, old) = (&mut self.adj, &self.old);
        // the list is in lexicographic order, so each adjacency list is
        // filled in increasing order: the lower ends first, then the higher
        for &(i, j) in &self.verlet.pairs {
            let (i, j) = (i as usize, j as usize);
            if !(active(i) && active(j)) {
                continue;
            }
            let d = dist(points[i], points[j]);
            if d < r_s {
                pair(i, j, d);
                let kept = || {
                    old.get(i)
                        .is_some_and(|o| o.binary_search(&(j as u32)).is_ok())
                };
                if d < form || kept() {
                    adj[i].push(j as u32);
                    adj[j].push(i as u32);
                }
            }
        }
    }

    /// How many times the pair list was built (for benchmarks).
    pub fn list_builds(&self) -> u64 {
        self.verlet.builds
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

    /// The hysteresis rule written out by brute force over every pair: the
    /// reference the grid and the Verlet list must agree with.
    struct Reference {
        adj: Vec<Vec<u32>>,
    }

    impl Reference {
        fn step(
            &mut self,
            pts: &[[f64; 2]],
            r_s: f64,
            form: f64,
            active: impl Fn(usize) -> bool,
        ) -> Vec<(usize, usize)> {
            let mut pairs = Vec::new();
            let mut adj = vec![Vec::new(); pts.len()];
            for i in 0..pts.len() {
                for j in i + 1..pts.len() {
                    let d = dist(pts[i], pts[j]);
                    if !(active(i) && active(j) && d < r_s) {
                        continue;
                    }
                    pairs.push((i, j));
                    if d < form || self.adj[i].contains(&(j as u32)) {
                        adj[i].push(j as u32);
                        adj[j].push(i as u32);
                    }
                }
            }
            for a in &mut adj {
                a.sort_unstable();
            }
            self.adj = adj;
            pairs
        }
    }

    #[test]
    fn the_verlet_list_gives_the_brute_force_links_and_pairs() {
        let mut rng = crate::random::SplitMix64::new(2026);
        let mut builds = 0;
        for case in 0..24 {
            let n = 2 + (rng.next_u64() % 150) as usize;
            let (r_s, delta) = (3.0, [0.0, 0.3, 1.0][case % 3]);
            let side = [6.0, 15.0, 40.0][(case / 3) % 3];
            let mut pts: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.symmetric(side), rng.symmetric(side)])
                .collect();
            let mut off = vec![false; n];
            let mut reference = Reference {
                adj: vec![Vec::new(); n],
            };
            let mut pairs = Vec::new();
            let act = |off: &[bool], i: usize| !off[i];
            let mut l = Links::initial_with_pairs(
                &pts,
                r_s,
                delta,
                |i| act(&off, i),
                |i, j, _| pairs.push((i, j)),
            );
            let want = reference.step(&pts, r_s, r_s, |i| act(&off, i));
            pairs.sort();
            assert_eq!(pairs, want);
            for step in 0..120 {
                // random motions: most small (the list is reused), some
                // a jump past the skin (it is rebuilt), robots leaving and
                // coming back
                let jump = rng.next_f64() < 0.05;
                for p in pts.iter_mut() {
                    let a = if jump { 1.5 } else { 0.04 };
                    p[0] += rng.symmetric(a);
                    p[1] += rng.symmetric(a);
                }
                if rng.next_f64() < 0.1 {
                    let k = (rng.next_u64() % n as u64) as usize;
                    off[k] = !off[k];
                }
                pairs.clear();
                l.update(
                    &pts,
                    |i| act(&off, i),
                    |i, j, d| {
                        assert_eq!(d, dist(pts[i], pts[j]));
                        pairs.push((i, j));
                    },
                );
                let want = reference.step(&pts, r_s, r_s - delta, |i| act(&off, i));
                pairs.sort();
                assert_eq!(pairs, want, "case {case} step {step}: pairs");
                for i in 0..n {
                    assert_eq!(
                        l.neighbours(i),
                        &reference.adj[i][..],
                        "case {case} step {step}: robot {i}"
                    );
                }
            }
            builds += l.list_builds();
        }
        // the list was reused across steps, not rebuilt at each
        assert!(builds < 24 * 121 / 2, "{builds} builds");
    }
}
