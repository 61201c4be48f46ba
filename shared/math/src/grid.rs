//! A uniform grid over the plane for neighbour search (cell = R_s), so that
//! finding every pair closer than R_s costs O(N) for a flock of bounded density.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A multiplicative hasher for cell keys (the default SipHash costs more
/// than the distance tests it serves).
#[derive(Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i64(&mut self, i: i64) {
        self.write_u64(i as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

type CellMap = HashMap<(i64, i64), (u32, u32), BuildHasherDefault<CellHasher>>;

/// Points bucketed by cell; rebuilt each step (cheap: one sort).
#[derive(Debug, Default, Clone)]
pub struct Grid {
    cell: f64,
    /// Point indices sorted by (cell, index).
    order: Vec<u32>,
    /// Cell → range in `order`.
    cells: CellMap,
    /// The occupied cells in sorted order (iteration order is deterministic).
    runs: Vec<((i64, i64), u32, u32)>,
    keys: Vec<(i64, i64)>,
}

impl Grid {
    pub fn new(cell: f64) -> Self {
        assert!(cell > 0.0 && cell.is_finite());
        Self {
            cell,
            ..Default::default()
        }
    }

    fn key(&self, p: [f64; 2]) -> (i64, i64) {
        (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        )
    }

    /// Re-buckets the points. Points that are not `active` are left out.
    pub fn rebuild(&mut self, points: &[[f64; 2]], active: impl Fn(usize) -> bool) {
        self.keys.clear();
        self.keys.extend(points.iter().map(|&p| {
            // a non-finite position goes to one far-away cell rather than
            // poisoning the others; the divergence guard reports it
            if p[0].is_finite() && p[1].is_finite() {
                (
                    (p[0] / self.cell).floor() as i64,
                    (p[1] / self.cell).floor() as i64,
                )
            } else {
                (i64::MAX, i64::MAX)
            }
        }));
        self.order.clear();
        self.order
            .extend((0..points.len() as u32).filter(|&i| active(i as usize)));
        let keys = &self.keys;
        self.order.sort_unstable_by_key(|&i| (keys[i as usize], i));
        self.cells.clear();
        self.runs.clear();
        let mut start = 0usize;
        while start < self.order.len() {
            let k = self.keys[self.order[start] as usize];
            let mut end = start + 1;
            while end < self.order.len() && self.keys[self.order[end] as usize] == k {
                end += 1;
            }
            self.cells.insert(k, (start as u32, end as u32));
            self.runs.push((k, start as u32, end as u32));
            start = end;
        }
    }

    /// Calls `f(i, j, d)` once for every unordered pair i < j of active points
    /// with Euclidean distance d < `radius` (radius ≤ cell).
    pub fn for_each_pair_within(
        &self,
        points: &[[f64; 2]],
        radius: f64,
        mut f: impl FnMut(usize, usize, f64),
    ) {
        debug_assert!(radius <= self.cell * (1.0 + 1e-12));
        // half stencil: each pair of cells is visited once, from the cell
        // that comes first
        const FORWARD: [(i64, i64); 4] = [(1, -1), (1, 0), (1, 1), (0, 1)];
        for &((cx, cy), s, e) in &self.runs {
            let run = &self.order[s as usize..e as usize];
            for (a, &i) in run.iter().enumerate() {
                for &j in &run[a + 1..] {
                    let d = dist(points[i as usize], points[j as usize]);
                    if d < radius {
                        let (i, j) = if i < j { (i, j) } else { (j, i) };
                        f(i as usize, j as usize, d);
                    }
                }
            }
            for (dx, dy) in FORWARD {
                let Some(&(s2, e2)) = self.cells.get(&(cx.wrapping_add(dx), cy.wrapping_add(dy)))
                else {
                    continue;
                };
                let other = &self.order[s2 as usize..e2 as usize];
                for &i in run {
                    for &j in other {
                        let d = dist(points[i as usize], points[j as usize]);
                        if d < radius {
                            let (i, j) = if i < j { (i, j) } else { (j, i) };
                            f(i as usize, j as usize, d);
                        }
                    }
                }
            }
        }
    }

    /// Indices of active points within `radius` (≤ cell) of `p`, unordered.
    pub fn for_each_near(
        &self,
        points: &[[f64; 2]],
        p: [f64; 2],
        radius: f64,
        mut f: impl FnMut(usize, f64),
    ) {
        let (cx, cy) = self.key(p);
        for dx in -1..=1i64 {
            for dy in -1..=1i64 {
                if let Some(&(s, e)) = self.cells.get(&(cx.wrapping_add(dx), cy.wrapping_add(dy))) {
                    for a in s..e {
                        let j = self.order[a as usize] as usize;
                        let d = dist(points[j], p);
                        if d < radius {
                            f(j, d);
                        }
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
}
