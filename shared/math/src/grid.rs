//! A uniform grid over the plane for neighbour search (cell ≥ the search
//! radius), so that finding every pair closer than R_s costs O(N) for a
//! flock of bounded density.
//!
//! The points are bucketed by a counting sort into dense cells over the
//! bounding box of the points (two passes over the points, no comparison
//! sort, no hash map); a flock spread so thin that the box would hold far
//! more cells than points falls back to sorted runs of occupied cells
//! searched by bisection. Within a cell the points keep their index order.

/// Most cells of the dense grid per point (and at least this many cells):
/// beyond it, the sparse runs are used.
const DENSE_CELLS_PER_POINT: usize = 8;
const DENSE_CELLS_MIN: usize = 4096;

/// Points bucketed by cell.
#[derive(Debug, Default, Clone)]
pub struct Grid {
    cell: f64,
    /// Point indices by cell (row-major: x fastest), index order within a cell.
    order: Vec<u32>,
    /// Cell key of each point (`None`: left out, inactive or not finite).
    keys: Vec<Option<(i64, i64)>>,
    layout: Layout,
}

#[derive(Debug, Default, Clone)]
enum Layout {
    /// No point.
    #[default]
    Empty,
    /// Cells (x0 + a, y0 + b), a < nx, b < ny: cell c = b nx + a holds
    /// `order[start[c]..start[c + 1]]`.
    Dense {
        x0: i64,
        y0: i64,
        nx: usize,
        ny: usize,
        start: Vec<u32>,
    },
    /// The occupied cells in sorted order, with their ranges in `order`.
    Sparse { runs: Vec<((i64, i64), u32, u32)> },
}

/// Half stencil: each pair of neighbouring cells is visited once, from the
/// cell that comes first.
const FORWARD: [(i64, i64); 4] = [(1, -1), (1, 0), (1, 1), (0, 1)];

impl Grid {
    pub fn new(cell: f64) -> Self {
        assert!(cell > 0.0 && cell.is_finite());
        Self {
            cell,
            ..Default::default()
        }
    }

    /// The cell side.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    fn key(&self, p: [f64; 2]) -> (i64, i64) {
        (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        )
    }

    /// Re-buckets the points. Points that are not `active` are left out, and
    /// so are non-finite ones (they are closer than no radius to anything;
    /// the divergence guard reports them).
    pub fn rebuild(&mut self, points: &[[f64; 2]], active: impl Fn(usize) -> bool) {
        self.keys.clear();
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for (i, &p) in points.iter().enumerate() {
            let k = (p[0].is_finite() && p[1].is_finite() && active(i)).then(|| self.key(p));
            if let Some((x, y)) = k {
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
            }
            self.keys.push(k);
        }
        self.order.clear();
        if lo.0 > hi.0 {
            self.layout = Layout::Empty;
            return;
        }
        let span = |a: i64, b: i64| (b as i128 - a as i128 + 1) as u128;
        let cells = span(lo.0, hi.0).saturating_mul(span(lo.1, hi.1));
        let limit = (points.len() * DENSE_CELLS_PER_POINT).max(DENSE_CELLS_MIN) as u128;
        if cells <= limit {
            self.count_sort(lo, span(lo.0, hi.0) as usize, span(lo.1, hi.1) as usize);
        } else {
            self.sort_runs();
        }
    }

    /// The dense layout: a counting sort of the points by cell (stable, so
    /// the points of a cell stay in index order).
    fn count_sort(&mut self, lo: (i64, i64), nx: usize, ny: usize) {
        let mut start = match std::mem::take(&mut self.layout) {
            Layout::Dense { start, .. } => start,
            _ => Vec::new(),
        };
        start.clear();
        start.resize(nx * ny + 1, 0);
        let cell_of = |(x, y): (i64, i64)| (y - lo.1) as usize * nx + (x - lo.0) as usize;
        for k in self.keys.iter().flatten() {
            start[cell_of(*k) + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let total = start[nx * ny] as usize;
        self.order.resize(total, 0);
        // `start[c]` serves as the fill cursor of cell c, then is restored
        for (i, k) in self.keys.iter().enumerate() {
            if let Some(k) = k {
                let c = cell_of(*k);
                self.order[start[c] as usize] = i as u32;
                start[c] += 1;
            }
        }
        for c in (1..start.len()).rev() {
            start[c] = start[c - 1];
        }
        start[0] = 0;
        self.layout = Layout::Dense {
            x0: lo.0,
            y0: lo.1,
            nx,
            ny,
            start,
        };
    }

    /// The sparse layout: the points sorted by (cell, index), the occupied
    /// cells as runs.
    fn sort_runs(&mut self) {
        let keys = &self.keys;
        self.order
            .extend((0..keys.len() as u32).filter(|&i| keys[i as usize].is_some()));
        self.order.sort_unstable_by_key(|&i| (keys[i as usize], i));
        let mut runs = Vec::new();
        let mut s = 0usize;
        while s < self.order.len() {
            let k = keys[self.order[s] as usize];
            let mut e = s + 1;
            while e < self.order.len() && keys[self.order[e] as usize] == k {
                e += 1;
            }
            if let Some(k) = k {
                runs.push((k, s as u32, e as u32));
            }
            s = e;
        }
        self.layout = Layout::Sparse { runs };
    }

    /// The points of cell `k` (empty when it holds none or is off the grid).
    fn cell_points(&self, k: (i64, i64)) -> &[u32] {
        match &self.layout {
            Layout::Empty => &[],
            Layout::Dense {
                x0,
                y0,
                nx,
                ny,
                start,
            } => {
                let (a, b) = (k.0.wrapping_sub(*x0), k.1.wrapping_sub(*y0));
                if a < 0 || b < 0 || a as usize >= *nx || b as usize >= *ny {
                    return &[];
                }
                let c = b as usize * nx + a as usize;
                &self.order[start[c] as usize..start[c + 1] as usize]
            }
            Layout::Sparse { runs } => match runs.binary_search_by_key(&k, |r| r.0) {
                Ok(r) => &self.order[runs[r].1 as usize..runs[r].2 as usize],
                Err(_) => &[],
            },
        }
    }

    /// Every non-empty cell, in order, with its key.
    fn for_each_cell(&self, mut f: impl FnMut((i64, i64), &[u32])) {
        match &self.layout {
            Layout::Empty => {}
            Layout::Dense {
                x0, y0, nx, start, ..
            } => {
                for c in 0..start.len() - 1 {
                    let (s, e) = (start[c] as usize, start[c + 1] as usize);
                    if s < e {
                        let k = (x0 + (c % nx) as i64, y0 + (c / nx) as i64);
                        f(k, &self.order[s..e]);
                    }
                }
            }
            Layout::Sparse { runs } => {
                for &(k, s, e) in runs {
                    f(k, &self.order[s as usize..e as usize]);
                }
            }
        }
    }

    /// Calls `f(i, j, d)` once for every unordered pair i < j of active points
    /// with Euclidean distance d < `radius` (radius ≤ cell), in no promised
    /// order.
    pub fn for_each_pair_within(
        &self,
        points: &[[f64; 2]],
        radius: f64,
        mut f: impl FnMut(usize, usize, f64),
    ) {
        debug_assert!(radius <= self.cell * (1.0 + 1e-12));
        let mut test = |i: u32, j: u32| {
            let d = dist(points[i as usize], points[j as usize]);
            if d < radius {
                let (i, j) = if i < j { (i, j) } else { (j, i) };
                f(i as usize, j as usize, d);
            }
        };
        self.for_each_cell(|(cx, cy), run| {
            for (a, &i) in run.iter().enumerate() {
                for &j in &run[a + 1..] {
                    test(i, j);
                }
            }
            for (dx, dy) in FORWARD {
                let other = self.cell_points((cx.wrapping_add(dx), cy.wrapping_add(dy)));
                for &i in run {
                    for &j in other {
                        test(i, j);
                    }
                }
            }
        });
    }

    /// Indices of active points within `radius` (≤ cell) of `p`, unordered.
    pub fn for_each_near(
        &self,
        points: &[[f64; 2]],
        p: [f64; 2],
        radius: f64,
        mut f: impl FnMut(usize, f64),
    ) {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return;
        }
        let (cx, cy) = self.key(p);
        for dx in -1..=1i64 {
            for dy in -1..=1i64 {
                for &j in self.cell_points((cx.wrapping_add(dx), cy.wrapping_add(dy))) {
                    let d = dist(points[j as usize], p);
                    if d < radius {
                        f(j as usize, d);
                    }
                }
            }
        }
    }
}

/// Euclidean distance, computed the same way everywhere (so that a pair's
/// distance is bit-identical whichever robot asks).
#[inline]
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    (dx * dx + dy * dy).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_brute_force_pairs() {
        // a deterministic scatter with negative coordinates and cell borders
        let mut pts = Vec::new();
        let mut s: u64 = 12345;
        for _ in 0..400 {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = ((s >> 11) as f64 / (1u64 << 53) as f64) * 40.0 - 20.0;
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = ((s >> 11) as f64 / (1u64 << 53) as f64) * 40.0 - 20.0;
            pts.push([x, y]);
        }
        pts.push([3.0, 3.0]);
        pts.push([6.0, 3.0]); // exactly R_s apart: not a pair (strict)
        let mut g = Grid::new(3.0);
        g.rebuild(&pts, |_| true);
        let mut found = Vec::new();
        g.for_each_pair_within(&pts, 3.0, |i, j, _| found.push((i, j)));
        found.sort();
        let mut brute = Vec::new();
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                if dist(pts[i], pts[j]) < 3.0 {
                    brute.push((i, j));
                }
            }
        }
        assert_eq!(found, brute);
        assert!(!found.contains(&(400, 401)));
        let mut near = Vec::new();
        g.for_each_near(&pts, [0.0, 0.0], 3.0, |j, _| near.push(j));
        near.sort();
        let bn: Vec<usize> = (0..pts.len())
            .filter(|&j| dist(pts[j], [0.0, 0.0]) < 3.0)
            .collect();
        assert_eq!(near, bn);
    }

    #[test]
    fn inactive_points_are_skipped() {
        let pts = vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let mut g = Grid::new(3.0);
        g.rebuild(&pts, |i| i != 1);
        let mut found = Vec::new();
        g.for_each_pair_within(&pts, 3.0, |i, j, _| found.push((i, j)));
        assert_eq!(found, vec![(0, 2)]);
    }

    /// Every pair below `r` by brute force, sorted.
    fn brute(pts: &[[f64; 2]], r: f64, active: impl Fn(usize) -> bool) -> Vec<(usize, usize)> {
        let mut b = Vec::new();
        for i in (0..pts.len()).filter(|&i| active(i)) {
            for j in (i + 1..pts.len()).filter(|&j| active(j)) {
                if dist(pts[i], pts[j]) < r {
                    b.push((i, j));
                }
            }
        }
        b
    }

    #[test]
    fn dense_and_sparse_layouts_find_the_brute_force_pairs() {
        let mut rng = crate::random::SplitMix64::new(7);
        for case in 0..60 {
            let n = 1 + (rng.next_u64() % 300) as usize;
            // from a tight cluster (dense cells) to a thin spread over
            // 10⁶ m (more cells than the dense grid allows: sorted runs)
            let side = [5.0, 40.0, 300.0, 1e6][case % 4];
            let mut pts: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.symmetric(side), rng.symmetric(side)])
                .collect();
            // some points on cell borders, duplicated, or not finite
            if n > 4 {
                pts[0] = [3.0, -3.0];
                pts[1] = [6.0, -3.0];
                pts[2] = pts[3];
                pts[4] = [f64::NAN, 1.0];
            }
            let off = (rng.next_u64() % 7) as usize + 2;
            let active = |i: usize| i % off != 1;
            let mut g = Grid::new(3.0);
            g.rebuild(&pts, active);
            let mut found = Vec::new();
            g.for_each_pair_within(&pts, 3.0, |i, j, d| {
                assert_eq!(d, dist(pts[i], pts[j]));
                found.push((i, j));
            });
            found.sort();
            assert_eq!(found, brute(&pts, 3.0, active), "case {case}");
            let p = [rng.symmetric(side), rng.symmetric(side)];
            let mut near = Vec::new();
            g.for_each_near(&pts, p, 2.5, |j, _| near.push(j));
            near.sort();
            let bn: Vec<usize> = (0..pts.len())
                .filter(|&j| active(j) && dist(pts[j], p) < 2.5)
                .collect();
            assert_eq!(near, bn, "case {case}");
        }
    }
}
