//! Validating the robots of a scenario: `[[robots]]` or `[lattice]`, their
//! starts (`[random]` headings and jitter), and the initial configuration
//! (no collision, nobody in an obstacle, no leader on a robot). Errors name
//! the key that placed the robot.

use super::file::*;
use super::validate::{bad, finite, positive, within_guard, Invalid};
use crate::leader::LeaderSpec;
use crate::model::RobotState;
use crate::random::SplitMix64;

/// `[lattice]`: n robots on a square grid, ids 1 … n, heading 0.
fn lattice(lat: &Lattice) -> Result<Vec<RobotInit>, Invalid> {
    if lat.n == 0 {
        return bad("lattice.n", "needs at least one robot");
    }
    if lat.n > MAX_ROBOTS {
        return bad(
            "lattice.n",
            format!("at most {MAX_ROBOTS} robots, got {}", lat.n),
        );
    }
    positive("lattice.spacing", lat.spacing)?;
    finite("lattice.origin", lat.origin[0])?;
    finite("lattice.origin", lat.origin[1])?;
    let side = (lat.n as f64).sqrt().ceil() as u32;
    Ok((0..lat.n)
        .map(|k| RobotInit {
            id: k + 1,
            p: [
                lat.origin[0] + (k % side) as f64 * lat.spacing,
                lat.origin[1] + (k / side) as f64 * lat.spacing,
            ],
            theta: Some(0.0),
            v: 0.0,
            omega: 0.0,
        })
        .collect())
}

/// `[[robots]]` or `[lattice]`: the robots, 1 … MAX_ROBOTS of them, sorted
/// by id, ids unique and from 1.
pub(super) fn robot_inits(file: &ScenarioFile) -> Result<Vec<RobotInit>, Invalid> {
    let mut inits: Vec<RobotInit> = file.robots.clone();
    if let Some(lat) = &file.lattice {
        if !inits.is_empty() {
            return bad("lattice", "give either [lattice] or [[robots]], not both");
        }
        inits = lattice(lat)?;
    }
    if inits.is_empty() {
        return bad("robots", "the scenario has no robot (N = 0)");
    }
    if inits.len() > MAX_ROBOTS as usize {
        return bad(
            "robots",
            format!("at most {MAX_ROBOTS} robots, got {}", inits.len()),
        );
    }
    unique_ids(&inits)?;
    inits.sort_by_key(|r| r.id);
    if inits[0].id == 0 {
        return bad(
            &format!("robots[id={}].id", inits[0].id),
            "robot ids start at 1",
        );
    }
    Ok(inits)
}

/// Duplicate ids, in file order: the second table is the one named.
fn unique_ids(inits: &[RobotInit]) -> Result<(), Invalid> {
    let mut seen = std::collections::HashMap::with_capacity(inits.len());
    for (k, r) in inits.iter().enumerate() {
        if let Some(first) = seen.insert(r.id, k) {
            return bad(
                &format!("robots[{k}].id"),
                format!(
                    "robot id {} appears twice ([[robots]] tables {} and {}, counting from 1)",
                    r.id,
                    first + 1,
                    k + 1
                ),
            );
        }
    }
    Ok(())
}

/// The key of what placed robot `id`: its `[[robots]]` table, or the lattice.
fn placed(file: &ScenarioFile, id: u32, field: &str) -> String {
    match file.lattice {
        Some(_) if field == "p" && file.random.is_some_and(|r| r.position_jitter > 0.0) => {
            "random.position_jitter".into()
        }
        Some(_) if field == "p" => "lattice.spacing".into(),
        Some(_) => "lattice".into(),
        None => format!("robots[id={id}].{field}"),
    }
}

/// `[random]` and each robot's start: finite, within the divergence guard
/// and the coordinate bound, headings given or drawn.
pub(super) fn initial_states(
    file: &ScenarioFile,
    inits: &[RobotInit],
) -> Result<Vec<RobotState>, Invalid> {
    let jitter = file.random.map(|r| r.position_jitter).unwrap_or(0.0);
    if !(jitter.is_finite() && jitter >= 0.0) {
        return bad(
            "random.position_jitter",
            format!("must be ≥ 0, got {jitter}"),
        );
    }
    let mut rng = file.random.map(|r| SplitMix64::new(r.seed));
    inits
        .iter()
        .map(|r| initial_state(file, r, rng.as_mut()))
        .collect()
}

/// One robot's start (drawing from `rng` in robot order when `[random]`
/// asks for headings or jitter).
fn initial_state(
    file: &ScenarioFile,
    r: &RobotInit,
    rng: Option<&mut SplitMix64>,
) -> Result<RobotState, Invalid> {
    let random_headings = file.random.map(|r| r.headings).unwrap_or(false);
    let jitter = file.random.map(|r| r.position_jitter).unwrap_or(0.0);
    for (f, c) in [("p", r.p[0]), ("p", r.p[1]), ("v", r.v), ("omega", r.omega)] {
        if !c.is_finite() {
            return bad(&placed(file, r.id, f), format!("must be finite, got {c}"));
        }
    }
    within_guard(
        &file.guard,
        [r.v, r.omega],
        [&placed(file, r.id, "v"), &placed(file, r.id, "omega")],
        ["initial speed |v|", "initial yaw rate |ω|"],
    )?;
    let mut s = RobotState {
        x: r.p[0],
        y: r.p[1],
        theta: r.theta.unwrap_or(0.0),
        v: r.v,
        omega: r.omega,
        ..Default::default()
    };
    if let Some(g) = rng {
        if random_headings {
            s.theta = g.heading();
        }
        if jitter > 0.0 {
            s.x += g.symmetric(jitter);
            s.y += g.symmetric(jitter);
        }
    }
    start_is_sane(file, r, &s, random_headings)?;
    Ok(s)
}

/// A start within ±MAX_COORDINATE with a finite heading that the file gave
/// (or `[random]` drew).
fn start_is_sane(
    file: &ScenarioFile,
    r: &RobotInit,
    s: &RobotState,
    random_headings: bool,
) -> Result<(), Invalid> {
    let key = format!("robots[id={}]", r.id);
    if !(s.x.abs() <= MAX_COORDINATE && s.y.abs() <= MAX_COORDINATE) {
        return bad(
            &placed(file, r.id, "p"),
            format!(
                "robot {} starts at ({}, {}), beyond ±{MAX_COORDINATE:e} m",
                r.id, s.x, s.y
            ),
        );
    }
    if r.theta.is_none() && !random_headings && file.lattice.is_none() {
        return bad(
            &format!("{key}.theta"),
            "missing heading (give theta, or [random] headings = true)",
        );
    }
    if !s.theta.is_finite() {
        return bad(&format!("{key}.theta"), "non-finite heading");
    }
    Ok(())
}

/// The robots of a start, with their ids.
struct Start<'a> {
    inits: &'a [RobotInit],
    pts: Vec<[f64; 2]>,
    r_b: f64,
}

/// The initial configuration: no duplicates, no collision, nobody inside
/// an obstacle (SPEC §7: collision below 2 r_b / r_b), no leader on a robot.
pub(super) fn initial_configuration(
    file: &ScenarioFile,
    inits: &[RobotInit],
    initial: &[RobotState],
    leader: Option<LeaderSpec>,
) -> Result<(), Invalid> {
    let start = Start {
        inits,
        pts: initial.iter().map(|s| s.p()).collect(),
        r_b: file.robot.body_radius(),
    };
    no_collision(file, &start)?;
    if let Some(l) = leader {
        leader_off_the_robots(&start, l)?;
    }
    outside_obstacles(file, &start)
}

/// No two robots start closer than 2 r_b (the pair of lowest indices is
/// named, by the robot of the higher id).
fn no_collision(file: &ScenarioFile, st: &Start) -> Result<(), Invalid> {
    let r_b = st.r_b;
    let mut grid = crate::grid::Grid::new(file.network.r_s.max(2.0 * r_b));
    grid.rebuild(&st.pts, |_| true);
    let mut clash: Option<(usize, usize, f64)> = None;
    grid.for_each_pair_within(&st.pts, 2.0 * r_b, |i, j, d| {
        if clash.is_none_or(|c| (i, j) < (c.0, c.1)) {
            clash = Some((i, j, d));
        }
    });
    let Some((i, j, d)) = clash else {
        return Ok(());
    };
    let (ii, ij) = (st.inits[i].id, st.inits[j].id);
    let (a, b) = (ii.min(ij), ii.max(ij));
    let what = if d == 0.0 {
        format!("robots {a} and {b} start at the same position")
    } else {
        format!(
            "robots {a} and {b} start {d:.3} m apart, closer than 2 r_b = {}: a collision at t = 0",
            2.0 * r_b
        )
    };
    bad(&placed(file, b, "p"), what)
}

/// The leader enters the potential like a robot: on top of one, the first
/// torque is not finite.
fn leader_off_the_robots(st: &Start, l: LeaderSpec) -> Result<(), Invalid> {
    let near = st
        .pts
        .iter()
        .enumerate()
        .map(|(i, &q)| (i, crate::grid::dist(q, l.p)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match near.filter(|&(_, d)| d < 2.0 * st.r_b) {
        Some((i, d)) => bad(
            "leader.p",
            format!(
                "the leader starts {d:.3} m from robot {}, closer than 2 r_b = {}: its potential acts as a collision at t = 0; move it",
                st.inits[i].id,
                2.0 * st.r_b
            ),
        ),
        None => Ok(()),
    }
}

/// No robot starts within r_b of an obstacle (where it is at t = 0).
fn outside_obstacles(file: &ScenarioFile, st: &Start) -> Result<(), Invalid> {
    for (k, o) in file.obstacles.iter().enumerate() {
        for (i, q) in st.pts.iter().enumerate() {
            let c = o.at(0.0).clearance(*q);
            if c < st.r_b {
                let key = match file.lattice {
                    Some(_) => format!("obstacles[{k}].centre"),
                    None => placed(file, st.inits[i].id, "p"),
                };
                return bad(
                    &key,
                    format!(
                        "robot {} starts {} obstacle {k} (clearance {c:.3} m < r_b = {})",
                        st.inits[i].id,
                        if c < 0.0 { "inside" } else { "touching" },
                        st.r_b
                    ),
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::scenario::tests::ch7;

    #[test]
    fn robots_are_sorted_and_a_second_id_is_named() {
        let mut f = ch7();
        f.robots.reverse();
        let inits = robot_inits(&f).unwrap();
        assert!(inits.windows(2).all(|w| w[0].id < w[1].id));
        let mut f = ch7();
        let first = f.robots[0];
        f.robots.push(first);
        let k = f.robots.len() - 1;
        assert_eq!(robot_inits(&f).unwrap_err().key, format!("robots[{k}].id"));
    }

    #[test]
    fn a_lattice_places_n_robots_on_a_square() {
        let lat = Lattice {
            n: 5,
            spacing: 2.0,
            origin: [1.0, -1.0],
        };
        let r = lattice(&lat).unwrap();
        let ps: Vec<[f64; 2]> = r.iter().map(|r| r.p).collect();
        assert_eq!(
            ps,
            [
                [1.0, -1.0],
                [3.0, -1.0],
                [5.0, -1.0],
                [1.0, 1.0],
                [3.0, 1.0]
            ]
        );
        assert_eq!(r.iter().map(|r| r.id).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        assert_eq!(
            lattice(&Lattice { n: 0, ..lat }).unwrap_err().key,
            "lattice.n"
        );
    }
}
