//! The `[leader]` section (6-3): the leader's start and its motion, one of
//! a constant `v`/`omega` (as always), piecewise-constant `segments`, a
//! `circle`, or `waypoints`; validated into a [`LeaderProfile`].

use super::file::{Guard, MAX_COORDINATE};
use super::validate::{bad, finite, positive, within_guard, Invalid};
use crate::leader::{plan_waypoints, LeaderProfile, LeaderSpec, Piecewise, Segment};
use serde::{Deserialize, Serialize};

/// A point `[x, y]` in a list (exactly two numbers).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Point(#[serde(with = "super::file::xy")] pub [f64; 2]);

/// `[leader]` as written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderCfg {
    /// Initial position p_0(0) \[m\] (not with `waypoints`: it starts on
    /// the first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<Point>,
    /// Initial heading θ_0(0) \[rad\] (with `waypoints` it defaults to the
    /// bearing of the second waypoint).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    /// A constant pseudo-velocity v_p,0 = (v, ω).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// Piecewise-constant (v, ω).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<Vec<SegmentCfg>>,
    /// A circle: constant v = speed, ω = ± speed / radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleCfg>,
    /// Points the leader's centre of mass passes through, in order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<Point>>,
    /// Waypoints: the speed of the straight legs \[m/s\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Waypoints: the yaw rate of the turns in place \[rad/s\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_rate: Option<f64>,
}

/// One segment: (v, ω) held until the absolute time `until` or for
/// `duration` after the previous one; the last may give neither (it lasts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentCfg {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    pub v: f64,
    pub omega: f64,
}

/// Which way round a circle goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Counter-clockwise, ω > 0 (to the left).
    #[default]
    Ccw,
    /// Clockwise, ω < 0.
    Cw,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleCfg {
    /// Radius of the axle midpoint's circle \[m\].
    pub radius: f64,
    /// \[m/s\].
    pub speed: f64,
    #[serde(default)]
    pub direction: Direction,
}

/// The longest a profile may last \[s\]: beyond it a time is implausible.
pub const MAX_TIME: f64 = 1e9;

impl LeaderCfg {
    /// The profile this section gives, checked: finite values within the
    /// coordinate and time bounds and the divergence guard, one kind of
    /// motion. `d` is the robots' offset (waypoints are planned with it).
    pub fn resolve(&self, guard: &Guard, d: f64) -> Result<LeaderProfile, Invalid> {
        let forms = [
            ("leader.v", self.v.is_some() || self.omega.is_some()),
            ("leader.segments", self.segments.is_some()),
            ("leader.circle", self.circle.is_some()),
            ("leader.waypoints", self.waypoints.is_some()),
        ];
        let given: Vec<&str> = forms.iter().filter(|f| f.1).map(|f| f.0).collect();
        match given.as_slice() {
            [] => bad(
                "leader",
                "give the leader's motion: `v` and `omega`, `segments`, `circle`, or `waypoints` with `speed` and `turn_rate`",
            ),
            [_, second, ..] => bad(
                second,
                format!("give one kind of motion, not both {} and {second}", given[0]),
            ),
            ["leader.waypoints"] => self.waypoint_profile(guard, d),
            [form] => {
                self.no_waypoint_keys()?;
                let (p, theta) = self.start()?;
                match *form {
                    "leader.v" => {
                        let (Some(v), Some(omega)) = (self.v, self.omega) else {
                            let k = if self.v.is_none() { "leader.v" } else { "leader.omega" };
                            return bad(k, "a constant leader needs both `v` and `omega`");
                        };
                        constant(guard, LeaderSpec { p, theta, v, omega }, ["leader.v", "leader.omega"])
                    }
                    "leader.segments" => segments(guard, p, theta, self.segments.as_deref().unwrap_or(&[])),
                    _ => circle(guard, p, theta, self.circle.unwrap_or(CircleCfg { radius: 0.0, speed: 0.0, direction: Direction::Ccw })),
                }
            }
        }
    }

    /// `p` and `theta`, both needed but for waypoints.
    fn start(&self) -> Result<([f64; 2], f64), Invalid> {
        let Some(Point(p)) = self.p else {
            return bad("leader.p", "the leader needs its start `p = [x, y]`");
        };
        let Some(theta) = self.theta else {
            return bad("leader.theta", "the leader needs its start heading `theta`");
        };
        point("leader.p", p)?;
        finite("leader.theta", theta)?;
        Ok((p, theta))
    }

    fn no_waypoint_keys(&self) -> Result<(), Invalid> {
        for (k, given) in [
            ("leader.speed", self.speed),
            ("leader.turn_rate", self.turn_rate),
        ] {
            if given.is_some() {
                return bad(k, "belongs to `waypoints`; remove it");
            }
        }
        Ok(())
    }

    fn waypoint_profile(&self, guard: &Guard, d: f64) -> Result<LeaderProfile, Invalid> {
        let pts: Vec<[f64; 2]> = self.waypoints.iter().flatten().map(|p| p.0).collect();
        if self.p.is_some() {
            return bad(
                "leader.p",
                "with `waypoints` the leader starts on the first waypoint; remove `p`",
            );
        }
        if pts.len() < 2 {
            return bad(
                "leader.waypoints",
                format!(
                    "needs at least 2 points (a start and a goal), got {}",
                    pts.len()
                ),
            );
        }
        for (i, &p) in pts.iter().enumerate() {
            point(&format!("leader.waypoints[{i}]"), p)?;
        }
        for (i, w) in pts.windows(2).enumerate() {
            let gap = crate::grid::dist(w[0], w[1]);
            if gap <= 2.0 * d {
                return bad(
                    &format!("leader.waypoints[{}]", i + 1),
                    format!("is {gap} m from the previous waypoint; waypoints must be more than 2d = {} m apart", 2.0 * d),
                );
            }
        }
        let Some(speed) = self.speed else {
            return bad("leader.speed", "waypoints need the leader's `speed` [m/s]");
        };
        let Some(turn_rate) = self.turn_rate else {
            return bad(
                "leader.turn_rate",
                "waypoints need the leader's `turn_rate` [rad/s]",
            );
        };
        positive("leader.speed", speed)?;
        positive("leader.turn_rate", turn_rate)?;
        within_guard(
            guard,
            [speed, turn_rate],
            ["leader.speed", "leader.turn_rate"],
            ["speed", "turn_rate"],
        )?;
        let theta = match self.theta {
            Some(t) => {
                finite("leader.theta", t)?;
                t
            }
            None => (pts[1][1] - pts[0][1]).atan2(pts[1][0] - pts[0][0]),
        };
        let pw = plan_waypoints(&pts, theta, speed, turn_rate, d);
        if pw
            .segments
            .last()
            .is_some_and(|s| !s.until.is_finite() || s.until > MAX_TIME)
        {
            return bad(
                "leader.waypoints",
                format!("the path takes longer than {MAX_TIME:e} s"),
            );
        }
        Ok(LeaderProfile::Piecewise(pw))
    }
}

fn point(key: &str, p: [f64; 2]) -> Result<(), Invalid> {
    finite(key, p[0])?;
    finite(key, p[1])?;
    if !(p[0].abs() <= MAX_COORDINATE && p[1].abs() <= MAX_COORDINATE) {
        return bad(key, format!("beyond ±{MAX_COORDINATE:e} m"));
    }
    Ok(())
}

fn constant(guard: &Guard, s: LeaderSpec, keys: [&str; 2]) -> Result<LeaderProfile, Invalid> {
    finite(keys[0], s.v)?;
    finite(keys[1], s.omega)?;
    within_guard(guard, [s.v, s.omega], keys, ["|v|", "|ω|"])?;
    Ok(LeaderProfile::Constant(s))
}

/// `circle`: v = speed, ω = ± speed / radius (so the axle midpoint runs on
/// a circle of that radius).
fn circle(guard: &Guard, p: [f64; 2], theta: f64, c: CircleCfg) -> Result<LeaderProfile, Invalid> {
    positive("leader.circle.radius", c.radius)?;
    if c.radius > MAX_COORDINATE {
        return bad(
            "leader.circle.radius",
            format!("beyond {MAX_COORDINATE:e} m, got {}", c.radius),
        );
    }
    positive("leader.circle.speed", c.speed)?;
    let w = c.speed / c.radius;
    let omega = match c.direction {
        Direction::Ccw => w,
        Direction::Cw => -w,
    };
    constant(
        guard,
        LeaderSpec {
            p,
            theta,
            v: c.speed,
            omega,
        },
        ["leader.circle.speed", "leader.circle.radius"],
    )
}

/// `segments`: not empty, each ending after the previous (only the last
/// open), values finite and within the guard.
fn segments(
    guard: &Guard,
    p: [f64; 2],
    theta: f64,
    cfg: &[SegmentCfg],
) -> Result<LeaderProfile, Invalid> {
    if cfg.is_empty() {
        return bad(
            "leader.segments",
            "needs at least one segment `{ until = t, v = …, omega = … }`",
        );
    }
    let mut out = Vec::with_capacity(cfg.len());
    let mut from = 0.0;
    for (i, s) in cfg.iter().enumerate() {
        let key = |k: &str| format!("leader.segments[{i}].{k}");
        finite(&key("v"), s.v)?;
        finite(&key("omega"), s.omega)?;
        within_guard(
            guard,
            [s.v, s.omega],
            [&key("v"), &key("omega")],
            ["|v|", "|ω|"],
        )?;
        let until = match (s.until, s.duration) {
            (Some(_), Some(_)) => {
                return bad(&key("duration"), "give `until` or `duration`, not both")
            }
            (Some(u), None) => {
                if !(u.is_finite() && u > from) {
                    return bad(
                        &key("until"),
                        format!(
                            "must be finite and after the previous segment's end {from} s, got {u}"
                        ),
                    );
                }
                u
            }
            (None, Some(dt)) => {
                positive(&key("duration"), dt)?;
                from + dt
            }
            (None, None) if i + 1 == cfg.len() => f64::INFINITY,
            (None, None) => {
                return bad(
                    &key("until"),
                    "only the last segment may be open; give `until` or `duration`",
                )
            }
        };
        if until.is_finite() && until > MAX_TIME {
            return bad(
                &key("until"),
                format!("ends at {until} s, beyond {MAX_TIME:e} s"),
            );
        }
        out.push(Segment {
            until,
            v: s.v,
            omega: s.omega,
        });
        from = until;
    }
    Ok(LeaderProfile::Piecewise(Piecewise {
        p,
        theta,
        segments: out,
    }))
}

#[cfg(test)]
mod tests {
    use crate::leader::LeaderProfile;
    use crate::scenario::{Scenario, ScenarioError};
    use std::path::Path;

    /// `scenarios/thesis-ch6.toml` with its `[leader]` table replaced by `leader`.
    fn ch6_with(leader: &str) -> String {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/thesis-ch6.toml");
        let text = std::fs::read_to_string(p).unwrap();
        let a = text.find("[leader]").unwrap();
        let b = a + text[a..].find("[[robots]]").unwrap();
        format!("{}{leader}\n{}", &text[..a], &text[b..])
    }

    fn load(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_str(text, Path::new("l.toml"))
    }

    /// The key and line of a refusal, and its message.
    fn refusal(text: &str) -> (String, usize, String) {
        match load(text).unwrap_err() {
            ScenarioError::Invalid {
                key, line, message, ..
            } => (key, line.unwrap(), message),
            ScenarioError::Parse {
                key, line, message, ..
            } => (key.unwrap_or_default(), line, message),
            e => panic!("{e}"),
        }
    }

    fn line_of(text: &str, needle: &str) -> usize {
        text.lines().position(|l| l.contains(needle)).unwrap() + 1
    }

    const START: &str = "[leader]\np = [3.5, 2.5]\ntheta = 0.7\n";

    #[test]
    fn v_and_omega_alone_are_the_constant_profile() {
        let sc = load(&ch6_with(&format!("{START}v = 3.0\nomega = -0.3"))).unwrap();
        let want = crate::leader::LeaderSpec {
            p: [3.5, 2.5],
            theta: 0.7,
            v: 3.0,
            omega: -0.3,
        };
        assert_eq!(sc.leader, Some(LeaderProfile::Constant(want)));
    }

    #[test]
    fn segments_by_until_or_duration_and_a_circle() {
        let t = ch6_with(&format!(
            "{START}segments = [\n  {{ until = 2.0, v = 3.0, omega = 0.0 }},\n  {{ duration = 1.5, v = 1.0, omega = 0.5 }},\n  {{ v = 2.0, omega = -0.2 }},\n]"
        ));
        let Some(LeaderProfile::Piecewise(pw)) = load(&t).unwrap().leader else {
            panic!()
        };
        let ends: Vec<f64> = pw.segments.iter().map(|s| s.until).collect();
        assert_eq!(ends, vec![2.0, 3.5, f64::INFINITY]);
        assert_eq!((pw.p, pw.theta), ([3.5, 2.5], 0.7));
        let t = ch6_with(&format!(
            "{START}circle = {{ radius = 5.0, speed = 2.0, direction = \"cw\" }}"
        ));
        let Some(LeaderProfile::Constant(c)) = load(&t).unwrap().leader else {
            panic!()
        };
        assert_eq!((c.v, c.omega), (2.0, -0.4));
    }

    #[test]
    fn waypoints_start_on_the_first_and_head_for_the_second() {
        let t = ch6_with("[leader]\nwaypoints = [[3.5, 2.5], [13.5, 2.5], [13.5, 12.5]]\nspeed = 2.0\nturn_rate = 1.0");
        let sc = load(&t).unwrap();
        let l = sc.leader.unwrap();
        let s0 = l.state_at(0.0, sc.params.d);
        assert_eq!((s0.p, s0.theta, s0.v), ([3.5, 2.5], 0.0, 2.0));
    }

    #[test]
    fn refusals_name_the_key_and_its_line() {
        let seg = |s: &str| {
            ch6_with(&format!(
                "{START}segments = [\n  {{ until = 2.0, v = 3.0, omega = 0.0 }},\n  {s},\n]"
            ))
        };
        let cases: Vec<(String, &str, &str, &str)> = vec![
            (seg("{ until = 2.0, v = 1.0, omega = 0.0 }"), "leader.segments[1].until", "until = 2.0, v = 1.0", "after the previous"),
            (seg("{ until = 1.0, v = 1.0, omega = 0.0 }"), "leader.segments[1].until", "until = 1.0", "after the previous"),
            (seg("{ until = 3.0, duration = 1.0, v = 1.0, omega = 0.0 }"), "leader.segments[1].duration", "duration = 1.0", "not both"),
            (seg("{ until = 3.0, v = nan, omega = 0.0 }"), "leader.segments[1].v", "v = nan", "finite"),
            (seg("{ until = 3.0, v = 1.0, omega = 500.0 }"), "leader.segments[1].omega", "omega = 500.0", "max_yaw_rate"),
            (seg("{ until = inf, v = 1.0, omega = 0.0 }"), "leader.segments[1].until", "until = inf", "finite"),
            (seg("{ duration = -1.0, v = 1.0, omega = 0.0 }"), "leader.segments[1].duration", "duration = -1.0", "positive"),
            (seg("{ until = 3.0, v = 1.0, omega = 0.0, speed = 2 }"), "leader.segments[1].speed", "speed = 2", "unknown key"),
            (ch6_with(&format!("{START}segments = [\n  {{ v = 3.0, omega = 0.0 }},\n  {{ until = 4.0, v = 1.0, omega = 0.0 }},\n]")), "leader.segments[0].until", "{ v = 3.0", "only the last"),
            (ch6_with(&format!("{START}segments = []")), "leader.segments", "segments = []", "at least one"),
            (ch6_with(&format!("{START}v = 3.0\nomega = 0.0\ncircle = {{ radius = 1.0, speed = 1.0 }}")), "leader.circle", "circle =", "one kind of motion"),
            (ch6_with(&format!("{START}v = 3.0")), "leader.omega", "[leader]", "both `v` and `omega`"),
            (ch6_with(&format!("{START}circle = {{ radius = 0.0, speed = 1.0 }}")), "leader.circle.radius", "circle =", "positive"),
            (ch6_with(&format!("{START}wobble = 1")), "leader.wobble", "wobble", "unknown key"),
            (ch6_with("[leader]\nwaypoints = [[3.5, 2.5]]\nspeed = 1.0\nturn_rate = 1.0"), "leader.waypoints", "waypoints", "at least 2 points"),
            (ch6_with(&format!("{START}waypoints = [[3.5, 2.5], [9.0, 2.5]]\nspeed = 1.0\nturn_rate = 1.0")), "leader.p", "p = [3.5", "remove `p`"),
            (ch6_with("[leader]\nwaypoints = [\n [3.5, 2.5],\n [3.6, 2.5],\n]\nspeed = 1.0\nturn_rate = 1.0"), "leader.waypoints[1]", "[3.6, 2.5]", "more than 2d"),
            (ch6_with("[leader]\nwaypoints = [[3.5, 2.5], [9.0, 2.5]]\nturn_rate = 1.0"), "leader.speed", "[leader]", "speed"),
            (ch6_with("[leader]\nwaypoints = [[3.5, 2.5], [9.0, 2.5]]\nspeed = 1.0\nturn_rate = 0.0"), "leader.turn_rate", "turn_rate = 0.0", "positive"),
            (ch6_with(&format!("{START}v = 1.0\nomega = 0.0\nspeed = 1.0")), "leader.speed", "speed = 1.0", "belongs to `waypoints`"),
            (ch6_with("[leader]\ntheta = 0.1\nv = 1.0\nomega = 0.0"), "leader.p", "[leader]", "start"),
        ];
        for (text, key, line_has, msg) in cases {
            let (k, line, m) = refusal(&text);
            assert_eq!(k, key, "{m}");
            assert!(m.contains(msg), "{key}: {m}");
            assert_eq!(line, line_of(&text, line_has), "{key}: {m}");
        }
    }
}
