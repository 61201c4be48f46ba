//! `[communication]` (issue 18; docs/model.md §11) in the in-process
//! engine: what each robot receives of its neighbours at every step, and
//! what that does to a run.

use flock::body::Body;
use flock::Scenario;
use std::path::{Path, PathBuf};
use world::engine::{NeighbourKind, World};
use world::pipeline::run_summary;
use world::{Controllers, InProcess};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// The shipped scenario `name`, `duration` seconds long, with `extra`
/// (TOML tables) at its end.
fn text_of(name: &str, duration: f64, extra: &str) -> String {
    let text = std::fs::read_to_string(scenario_path(name)).unwrap();
    let text = text.replace("duration = 20.0", &format!("duration = {duration}"));
    format!("{text}\n{extra}")
}

fn parse(text: &str) -> Scenario {
    Scenario::from_str(text, Path::new("comm.toml")).unwrap()
}

/// One step of a run as the engine sees it: the true bodies of every
/// robot and of the leader, and what each robot received (its
/// neighbourhood's bodies and kinds).
struct Step {
    robots: Vec<Body>,
    leader: Option<Body>,
    received: Vec<Vec<(NeighbourKind, Body)>>,
}

/// Steps the in-process pipeline (begin, sense, torques, integrate) to the
/// end, keeping every step.
fn steps(sc: Scenario) -> Vec<Step> {
    let mut w = World::new(sc);
    let mut ctl = InProcess;
    let mut torques = vec![[0.0, 0.0]; w.n()];
    let mut out = Vec::new();
    loop {
        if let Some(l) = ctl.begin_step(&mut w).unwrap() {
            w.set_leader(l);
        }
        w.sense(|_, _, _| {});
        ctl.torques(&mut w, &mut torques).unwrap();
        let nb = w.neighbourhoods();
        out.push(Step {
            robots: w.robots.iter().map(Body::of_robot).collect(),
            leader: w.leader,
            received: (0..w.n())
                .map(|i| {
                    nb.kinds(i)
                        .iter()
                        .copied()
                        .zip(nb.bodies(i).iter().copied())
                        .collect()
                })
                .collect(),
        });
        if w.finished() {
            return out;
        }
        w.integrate(&torques).unwrap();
    }
}

/// Every robot's state at every step, as bits.
fn trajectory(sc: Scenario) -> Vec<Vec<[u64; 5]>> {
    steps(sc)
        .into_iter()
        .map(|s| {
            s.robots
                .iter()
                .map(|b| [b.p[0], b.p[1], b.theta, b.v, b.omega].map(f64::to_bits))
                .collect()
        })
        .collect()
}

#[test]
fn absent_or_every_setting_at_zero_is_todays_run_to_the_bit() {
    for name in ["thesis-ch6.toml", "thesis-ch7.toml"] {
        let without = trajectory(parse(&text_of(name, 3.0, "")));
        let zero =
            "[communication]\nmissing = \"drop\"\nseed = 4\n[communication.dropout]\np = 0.0\n\
                    [communication.delay]\nsteps = 0\njitter = 0\n\
                    [communication.noise]\nposition = 0.0\nheading = 0.0\nv = 0.0\nomega = 0.0\n";
        let sc = parse(&text_of(name, 3.0, zero));
        assert!(sc.communication.is_none(), "all zero: off");
        assert!(
            trajectory(sc) == without,
            "{name}: zero settings changed the run"
        );
        // and the comparison can fail: a tiny noise changes the bits
        let tiny = parse(&text_of(
            name,
            3.0,
            "[communication.noise]\nposition = 1e-9\n",
        ));
        assert!(trajectory(tiny) != without, "{name}: noise did nothing");
    }
}

/// thesis-ch5.toml with every robot moving at the start (v, ω given), so
/// that a robot alone does something.
fn ch5_moving(extra: &str) -> String {
    let text = text_of("thesis-ch5.toml", 2.0, extra);
    let mut out = String::new();
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.starts_with("theta = ") {
            out.push_str("v = 0.4\nomega = 0.3\n");
        }
    }
    out
}

/// The scenario with only robot `keep` (index) of its `[[robots]]`.
fn alone(text: &str, keep: usize) -> String {
    let first = text.find("[[robots]]").unwrap();
    let (head, robots) = text.split_at(first);
    let mut parts = robots.split("[[robots]]").skip(1);
    let mine = parts.nth(keep).unwrap();
    // the tables after the last robot (the [communication] ones) stay
    let tail = robots.rsplit("[[robots]]").next().unwrap();
    let after = tail.find("\n[").map(|p| &tail[p..]).unwrap_or("");
    let mine = mine.find("\n[").map(|p| &mine[..p]).unwrap_or(mine);
    format!("{head}[[robots]]{mine}\n{after}")
}

#[test]
fn with_every_message_lost_and_drop_each_robot_moves_as_if_alone() {
    let all_lost = "[communication]\nmissing = \"drop\"\n[communication.dropout]\np = 1.0\n";
    let lost = ch5_moving(all_lost);
    let flock = trajectory(parse(&lost));
    let together = trajectory(parse(&ch5_moving("")));
    assert!(flock != together, "the neighbours act when received");
    let n = flock[0].len();
    for i in 0..n {
        let sc = parse(&alone(&lost, i));
        assert_eq!(sc.n(), 1);
        let solo = trajectory(sc);
        assert_eq!(solo.len(), flock.len());
        for (k, (a, b)) in flock.iter().zip(&solo).enumerate() {
            assert_eq!(a[i], b[0], "robot {i} at step {k}");
        }
    }
    // nobody received anyone
    for s in steps(parse(&lost)) {
        assert!(s.received.iter().all(|r| r.is_empty()));
    }
}

#[test]
fn with_a_delay_of_d_steps_a_robot_receives_the_states_of_d_steps_before() {
    let d = 4;
    let sc = parse(&text_of(
        "thesis-ch6.toml",
        2.0,
        &format!("[communication.delay]\nsteps = {d}\n"),
    ));
    let steps = steps(sc);
    let mut checked = 0;
    for (k, s) in steps.iter().enumerate() {
        let then = &steps[k.saturating_sub(d)];
        for r in &s.received {
            for &(kind, b) in r {
                match kind {
                    NeighbourKind::Robot(j) => assert_eq!(b, then.robots[j as usize], "step {k}"),
                    NeighbourKind::Leader => assert_eq!(Some(b), then.leader, "step {k}"),
                    _ => continue,
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked}");
    // and the robots moved: the old states are not the present ones
    let last = steps.last().unwrap();
    let some = last.received.iter().flatten().next().unwrap();
    if let (NeighbourKind::Robot(j), b) = *some {
        assert_ne!(b, last.robots[j as usize]);
    }
}

#[test]
fn the_links_are_the_worlds_and_the_states_are_the_channels() {
    // Bernoulli 30 % with `last`: a lost message repeats the last one; the
    // robots in a neighbourhood are the linked ones of the world
    let extra = "[communication.dropout]\np = 0.3\n[communication.noise]\nposition = 0.01\n";
    let with = steps(parse(&text_of("thesis-ch6.toml", 2.0, extra)));
    let (mut stale, mut fresh, mut total) = (0, 0, 0);
    for (k, s) in with.iter().enumerate().skip(1) {
        for (i, r) in s.received.iter().enumerate() {
            for &(kind, b) in r {
                let NeighbourKind::Robot(j) = kind else {
                    continue;
                };
                total += 1;
                let prev = with[k - 1].received[i]
                    .iter()
                    .find(|(kk, _)| *kk == kind)
                    .map(|&(_, b)| b);
                if prev == Some(b) {
                    stale += 1;
                } else {
                    fresh += 1;
                    // noisy, near the truth
                    let t = s.robots[j as usize];
                    assert_ne!(b.p, t.p);
                    assert!((b.p[0] - t.p[0]).abs() < 0.1, "{b:?} vs {t:?}");
                }
            }
        }
    }
    let share = stale as f64 / total as f64;
    assert!((share - 0.3).abs() < 0.05, "stale {stale}, fresh {fresh}");
}

#[test]
fn a_seed_gives_one_run_and_another_seed_another() {
    let extra = |seed: u64| {
        format!(
            "[communication]\nseed = {seed}\nmissing = \"extrapolate\"\n[communication.dropout]\n\
             p_good_to_bad = 0.1\np_bad_to_good = 0.3\n[communication.delay]\nsteps = 1\njitter = 2\n\
             [communication.noise]\nposition = 0.005\nheading = 0.01\nv = 0.01\nomega = 0.01\n"
        )
    };
    let a = trajectory(parse(&text_of("thesis-ch7.toml", 2.0, &extra(1))));
    let b = trajectory(parse(&text_of("thesis-ch7.toml", 2.0, &extra(1))));
    let c = trajectory(parse(&text_of("thesis-ch7.toml", 2.0, &extra(2))));
    assert!(a == b);
    assert!(a != c);
}

#[test]
fn the_summary_records_the_settings() {
    let extra = "[random]\nseed = 11\n[communication]\nmissing = \"extrapolate\"\n\
                 [communication.dropout]\np_good_to_bad = 0.05\np_bad_to_good = 0.2\nloss_bad = 0.9\n\
                 [communication.delay]\nsteps = 2\njitter = 1\n[communication.noise]\nheading = 0.02\n";
    let s = run_summary(World::new(parse(&text_of("thesis-ch6.toml", 1.0, extra)))).unwrap();
    assert!(s.completed);
    let j = serde_json::to_value(&s).unwrap();
    let c = &j["communication"];
    assert_eq!(c["seed"], 11);
    assert_eq!(c["missing"], "extrapolate");
    assert_eq!(c["dropout"]["model"], "gilbert_elliott");
    assert_eq!(c["dropout"]["p_good_to_bad"], 0.05);
    assert_eq!(c["dropout"]["loss_good"], 0.0);
    assert_eq!(c["dropout"]["loss_bad"], 0.9);
    assert!((c["mean_loss"].as_f64().unwrap() - 0.2 * 0.9).abs() < 1e-12);
    assert_eq!(c["delay"]["steps"], 2);
    assert_eq!(c["delay"]["jitter"], 1);
    assert_eq!(c["noise"]["heading"], 0.02);
    assert_eq!(c["noise"]["position"], 0.0);
    // absent: no key
    let s = run_summary(World::new(parse(&text_of("thesis-ch6.toml", 0.1, "")))).unwrap();
    assert!(serde_json::to_value(&s)
        .unwrap()
        .get("communication")
        .is_none());
}

#[test]
fn the_example_scenario_is_chapter_6_over_a_lossy_network() {
    let text = std::fs::read_to_string(scenario_path("lossy-ch6.toml")).unwrap();
    let c = parse(&text).communication.expect("the section is on");
    assert!(
        (c.dropout.mean_loss() - 1.0 / 6.0).abs() < 1e-12,
        "the comment's 16.7 %"
    );
    assert_eq!((c.delay.steps, c.delay.jitter), (2, 2));
    // without its [communication] tables it is thesis-ch6.toml
    let base = &text[..text.find("\n# What each robot receives").unwrap()];
    let ch6 = std::fs::read_to_string(scenario_path("thesis-ch6.toml")).unwrap();
    let body = |t: &str| {
        t.lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("name"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(body(base).trim_end(), body(&ch6).trim_end());
}

#[test]
fn a_bad_value_is_refused_with_its_key_and_line_and_exit_2() {
    let dir = std::env::temp_dir().join(format!("flock-comm-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = text_of(
        "thesis-ch5.toml",
        1.0,
        "[communication.delay]\nsteps = 2\njitter = -1\n",
    );
    let line = text.lines().position(|l| l.starts_with("jitter")).unwrap() + 1;
    let scen = dir.join("bad.toml");
    std::fs::write(&scen, &text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_world"))
        .args(["run", "--in-process"])
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("`communication.delay.jitter`"), "{err}");
    assert!(
        err.contains(&format!("bad.toml:{line}")),
        "line {line}: {err}"
    );
}

#[test]
fn world_run_prints_the_settings_and_summary_json_records_them() {
    let dir = std::env::temp_dir().join(format!("flock-comm-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scen = dir.join("lossy.toml");
    std::fs::write(&scen, text_of("lossy-ch6.toml", 0.2, "")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_world"))
        .args(["run", "--in-process"])
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let summary = std::fs::read_to_string(dir.join("out/summary.json")).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("communication (seed 1): dropout Gilbert–Elliott, long-run loss 16.7 %, a lost message extrapolated; delay 2 + 0..2 steps"),
        "{text}"
    );
    let j: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(j["communication"]["missing"], "extrapolate");
    assert_eq!(j["communication"]["noise"]["v"], 0.02);
}
