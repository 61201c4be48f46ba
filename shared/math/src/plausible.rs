//! Plausible ranges of a scenario's physical values: a positive, finite
//! number can still be nonsense (`m = 1e308`, `R = 1e-300`, `R_s = 1e300`,
//! `theta = 1e300`) that makes the first step diverge or silently loses all
//! precision. Such values are refused as bad input, naming the range.
//!
//! Only values the basic checks of [`crate::scenario`] let through (finite,
//! of the right sign) are judged here; those checks keep their messages.

use crate::scenario::Invalid;
use crate::scenario::ScenarioFile;

/// A closed range of plausible values of one key, with its unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub key: &'static str,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

/// The ranges of the robot's parameters and the sensing radius: wide
/// enough for anything from a 1 g micro-robot to a 10 t vehicle.
pub const ROBOT: &[Range] = &[
    Range {
        key: "robot.m",
        min: 1e-3,
        max: 1e4,
        unit: "kg",
    },
    Range {
        key: "robot.I",
        min: 1e-6,
        max: 1e4,
        unit: "kg m²",
    },
    Range {
        key: "robot.I_w",
        min: 1e-9,
        max: 1e3,
        unit: "kg m²",
    },
    Range {
        key: "robot.L",
        min: 1e-3,
        max: 100.0,
        unit: "m",
    },
    Range {
        key: "robot.R",
        min: 1e-3,
        max: 100.0,
        unit: "m",
    },
    Range {
        key: "robot.d",
        min: 0.0,
        max: 100.0,
        unit: "m",
    },
    Range {
        key: "robot.r_b",
        min: 1e-3,
        max: 100.0,
        unit: "m",
    },
    Range {
        key: "network.R_s",
        min: 1e-2,
        max: 1e5,
        unit: "m",
    },
];

/// The largest heading a scenario may give \[rad\] (about 160 turns; a
/// heading is an angle, and beyond this its sine keeps few correct digits).
pub const MAX_HEADING: f64 = 1000.0;

impl Range {
    fn check(&self, v: f64) -> Result<(), Invalid> {
        // non-finite and wrongly signed values are the basic checks' to name
        if !v.is_finite() || v < 0.0 || (v == 0.0 && self.min > 0.0) || self.contains(v) {
            return Ok(());
        }
        Err(Invalid::new(
            self.key,
            format!(
                "{} is outside the plausible range {} … {} {}",
                num(v),
                num(self.min),
                num(self.max),
                self.unit
            ),
        ))
    }

    pub fn contains(&self, v: f64) -> bool {
        (self.min..=self.max).contains(&v)
    }
}

/// A number as people write it: 6.64, 1e308, 1e-300.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Checks a scenario file's physical values against their plausible
/// ranges, the headings, the leader against the obstacles and the
/// obstacles against each other. Errors are (key, message).
pub fn check(file: &ScenarioFile) -> Result<(), Invalid> {
    let p = &file.robot;
    let values = [
        p.m,
        p.inertia,
        p.wheel_inertia,
        p.half_axle,
        p.wheel_radius,
        p.d,
        p.r_b.unwrap_or(p.half_axle),
        file.network.r_s,
    ];
    for (r, v) in ROBOT.iter().zip(values) {
        if r.key == "robot.r_b" && p.r_b.is_none() {
            continue;
        }
        r.check(v)?;
    }
    let heading = |key: String, theta: f64| -> Result<(), Invalid> {
        if theta.is_finite() && theta.abs() > MAX_HEADING {
            return Err(Invalid::new(
                key,
                format!(
                    "heading {} rad is outside the plausible range ±{MAX_HEADING} rad",
                    num(theta)
                ),
            ));
        }
        Ok(())
    };
    for r in &file.robots {
        if let Some(t) = r.theta {
            heading(format!("robots[id={}].theta", r.id), t)?;
        }
    }
    let finite = |c: [f64; 2]| c[0].is_finite() && c[1].is_finite();
    let obstacles: Vec<(usize, &crate::beta::Obstacle)> = file
        .obstacles
        .iter()
        .enumerate()
        .filter(|(_, o)| finite(o.centre) && o.radius.is_finite() && o.radius > 0.0)
        .collect();
    if let Some(l) = &file.leader {
        leader_start(l, &obstacles, heading)?;
    }
    // identical or overlapping obstacles (at t = 0; moving ones may cross
    // later): each makes its own β-agent, so an overlap is not one bigger
    // obstacle but two pushing at once
    for (a, &(i, oi)) in obstacles.iter().enumerate() {
        for &(j, oj) in &obstacles[a + 1..] {
            let d = crate::grid::dist(oi.centre, oj.centre);
            if d < oi.radius + oj.radius {
                let what = if d == 0.0 && oi.radius == oj.radius {
                    format!("obstacle {j} is the same as obstacle {i}")
                } else {
                    format!(
                        "obstacle {j} overlaps obstacle {i} (centres {d:.3} m apart, radii {} + {}); make them one obstacle or move them apart",
                        oi.radius, oj.radius
                    )
                };
                return Err(Invalid::new(format!("obstacles[{j}].centre"), what));
            }
        }
    }
    Ok(())
}

/// The leader's start heading and position (`p`, or the first waypoint):
/// a plausible heading, outside every obstacle.
fn leader_start(
    l: &crate::scenario::LeaderCfg,
    obstacles: &[(usize, &crate::beta::Obstacle)],
    heading: impl Fn(String, f64) -> Result<(), Invalid>,
) -> Result<(), Invalid> {
    let finite = |c: [f64; 2]| c[0].is_finite() && c[1].is_finite();
    if let Some(t) = l.theta {
        heading("leader.theta".into(), t)?;
    }
    let start =
        l.p.map(|p| p.0)
            .or(l.waypoints.as_ref().and_then(|w| w.first()).map(|p| p.0));
    if let Some(p) = start.filter(|&p| finite(p)) {
        for &(k, o) in obstacles {
            let c = o.at(0.0).clearance(p);
            if c < 0.0 {
                return Err(Invalid::new(
                    "leader.p",
                    format!(
                        "the leader starts inside obstacle {k} (centre ({}, {}), radius {}): the flock would follow it into the obstacle",
                        o.centre[0], o.centre[1], o.radius
                    ),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_only_finite_values_outside_them() {
        let r = ROBOT[0];
        assert!(r.check(6.64).is_ok());
        // the basic checks name these
        assert!(r.check(f64::NAN).is_ok() && r.check(-1.0).is_ok() && r.check(0.0).is_ok());
        let Invalid { key: k, message: m } = r.check(1e308).unwrap_err();
        assert_eq!(k, "robot.m");
        assert!(m.contains("0.001 … 10000 kg"), "{m}");
        assert!(ROBOT[5].check(0.0).is_ok(), "d = 0 is fine");
    }
}
