//! Heading arithmetic.

use std::f64::consts::{PI, TAU};

/// Wraps an angle into (−π, π] (SPEC §4 **[decision]**: heading differences are
/// wrapped).
pub fn wrap(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let mut w = a.rem_euclid(TAU); // [0, 2π)
    if w > PI {
        w -= TAU;
    }
    w
}

/// Circular mean of a set of headings, `atan2(Σ sin θ, Σ cos θ)`.
pub fn circular_mean(thetas: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for t in thetas {
        s += t.sin();
        c += t.cos();
    }
    s.atan2(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_maps_into_half_open_interval() {
        assert_eq!(wrap(0.5), 0.5);
        assert_eq!(wrap(PI), PI);
        assert!((wrap(-PI) - PI).abs() < 1e-15);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
        assert!((wrap(-2.0 * PI - 0.1) + 0.1).abs() < 1e-12);
        assert!((wrap(-PI - 0.1) - (PI - 0.1)).abs() < 1e-12);
        for k in -50..50 {
            let a = k as f64 * 0.37;
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn circular_mean_across_the_cut() {
        let m = circular_mean([PI - 0.1, -PI + 0.1].into_iter());
        assert!((m.abs() - PI).abs() < 1e-12);
        let m = circular_mean([0.1, -0.1, 0.3].into_iter());
        assert!((m - 0.1).abs() < 1e-2);
    }
}
