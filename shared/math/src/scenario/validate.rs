//! Validating a parsed [`ScenarioFile`] into a [`Scenario`]: one function
//! per TOML section (and per cross-section rule), each refusing with an
//! [`Invalid`] that names the offending key.

use super::file::*;
use super::robots::{initial_configuration, initial_states, robot_inits};
use super::Scenario;
use crate::beta::{Obstacle, ObstaclePath};
use crate::control::{Gains, Law};
use crate::leader::LeaderProfile;
use crate::params::RobotParams;
use crate::potential::Apf;

/// Why a scenario's values were refused: the key path (as
/// [`super::locate`] reads it) and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{key}`: {message}")]
pub struct Invalid {
    pub key: String,
    pub message: String,
}

impl Invalid {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// `Err(Invalid)` naming `key`.
pub(super) fn bad<T>(key: &str, message: impl Into<String>) -> Result<T, Invalid> {
    Err(Invalid::new(key, message))
}

pub(super) fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bad(key, format!("must be a positive finite number, got {v}"))
    }
}

pub(super) fn finite(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        bad(key, format!("must be finite, got {v}"))
    }
}

/// `[robot]`: positive masses, inertias and lengths, d ≥ 0.
fn robot(p: &RobotParams) -> Result<(), Invalid> {
    positive("robot.m", p.m)?;
    positive("robot.I", p.inertia)?;
    positive("robot.I_w", p.wheel_inertia)?;
    positive("robot.L", p.half_axle)?;
    positive("robot.R", p.wheel_radius)?;
    if !(p.d.is_finite() && p.d >= 0.0) {
        return bad("robot.d", format!("must be ≥ 0 and finite, got {}", p.d));
    }
    if let Some(rb) = p.r_b {
        positive("robot.r_b", rb)?;
    }
    Ok(())
}

/// `duration` and `step`: the number of steps K, a whole number.
fn steps(file: &ScenarioFile) -> Result<u64, Invalid> {
    positive("duration", file.duration)?;
    positive("step", file.step)?;
    let steps_f = (file.duration / file.step).round();
    if ((steps_f * file.step) - file.duration).abs() > 1e-9 * file.duration.max(1.0) {
        return bad(
            "duration",
            format!(
                "must be a whole number of steps ({} / {} is not)",
                file.duration, file.step
            ),
        );
    }
    if steps_f > 1e9 {
        return bad("duration", "more than 10⁹ steps");
    }
    Ok(steps_f as u64)
}

/// `[network]` and `[links]`: R_s, ε, and 0 ≤ Δ < R_s.
fn network(file: &ScenarioFile) -> Result<(), Invalid> {
    let r_s = file.network.r_s;
    positive("network.R_s", r_s)?;
    positive("network.epsilon", file.network.epsilon)?;
    let delta = file.links.hysteresis;
    if !(delta.is_finite() && delta >= 0.0 && delta < r_s) {
        return bad(
            "links.hysteresis",
            format!("Δ must satisfy 0 ≤ Δ < R_s = {r_s}, got {delta}"),
        );
    }
    Ok(())
}

/// `[gains]`: every γ ≥ 0 and finite.
fn gains(g: &Gains) -> Result<(), Invalid> {
    for (k, v) in [
        ("gains.gamma_phi", g.gamma_phi),
        ("gains.gamma_v", g.gamma_v),
        ("gains.gamma_omega", g.gamma_omega),
        ("gains.gamma_theta", g.gamma_theta),
        ("gains.gamma_rt", g.gamma_rt),
        ("gains.gamma_rn", g.gamma_rn),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(k, format!("must be ≥ 0 and finite, got {v}"));
        }
    }
    Ok(())
}

/// `[processes]` and `[guard]`: positive times and bounds.
fn processes_and_guard(file: &ScenarioFile) -> Result<(), Invalid> {
    positive("processes.brake_time", file.processes.brake_time)?;
    positive("guard.max_speed", file.guard.max_speed)?;
    positive("guard.max_yaw_rate", file.guard.max_yaw_rate)
}

/// `[apf]`: the potential, APF-1 with its r_t and Q (collision-free
/// distance below R_s), or APF-2 without them.
fn apf(file: &ScenarioFile) -> Result<Apf, Invalid> {
    let (p, r_s, eps) = (&file.robot, file.network.r_s, file.network.epsilon);
    match file.apf.kind {
        ApfKind::Apf1 => {
            let Some(r_t) = file.apf.r_t else {
                return bad("apf.r_t", "APF-1 needs the clearance r_t");
            };
            let Some(q) = file.apf.q else {
                return bad("apf.Q", "APF-1 needs Q");
            };
            positive("apf.r_t", r_t)?;
            positive("apf.Q", q)?;
            if 2.0 * p.half_axle + r_t >= r_s {
                return bad(
                    "apf.r_t",
                    format!(
                        "the collision-free distance 2L + r_t = {} must be below R_s = {r_s}",
                        2.0 * p.half_axle + r_t
                    ),
                );
            }
            Ok(Apf::apf1(r_t, q, r_s, p.half_axle, eps, file.apf.argument))
        }
        ApfKind::Apf2 => {
            if file.apf.r_t.is_some() || file.apf.q.is_some() {
                let k = if file.apf.r_t.is_some() {
                    "apf.r_t"
                } else {
                    "apf.Q"
                };
                return bad(k, "r_t and Q belong to APF-1; APF-2 has none");
            }
            Ok(Apf::apf2(r_s, eps, file.apf.bound))
        }
    }
}

/// Robots that touch must sense each other: 2 r_b < R_s.
fn body_within_sensing(file: &ScenarioFile) -> Result<(), Invalid> {
    let (p, r_s) = (&file.robot, file.network.r_s);
    if 2.0 * p.body_radius() >= r_s {
        let key = if p.r_b.is_some() {
            "robot.r_b"
        } else {
            "robot.L"
        };
        return bad(
            key,
            format!(
                "the body diameter 2 r_b = {} must be below R_s = {r_s}",
                2.0 * p.body_radius()
            ),
        );
    }
    Ok(())
}

/// `[leader]`: present exactly when the algorithm has one; its profile
/// (see [`super::LeaderCfg::resolve`]).
fn leader(file: &ScenarioFile) -> Result<Option<LeaderProfile>, Invalid> {
    let l = match (file.algorithm.has_leader(), &file.leader) {
        (true, None) => {
            return bad(
                "leader",
                format!("algorithm `{:?}` needs a [leader] table", file.algorithm).to_lowercase(),
            )
        }
        (false, Some(_)) => {
            return bad(
                "leader",
                "algorithm `flocking` has no leader; remove [leader]",
            )
        }
        (_, None) => return Ok(None),
        (_, Some(l)) => l,
    };
    l.resolve(&file.guard, file.robot.d).map(Some)
}

/// A speed and a yaw rate (of a robot's or the leader's start) within the
/// divergence guard, which would stop the run at once otherwise: `keys`
/// name their fields, `names` the quantities in the message.
pub(super) fn within_guard(
    guard: &Guard,
    [v, omega]: [f64; 2],
    keys: [&str; 2],
    names: [&str; 2],
) -> Result<(), Invalid> {
    if v.abs() > guard.max_speed {
        return bad(
            keys[0],
            format!(
                "{} = {} exceeds the divergence guard's max_speed = {}",
                names[0],
                v.abs(),
                guard.max_speed
            ),
        );
    }
    if omega.abs() > guard.max_yaw_rate {
        return bad(
            keys[1],
            format!(
                "{} = {} exceeds the divergence guard's max_yaw_rate = {}",
                names[1],
                omega.abs(),
                guard.max_yaw_rate
            ),
        );
    }
    Ok(())
}

/// `[[obstacles]]`: finite centres within the coordinate bound, positive
/// radii.
fn obstacles(obstacles: &[Obstacle]) -> Result<(), Invalid> {
    for (k, o) in obstacles.iter().enumerate() {
        let key = format!("obstacles[{k}]");
        finite(&format!("{key}.centre"), o.centre[0])?;
        finite(&format!("{key}.centre"), o.centre[1])?;
        if !(o.centre[0].abs() <= MAX_COORDINATE && o.centre[1].abs() <= MAX_COORDINATE) {
            return bad(
                &format!("{key}.centre"),
                format!("beyond ±{MAX_COORDINATE:e} m"),
            );
        }
        positive(&format!("{key}.radius"), o.radius)?;
        if o.radius > MAX_COORDINATE {
            return bad(
                &format!("{key}.radius"),
                format!("beyond {MAX_COORDINATE:e} m, got {}", o.radius),
            );
        }
        if let Some(p) = &o.path {
            obstacle_path(&format!("{key}.path"), o.centre, p)?;
        }
    }
    Ok(())
}

/// `[obstacles.path]`: a finite heading and speed (line); a finite centre
/// within the coordinate bound, other than the obstacle's, and a finite
/// rate (circle).
fn obstacle_path(key: &str, start: [f64; 2], p: &ObstaclePath) -> Result<(), Invalid> {
    match *p {
        ObstaclePath::Line { theta, v } => {
            finite(&format!("{key}.theta"), theta)?;
            finite(&format!("{key}.v"), v)
        }
        ObstaclePath::Circle { around: c, omega } => {
            let k = format!("{key}.around");
            finite(&k, c[0])?;
            finite(&k, c[1])?;
            if !(c[0].abs() <= MAX_COORDINATE && c[1].abs() <= MAX_COORDINATE) {
                return bad(&k, format!("beyond ±{MAX_COORDINATE:e} m"));
            }
            if c == start {
                return bad(
                    &k,
                    "is the obstacle's own centre: a circle of radius 0; give the circle's centre, \
                     the obstacle's `centre` being where it is at t = 0",
                );
            }
            finite(&format!("{key}.omega"), omega)
        }
    }
}

/// Resolves a parsed file into a runnable scenario, checking section by
/// section in the order the refusals were always given.
pub(super) fn resolve(file: ScenarioFile, default_name: &str) -> Result<Scenario, Invalid> {
    crate::plausible::check(&file)?;
    robot(&file.robot)?;
    let steps = steps(&file)?;
    network(&file)?;
    gains(&file.gains)?;
    let g = file.gains;
    let safeguard = file
        .safeguard
        .resolve(file.step, g.gamma_v, g.gamma_omega)?;
    processes_and_guard(&file)?;
    let apf = apf(&file)?;
    body_within_sensing(&file)?;
    let inits = robot_inits(&file)?;
    let initial = initial_states(&file, &inits)?;
    let leader = leader(&file)?;
    obstacles(&file.obstacles)?;
    initial_configuration(&file, &inits, &initial, leader.as_ref().map(|l| l.start()))?;
    let communication = super::comm_cfg::communication(
        file.communication.as_ref(),
        file.random.as_ref(),
        file.reading.sampling,
        initial.len(),
    )?;
    let p = file.robot;
    let law = Law {
        apf,
        gains: g,
        epsilon: file.network.epsilon,
        heading_wrap: file.reading.heading_wrap,
        navigation_degree_factor: file.reading.navigation_degree_factor,
        params: p,
        safeguard,
    };
    let unlike = super::unlike::resolve(&file, &inits, &p)?;
    let laws = unlike
        .nominal
        .iter()
        .map(|&params| Law { params, ..law })
        .collect();
    Ok(Scenario {
        true_params: unlike.true_params,
        laws,
        disturbance: unlike.disturbance,
        robot_model: unlike.model,
        name: file
            .name
            .clone()
            .unwrap_or_else(|| default_name.to_string()),
        algorithm: file.algorithm,
        step: file.step,
        steps,
        params: p,
        r_s: file.network.r_s,
        epsilon: file.network.epsilon,
        hysteresis: file.links.hysteresis,
        law,
        reading: file.reading,
        guard: file.guard,
        ids: inits.iter().map(|r| r.id).collect(),
        initial,
        leader,
        obstacles: file.obstacles.clone(),
        communication,
        file,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::scenario::tests::ch7;

    #[test]
    fn each_section_refuses_with_its_key() {
        let mut f = ch7();
        f.robot.m = -1.0;
        assert_eq!(robot(&f.robot).unwrap_err().key, "robot.m");
        let mut f = ch7();
        f.duration = 1.005;
        f.step = 0.01;
        let e = steps(&f).unwrap_err();
        assert_eq!(e.key, "duration");
        assert!(e.message.contains("whole number of steps"), "{e}");
        let mut f = ch7();
        f.links.hysteresis = f.network.r_s;
        assert_eq!(network(&f).unwrap_err().key, "links.hysteresis");
        let mut f = ch7();
        f.gains.gamma_rn = f64::NAN;
        assert_eq!(gains(&f.gains).unwrap_err().key, "gains.gamma_rn");
        let mut f = ch7();
        f.leader = None;
        let e = leader(&f).unwrap_err();
        assert_eq!(
            (e.key.as_str(), e.message.as_str()),
            ("leader", "algorithm `obstacle` needs a [leader] table")
        );
        let mut f = ch7();
        f.obstacles[0].radius = 0.0;
        assert_eq!(
            obstacles(&f.obstacles).unwrap_err().key,
            "obstacles[0].radius"
        );
        // the error reads `key`: message
        assert_eq!(Invalid::new("a.b", "wrong").to_string(), "`a.b`: wrong");
    }
}
