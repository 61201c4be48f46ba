//! The thesis's claims on the shipped scenario files (SPEC §6), run for 20 s
//! in-process, and the literal readings that SPEC.md says diverge.

use std::path::{Path, PathBuf};
use world::observe::Summary;
use world::output::{LogOptions, RunOutput};
use world::{engine::World, run, InProcess};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// A folder of its own for every call, whatever the tag: tests that run
/// the same scenario at the same time never share (or remove) one.
fn tmp_dir(tag: &str) -> PathBuf {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("flock-test-{}-{tag}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_text(text: &str, tag: &str) -> (Summary, PathBuf) {
    let sc = flock::Scenario::from_str(text, Path::new(&format!("{tag}.toml"))).unwrap();
    let dir = tmp_dir(tag);
    let w = World::new(sc);
    let mut out = RunOutput::create(&dir, &w, LogOptions::default()).unwrap();
    let o = run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    (o.summary, dir)
}

fn run_file(name: &str) -> (Summary, PathBuf) {
    let text = std::fs::read_to_string(scenario_path(name)).unwrap();
    run_text(&text, name.trim_end_matches(".toml"))
}

/// C(t) = 1 at every step, every G(0) edge kept, no collision, consensus by
/// the end, nothing non-finite.
fn assert_thesis_claims(s: &Summary, with_leader: bool) {
    assert!(s.completed, "{s:?}");
    assert!((s.t_end - 20.0).abs() < 1e-9);
    assert_eq!(s.steps_logged, 2001);
    assert_eq!(s.min_connectivity, 1.0, "connectivity lost");
    assert!(s.g0_kept, "an initial edge broke");
    assert!(s.g0_edges > 0);
    assert_eq!(s.collisions, 0);
    assert!(s.min_pair_distance.unwrap() >= 2.0 * 0.2);
    if let Some(c) = s.min_obstacle_clearance {
        assert!(c >= 0.2, "obstacle clearance {c}");
    }
    assert!(
        s.final_consensus.unwrap().all_below(0.01),
        "{:?}",
        s.final_consensus
    );
    assert!(s.consensus_time.is_some());
    if with_leader {
        assert!(s.final_leader_consensus.unwrap().all_below(0.01));
        assert!(s.leader_consensus_time.is_some());
    }
    assert!(!s.non_finite && s.diverged.is_none());
    assert!(s.max_cohesive_radius.is_finite() && s.max_cohesive_radius < 10.0);
}

#[test]
fn thesis_ch5_flocking() {
    let (s, dir) = run_file("thesis-ch5.toml");
    assert_thesis_claims(&s, false);
    // an independent implementation of SPEC.md reached consensus at ~9 s
    let t = s.consensus_time.unwrap();
    assert!((7.0..11.0).contains(&t), "consensus at {t} s");
    assert!(!dir.join("leader.csv").exists());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn thesis_ch6_leader_following() {
    let (s, dir) = run_file("thesis-ch6.toml");
    assert_thesis_claims(&s, true);
    let t = s
        .leader_consensus_time
        .unwrap()
        .max(s.consensus_time.unwrap());
    assert!(
        (6.5..10.5).contains(&t),
        "consensus at {t} s (expected ~8.5 s)"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn thesis_ch7_obstacle_avoidance() {
    let (s, dir) = run_file("thesis-ch7.toml");
    assert_thesis_claims(&s, true);
    let t = s
        .leader_consensus_time
        .unwrap()
        .max(s.consensus_time.unwrap());
    assert!(
        (12.0..18.0).contains(&t),
        "consensus at {t} s (expected ~15 s)"
    );
    // the flock is closest to the obstacle while passing it
    let tc = s.min_obstacle_clearance_t.unwrap();
    assert!((3.0..=8.0).contains(&tc), "closest approach at {tc} s");
    std::fs::remove_dir_all(dir).ok();
}

/// The literal APF-1 reading, and no sampled-data safeguard (the thesis
/// has none; with it, the literal runs do not diverge: docs/study.md).
fn literal(name: &str) -> String {
    let text = std::fs::read_to_string(scenario_path(name))
        .unwrap()
        .replace("argument = \"euclidean\"", "argument = \"sigma\"")
        .replace("hysteresis = 0.3", "hysteresis = 0.0");
    format!("{text}\n[safeguard]\nenabled = false\n")
}

#[test]
fn literal_ch6_diverges_cleanly() {
    let (s, dir) = run_text(&literal("thesis-ch6.toml"), "lit6");
    let d = s
        .diverged
        .clone()
        .expect("the literal reading must diverge");
    assert!(!s.completed);
    // speeds pass 100 m/s by t ≈ 0.05 s
    assert!(d.t <= 0.1, "{d:?}");
    assert!(
        d.quantity.contains("speed") || d.quantity.contains("yaw"),
        "{d:?}"
    );
    // the log holds every step up to the last finite one, and no NaN
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(!text.contains("NaN") && !text.contains("inf"));
    let rows = text.lines().count() - 1;
    assert_eq!(rows as u64, 10 * s.steps_logged);
    assert!((s.t_end - (d.t - 0.01)).abs() < 1e-9);
    std::fs::remove_dir_all(dir).ok();

    // without the speed guard it turns non-finite by t ≈ 0.1 s
    let unguarded = literal("thesis-ch6.toml")
        .replace("max_speed = 100.0", "max_speed = 1e300")
        .replace("max_yaw_rate = 100.0", "max_yaw_rate = 1e300");
    let (s, dir) = run_text(&unguarded, "lit6b");
    let d = s.diverged.clone().unwrap();
    assert!(s.non_finite && d.bound.is_none(), "{d:?}");
    assert!(d.t <= 0.15, "{d:?}");
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(!text.to_lowercase().contains("nan") && !text.contains("inf"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn literal_ch5_stays_finite_but_loses_edges_and_consensus() {
    let (s, dir) = run_text(&literal("thesis-ch5.toml"), "lit5");
    assert!(s.completed && s.diverged.is_none());
    assert!(!s.g0_kept);
    assert!(s.consensus_time.is_none());
    // edges are lost in the very first step
    let m = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut rd = csv::Reader::from_reader(m.as_bytes());
    let hdr = rd.headers().unwrap().clone();
    let col = hdr.iter().position(|h| h == "g0_kept").unwrap();
    let second = rd.records().nth(1).unwrap().unwrap();
    assert_eq!(&second[col], "false");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn runs_are_deterministic() {
    // (each run has a folder of its own: tmp_dir numbers them, so the
    // ch. 7 claims test, running thesis-ch7 at the same time, never shares one)
    let (_, a) = run_text(
        &std::fs::read_to_string(scenario_path("thesis-ch7.toml")).unwrap(),
        "thesis-ch7",
    );
    let ta = std::fs::read(a.join("trajectory.csv")).unwrap();
    let (_, b) = run_text(
        &std::fs::read_to_string(scenario_path("thesis-ch7.toml")).unwrap(),
        "thesis-ch7",
    );
    let tb = std::fs::read(b.join("trajectory.csv")).unwrap();
    assert_ne!(a, b, "two runs, two folders");
    assert_eq!(ta.len(), tb.len());
    assert!(ta == tb, "two runs differ");
    for f in ["metrics.csv", "leader.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap()
        );
    }
    std::fs::remove_dir_all(a).ok();
    std::fs::remove_dir_all(b).ok();
}

/// `world info` names the issue-18 settings of a scenario: moving
/// obstacles, an imperfect network, unlike robots; and says so when they
/// are off.
#[test]
fn world_info_names_moving_obstacles_communication_and_unlike_robots() {
    let info = |name: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_world"))
            .arg("info")
            .arg(scenario_path(name))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let plain = info("thesis-ch7.toml");
    for line in [
        "obstacles: 1\n",
        "communication: perfect\n",
        "unlike robots: no\n",
    ] {
        assert!(plain.contains(line), "`{line}` not in:\n{plain}");
    }
    let moving = info("moving-obstacles.toml");
    assert!(moving.contains("obstacles: 3 (2 moving)\n"), "{moving}");
    let lossy = info("lossy-ch6.toml");
    assert!(
        lossy.contains("communication (seed 1): dropout Gilbert–Elliott, long-run loss 16.7 %, a lost message extrapolated; delay 2 + 0..2 steps; noise σ position "),
        "{lossy}"
    );
    let unlike = info("unlike-robots.toml");
    assert!(
        unlike.contains("unlike robots: 1 with own parameters, 1 with own nominal parameters, seeded variation, mismatch 10 %, random-walk disturbance"),
        "{unlike}"
    );
}
