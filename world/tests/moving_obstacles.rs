//! Obstacles on a path (issue 18), run in-process: the β-agents, the
//! metrics and summary.json follow the obstacles where they are at t_k.

use std::path::{Path, PathBuf};
use world::observe::Summary;
use world::output::{LogOptions, RunOutput};
use world::{engine::World, run, InProcess};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flock-obst-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run's summary and its trajectory rows (t, id, x, y, …) as numbers.
struct Ran {
    summary: Summary,
    rows: Vec<Vec<f64>>,
    trajectory: Vec<u8>,
    metrics: Vec<u8>,
}

fn run_text(text: &str, tag: &str) -> Ran {
    let sc = flock::Scenario::from_str(text, Path::new(&format!("{tag}.toml"))).unwrap();
    let dir = tmp_dir(tag);
    let w = World::new(sc);
    let mut out = RunOutput::create(&dir, &w, LogOptions::default()).unwrap();
    let o = run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    drop(out);
    let trajectory = std::fs::read(dir.join("trajectory.csv")).unwrap();
    let metrics = std::fs::read(dir.join("metrics.csv")).unwrap();
    let mut rd = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
    let rows = rd
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    Ran {
        summary: o.summary,
        rows,
        trajectory,
        metrics,
    }
}

/// Chapter 5's settings (flocking) with two robots at rest, 2 m apart on
/// the x axis, heading along it, and one obstacle of radius 0.4 starting
/// at (0, 6), beyond R_s = 3 of both, with `path` (or none).
fn two_robots_and(path: &str) -> String {
    let text = std::fs::read_to_string(scenario_path("thesis-ch5.toml")).unwrap();
    let a = text.find("[[robots]]").unwrap();
    let text = text[..a].replace("duration = 20.0", "duration = 4.0");
    format!(
        "{text}[[robots]]\nid = 1\np = [0.0, 0.0]\ntheta = 0.0\n\n\
         [[robots]]\nid = 2\np = [2.0, 0.0]\ntheta = 0.0\n\n\
         [[obstacles]]\ncentre = [0.0, 6.0]\nradius = 0.4\n{path}\n"
    )
}

/// Robot 1's rows: (t, x, y).
fn robot1(r: &Ran) -> Vec<[f64; 3]> {
    r.rows
        .iter()
        .filter(|row| row[1] == 1.0)
        .map(|row| [row[0], row[2], row[3]])
        .collect()
}

#[test]
fn a_robot_at_rest_is_pushed_away_by_an_approaching_obstacle() {
    // the obstacle comes down the y axis at 1 m/s: at t = 4 s its centre
    // is at (0, 2), its surface 1.6 m above robot 1
    let moving = run_text(
        &two_robots_and("path = { kind = \"line\", theta = -1.5707963267948966, v = 1.0 }"),
        "approach",
    );
    let still = run_text(&two_robots_and(""), "still");
    let (m, s) = (robot1(&moving), robot1(&still));
    let (m_end, s_end) = (m.last().unwrap(), s.last().unwrap());
    // far away and at rest, the obstacle does nothing across the x axis
    assert!(s.iter().all(|p| p[2].abs() < 1e-12), "{s_end:?}");
    // the approaching one pushes robot 1 down, away from it
    assert!(m_end[2] < -0.05, "robot 1 ends at {m_end:?}");
    assert!(moving.summary.completed && moving.summary.collisions == 0);

    // the clearance metric is the distance to where the obstacle is at t
    // (to its start, (0, 6), robot 1 would never come within 5 m)
    let c = moving.summary.min_obstacle_clearance.unwrap();
    let t = moving.summary.min_obstacle_clearance_t.unwrap();
    // (over both robots: the nearest one's distance to (0, 6 − t))
    let expect = moving
        .rows
        .iter()
        .filter(|row| (row[0] - t).abs() < 1e-9)
        .map(|row| row[2].hypot(row[3] - (6.0 - t)) - 0.4)
        .fold(f64::INFINITY, f64::min);
    assert!(
        (c - expect).abs() < 1e-9,
        "clearance {c} at t = {t}, expected {expect}"
    );
    assert!(c < 2.0, "{c}");
    let still_c = still.summary.min_obstacle_clearance.unwrap();
    assert!((still_c - 5.6).abs() < 1e-9, "{still_c}");
}

#[test]
fn an_obstacle_running_over_a_robot_is_a_collision_where_it_is() {
    // 50 m/s down the y axis: on robot 1 within 0.12 s, faster than it
    // can get away (at 6 m/s the robots still dodge it)
    let hit = run_text(
        &two_robots_and("path = { kind = \"line\", theta = -1.5707963267948966, v = 50.0 }"),
        "hit",
    );
    let s = &hit.summary;
    assert!(s.collisions >= 1, "{s:?}");
    assert!(s.min_obstacle_clearance.unwrap() < 0.2);
}

#[test]
fn a_path_that_does_not_move_is_the_static_obstacle_to_the_bit() {
    let still = run_text(&two_robots_and(""), "still0");
    for (tag, path) in [
        ("line0", "path = { kind = \"line\", theta = 0.7, v = 0.0 }"),
        (
            "circle0",
            "path = { kind = \"circle\", around = [1.0, 5.0], omega = 0.0 }",
        ),
    ] {
        let r = run_text(&two_robots_and(path), tag);
        assert!(r.trajectory == still.trajectory, "{tag}: trajectory");
        assert!(r.metrics == still.metrics, "{tag}: metrics");
    }
}

#[test]
fn the_example_scenario_moves_its_obstacles_and_records_their_paths() {
    let text = std::fs::read_to_string(scenario_path("moving-obstacles.toml")).unwrap();
    let moving = run_text(&text, "example");
    let s = &moving.summary;
    assert!(s.completed, "{s:?}");
    let j = serde_json::to_value(s).unwrap();
    let paths = j["obstacle_paths"].as_array().unwrap();
    assert_eq!(paths.len(), 2, "{paths:?}");
    assert_eq!(paths[0]["obstacle"], 1);
    assert_eq!(paths[0]["path"]["kind"], "line");
    assert_eq!(paths[1]["obstacle"], 2);
    assert_eq!(paths[1]["path"]["kind"], "circle");
    assert_eq!(paths[1]["path"]["omega"], 0.5);
    assert!((paths[1]["circle_radius"].as_f64().unwrap() - 2.0).abs() < 1e-12);
    // the same scenario with its obstacles held where they start is another run
    let held = text
        .lines()
        .filter(|l| !l.starts_with("path = "))
        .collect::<Vec<_>>()
        .join("\n");
    let still = run_text(&held, "example-held");
    assert!(serde_json::to_value(&still.summary).unwrap()["obstacle_paths"].is_null());
    assert!(moving.trajectory != still.trajectory);
}

/// FNV-1a (64 bit) of a file's bytes: a fingerprint to pin a whole output
/// file in a test without shipping it.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[test]
fn chapter_7_with_its_one_static_obstacle_is_the_run_it_was_before_paths() {
    // trajectory.csv of `world run scenarios/thesis-ch7.toml --in-process`
    // as main wrote it before obstacles could move (150a031, 2 882 885
    // bytes): the static list goes through Obstacle::at and Disc, and must
    // still compute exactly what it did
    let text = std::fs::read_to_string(scenario_path("thesis-ch7.toml")).unwrap();
    let r = run_text(&text, "ch7");
    assert_eq!(r.trajectory.len(), 2_882_885);
    assert_eq!(fnv1a(&r.trajectory), 0x4dd1_bc22_5eea_2538);
    let j = serde_json::to_value(&r.summary).unwrap();
    assert!(j.get("obstacle_paths").is_none(), "{j}");
}

/// Chapter 7 (algorithm 3) with its obstacle replaced by `obstacles`.
fn ch7_with(obstacles: &str) -> String {
    let text = std::fs::read_to_string(scenario_path("thesis-ch7.toml")).unwrap();
    let a = text.find("[[obstacles]]").unwrap();
    let b = text.find("# Initial states").unwrap();
    format!("{}{obstacles}\n{}", &text[..a], &text[b..])
}

#[test]
fn the_flock_avoids_an_obstacle_crossing_its_path_that_it_would_hit_unseen() {
    // the leader drives at 3 m/s along θ = 0.61 from (3.5, 2.5); this disc
    // crosses its path perpendicularly at 1 m/s from its left, on it at
    // t = 5 s, when the leader passes there: (15.81, 11.09)
    let obstacle = "[[obstacles]]\ncentre = [12.942, 15.187]\nradius = 0.4\n\
                    path = { kind = \"line\", theta = -0.9608, v = 1.0 }\n";
    let text = ch7_with(obstacle);
    let sc = flock::Scenario::from_str(&text, Path::new("cross.toml")).unwrap();
    let (disc, r_b) = (sc.obstacles[0], sc.params.body_radius());
    let on_path = disc.at(5.0).centre;
    assert!((on_path[0] - 15.81).abs() < 0.01 && (on_path[1] - 11.09).abs() < 0.01);

    // unseen (the same flock without it), a robot drives through where
    // the disc is at that time
    let unseen = run_text(&ch7_with(""), "cross-unseen");
    let nearest = unseen
        .rows
        .iter()
        .map(|row| {
            let o = disc.at(row[0]);
            (row[2] - o.centre[0]).hypot(row[3] - o.centre[1]) - o.radius
        })
        .fold(f64::INFINITY, f64::min);
    assert!(nearest < r_b, "unseen, the nearest robot keeps {nearest} m");
    assert!(
        nearest < 0.0,
        "unseen, a robot drives into the disc: {nearest}"
    );

    // seen, nobody touches it: the β-agents of the moving disc push the
    // flock round it, and the flock stays one
    let seen = run_text(&text, "cross-seen");
    let s = &seen.summary;
    assert!(s.completed, "{s:?}");
    assert_eq!(s.collisions, 0, "{s:?}");
    assert!(s.min_obstacle_clearance.unwrap() > r_b, "{s:?}");
    assert_eq!(s.min_connectivity, 1.0);
    // its clearance is to where it is at t, not to where it started
    let t = s.min_obstacle_clearance_t.unwrap();
    let o = disc.at(t).centre;
    let expect = seen
        .rows
        .iter()
        .filter(|row| (row[0] - t).abs() < 1e-9)
        .map(|row| (row[2] - o[0]).hypot(row[3] - o[1]) - 0.4)
        .fold(f64::INFINITY, f64::min);
    assert!((s.min_obstacle_clearance.unwrap() - expect).abs() < 1e-9);
}

#[test]
fn the_study_scenarios_held_still_are_chapter_7_to_the_bit() {
    // docs/study.md sweeps their speed from 0: that point is ch. 7 itself
    let ch7 = std::fs::read_to_string(scenario_path("thesis-ch7.toml")).unwrap();
    let base = run_text(&ch7, "study-ch7");
    for (file, moving, still) in [
        ("ch7-oncoming-obstacle.toml", "v = 1.0 }", "v = 0.0 }"),
        (
            "ch7-circling-obstacle.toml",
            "omega = 0.5 }",
            "omega = 0.0 }",
        ),
    ] {
        let text = std::fs::read_to_string(scenario_path(file)).unwrap();
        assert!(text.contains(moving), "{file}");
        let held = run_text(&text.replace(moving, still), "study-held");
        assert!(held.trajectory == base.trajectory, "{file}: trajectory");
        assert!(held.metrics == base.metrics, "{file}: metrics");
        let ran = run_text(&text, "study-moving");
        assert!(ran.trajectory != base.trajectory, "{file}: it moves");
    }
}

#[test]
fn frames_read_back_show_each_disc_where_it_is_at_their_step() {
    // the live view and MCAP draw Frame::obstacles; a run read back (as
    // `world export --mcap` and the view's replay do) rebuilds them per step
    let text = std::fs::read_to_string(scenario_path("moving-obstacles.toml")).unwrap();
    let sc = flock::Scenario::from_str(&text, Path::new("moving-obstacles.toml")).unwrap();
    let dir = tmp_dir("frames");
    let w = World::new(sc.clone());
    let mut out = RunOutput::create(&dir, &w, LogOptions::default()).unwrap();
    run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    drop(out);
    std::fs::write(dir.join("scenario.toml"), &text).unwrap(); // as `world run` copies it
    let rec = world::output::recorded::Recorded::load(&dir, 250).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(rec.frames.len() >= 8, "{}", rec.frames.len());
    for f in &rec.frames {
        let want: Vec<[f64; 3]> = sc
            .obstacles
            .iter()
            .map(|o| {
                let d = o.at(f.t);
                [d.centre[0], d.centre[1], d.radius]
            })
            .collect();
        assert_eq!(f.obstacles, want, "t = {}", f.t);
    }
    let (first, last) = (&rec.frames[0], rec.frames.last().unwrap());
    assert_eq!(
        first.obstacles[0], last.obstacles[0],
        "the static disc stays"
    );
    assert!(first.obstacles[1] != last.obstacles[1], "the line moves");
    assert!(first.obstacles[2] != last.obstacles[2], "the circle moves");
}

/// `world sweep … --out <dir> --quiet` (must succeed); runs.csv's rows.
fn sweep_rows(args: &[&str], tag: &str) -> Vec<csv::StringRecord> {
    let out = tmp_dir(tag);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_world"))
        .arg("sweep")
        .args(args)
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--force"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = csv::Reader::from_path(out.join("runs.csv"))
        .unwrap()
        .records()
        .map(|r| r.unwrap())
        .collect();
    let _ = std::fs::remove_dir_all(&out);
    rows
}

#[test]
fn a_sweep_varies_an_obstacles_speed_and_its_zero_is_the_static_run() {
    let base = scenario_path("ch7-oncoming-obstacle.toml");
    let ch7 = scenario_path("thesis-ch7.toml");
    let moving = sweep_rows(
        &[
            base.to_str().unwrap(),
            "--seeds",
            "1..2",
            "--set",
            "obstacles[0].path.v=0,8",
        ],
        "sweep-v",
    );
    let still = sweep_rows(&[ch7.to_str().unwrap(), "--seeds", "1..2"], "sweep-ch7");
    assert_eq!((moving.len(), still.len()), (4, 2));
    // runs.csv: combination, the swept value, seed, then the run's figures;
    // v = 0 is ch. 7's static disc to the last digit, v = 8 another run
    fn figures(r: &csv::StringRecord, from: usize) -> Vec<&str> {
        r.iter().skip(from).collect()
    }
    for s in 0..2 {
        assert_eq!(&moving[s][1], "0");
        assert_eq!(
            figures(&moving[s], 2),
            figures(&still[s], 1),
            "seed {}",
            s + 1
        );
        assert_eq!(&moving[2 + s][1], "8");
        assert!(figures(&moving[2 + s], 2) != figures(&still[s], 1));
    }
}
