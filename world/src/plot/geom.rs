//! Plane geometry for the figures: shapes in metres, clipping to the view
//! (plotters does not clip), equal-aspect views, the links of a snapshot.

use std::collections::HashMap;

pub type P = (f64, f64);

/// An axis-aligned rectangle in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
}

impl Rect {
    /// The smallest rectangle holding every point (`None` if there is no
    /// finite point).
    pub fn around(points: impl IntoIterator<Item = P>) -> Option<Rect> {
        let mut r: Option<Rect> = None;
        for (x, y) in points {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            r = Some(match r {
                None => Rect {
                    x0: x,
                    x1: x,
                    y0: y,
                    y1: y,
                },
                Some(r) => Rect {
                    x0: r.x0.min(x),
                    x1: r.x1.max(x),
                    y0: r.y0.min(y),
                    y1: r.y1.max(y),
                },
            });
        }
        r
    }

    pub fn union(self, o: Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            x1: self.x1.max(o.x1),
            y0: self.y0.min(o.y0),
            y1: self.y1.max(o.y1),
        }
    }

    pub fn grow(self, m: f64) -> Rect {
        Rect {
            x0: self.x0 - m,
            x1: self.x1 + m,
            y0: self.y0 - m,
            y1: self.y1 + m,
        }
    }

    pub fn contains(&self, (x, y): P) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }

    /// Distance from a point to the rectangle (0 inside).
    pub fn distance(&self, (x, y): P) -> f64 {
        let dx = (self.x0 - x).max(0.0).max(x - self.x1);
        let dy = (self.y0 - y).max(0.0).max(y - self.y1);
        dx.hypot(dy)
    }

    /// Widens the shorter side so that one metre has the same length in x
    /// and y on a plotting area of `w` × `h` pixels.
    pub fn equal_aspect(self, w: u32, h: u32) -> Rect {
        let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
        let (dx, dy) = ((self.x1 - self.x0).max(1e-9), (self.y1 - self.y0).max(1e-9));
        let s = (dx / w).max(dy / h);
        let (cx, cy) = ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0);
        Rect {
            x0: cx - s * w / 2.0,
            x1: cx + s * w / 2.0,
            y0: cy - s * h / 2.0,
            y1: cy + s * h / 2.0,
        }
    }
}

/// The segment a–b cut to `r` (Liang–Barsky).
pub fn clip_segment(r: &Rect, a: P, b: P) -> Option<(P, P)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (p, q) in [
        (-dx, a.0 - r.x0),
        (dx, r.x1 - a.0),
        (-dy, a.1 - r.y0),
        (dy, r.y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// A polyline cut to `r`: the pieces inside.
pub fn clip_polyline(r: &Rect, pts: &[P]) -> Vec<Vec<P>> {
    let mut out: Vec<Vec<P>> = Vec::new();
    let mut cur: Vec<P> = Vec::new();
    for w in pts.windows(2) {
        match clip_segment(r, w[0], w[1]) {
            Some((a, b)) => {
                if cur.last() != Some(&a) {
                    if cur.len() >= 2 {
                        out.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
            }
            None => {
                if cur.len() >= 2 {
                    out.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

/// A polygon cut to `r` (Sutherland–Hodgman); empty when nothing is inside.
pub fn clip_polygon(r: &Rect, pts: &[P]) -> Vec<P> {
    let mut poly: Vec<P> = pts.to_vec();
    type Inside = fn(&Rect, P) -> bool;
    type Cut = fn(&Rect, P, P) -> P;
    let edges: [(Inside, Cut); 4] = [
        (|r, p| p.0 >= r.x0, |r, a, b| at_x(a, b, r.x0)),
        (|r, p| p.0 <= r.x1, |r, a, b| at_x(a, b, r.x1)),
        (|r, p| p.1 >= r.y0, |r, a, b| at_y(a, b, r.y0)),
        (|r, p| p.1 <= r.y1, |r, a, b| at_y(a, b, r.y1)),
    ];
    for (inside, cut) in edges {
        if poly.is_empty() {
            break;
        }
        let input = std::mem::take(&mut poly);
        let mut prev = *input.last().unwrap();
        for &p in &input {
            match (inside(r, p), inside(r, prev)) {
                (true, true) => poly.push(p),
                (true, false) => {
                    poly.push(cut(r, prev, p));
                    poly.push(p);
                }
                (false, true) => poly.push(cut(r, prev, p)),
                (false, false) => {}
            }
            prev = p;
        }
    }
    poly
}

fn at_x(a: P, b: P, x: f64) -> P {
    let t = (x - a.0) / (b.0 - a.0);
    (x, a.1 + t * (b.1 - a.1))
}

fn at_y(a: P, b: P, y: f64) -> P {
    let t = (y - a.1) / (b.1 - a.1);
    (a.0 + t * (b.0 - a.0), y)
}

/// A circle as a polygon of `n` vertices.
pub fn circle(c: P, r: f64, n: usize) -> Vec<P> {
    (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// An isosceles triangle pointing along `theta`, its nose `len` ahead of
/// `c` and its rear corners at `back` behind.
pub fn arrowhead(c: P, theta: f64, len: f64, back: f64) -> Vec<P> {
    let (s, co) = theta.sin_cos();
    let nose = (c.0 + len * co, c.1 + len * s);
    let side = 0.6 * back.max(len * 0.5);
    let rear = (c.0 - back * co, c.1 - back * s);
    vec![
        nose,
        (rear.0 - side * s, rear.1 + side * co),
        (rear.0 + side * s, rear.1 - side * co),
    ]
}

/// Pairs of points closer than `r` (a grid of cell `r`), at most `limit`
/// pairs; the flag says whether the list is complete.
pub fn close_pairs(points: &[P], r: f64, limit: usize) -> (Vec<(usize, usize)>, bool) {
    let mut pairs = Vec::new();
    if !(r.is_finite() && r > 0.0) {
        return (pairs, true);
    }
    let cell = |p: P| ((p.0 / r).floor() as i64, (p.1 / r).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, &p) in points.iter().enumerate() {
        if p.0.is_finite() && p.1.is_finite() {
            grid.entry(cell(p)).or_default().push(i);
        }
    }
    let r2 = r * r;
    for (i, &p) in points.iter().enumerate() {
        if !(p.0.is_finite() && p.1.is_finite()) {
            continue;
        }
        let (cx, cy) = cell(p);
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                let Some(c) = grid.get(&(gx, gy)) else {
                    continue;
                };
                for &j in c {
                    if j <= i {
                        continue;
                    }
                    let q = points[j];
                    let d2 = (p.0 - q.0).powi(2) + (p.1 - q.1).powi(2);
                    if d2 < r2 {
                        if pairs.len() >= limit {
                            return (pairs, false);
                        }
                        pairs.push((i, j));
                    }
                }
            }
        }
    }
    (pairs, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: Rect = Rect {
        x0: 0.0,
        x1: 1.0,
        y0: 0.0,
        y1: 1.0,
    };

    #[test]
    fn segments_are_cut_to_the_rectangle() {
        assert_eq!(
            clip_segment(&R, (-1.0, 0.5), (2.0, 0.5)),
            Some(((0.0, 0.5), (1.0, 0.5)))
        );
        assert_eq!(clip_segment(&R, (-1.0, 2.0), (2.0, 2.0)), None);
        assert_eq!(
            clip_segment(&R, (0.2, 0.2), (0.4, 0.4)),
            Some(((0.2, 0.2), (0.4, 0.4)))
        );
    }

    #[test]
    fn a_polyline_leaving_and_coming_back_is_two_pieces() {
        let p = clip_polyline(&R, &[(0.5, 0.5), (0.5, 2.0), (0.6, 0.5)]);
        assert_eq!(p.len(), 2);
    }

    #[test]
    fn polygons_are_cut() {
        let sq = [(-1.0, -1.0), (0.5, -1.0), (0.5, 0.5), (-1.0, 0.5)];
        let c = clip_polygon(&R, &sq);
        let b = Rect::around(c.iter().copied()).unwrap();
        assert_eq!(
            b,
            Rect {
                x0: 0.0,
                x1: 0.5,
                y0: 0.0,
                y1: 0.5
            }
        );
        assert!(clip_polygon(&R, &[(2.0, 2.0), (3.0, 2.0), (3.0, 3.0)]).is_empty());
    }

    #[test]
    fn close_pairs_finds_what_a_double_loop_finds() {
        let pts: Vec<P> = (0..60)
            .map(|k| ((k * 37 % 11) as f64 * 0.7, (k * 53 % 13) as f64 * 0.45))
            .collect();
        let (mut got, complete) = close_pairs(&pts, 1.3, usize::MAX);
        assert!(complete);
        got.sort_unstable();
        let mut want = Vec::new();
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                let d = (pts[i].0 - pts[j].0).hypot(pts[i].1 - pts[j].1);
                if d < 1.3 {
                    want.push((i, j));
                }
            }
        }
        assert_eq!(got, want);
    }

    #[test]
    fn equal_aspect_keeps_the_centre_and_matches_the_pixels() {
        let r = R.equal_aspect(200, 100);
        assert!(((r.x1 - r.x0) / (r.y1 - r.y0) - 2.0).abs() < 1e-12);
        assert!(((r.x0 + r.x1) / 2.0 - 0.5).abs() < 1e-12);
        assert!(r.y1 - r.y0 >= 1.0 - 1e-12);
    }
}
