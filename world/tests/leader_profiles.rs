//! Leader profiles beyond a constant velocity (issue 18), run in-process on
//! chapter 6's leader following: the flock follows the profile it is given.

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
    let d = std::env::temp_dir().join(format!("flock-leader-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// thesis-ch6.toml with its `[leader]` table replaced.
fn ch6_with(leader: &str) -> String {
    let text = std::fs::read_to_string(scenario_path("thesis-ch6.toml")).unwrap();
    let a = text.find("[leader]").unwrap();
    let b = a + text[a..].find("[[robots]]").unwrap();
    format!("{}{leader}\n{}", &text[..a], &text[b..])
}

/// The end of a run: its summary, the leader's last position and the
/// flock's mean position at the last step (from the run's own files).
struct End {
    summary: Summary,
    leader: [f64; 2],
    mean: [f64; 2],
}

fn run_text(text: &str, tag: &str) -> End {
    let sc = flock::Scenario::from_str(text, Path::new(&format!("{tag}.toml"))).unwrap();
    let n = sc.n();
    let dir = tmp_dir(tag);
    let w = World::new(sc);
    let mut out = RunOutput::create(&dir, &w, LogOptions::default()).unwrap();
    let o = run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    drop(out);
    let rows = |f: &str| -> Vec<csv::StringRecord> {
        let mut rd = csv::Reader::from_path(dir.join(f)).unwrap();
        rd.records().map(|r| r.unwrap()).collect()
    };
    let xy = |r: &csv::StringRecord, i: usize| -> f64 { r[i].parse().unwrap() };
    let traj = rows("trajectory.csv");
    let last = &traj[traj.len() - n..];
    let mean = [
        last.iter().map(|r| xy(r, 2)).sum::<f64>() / n as f64,
        last.iter().map(|r| xy(r, 3)).sum::<f64>() / n as f64,
    ];
    let lead = rows("leader.csv");
    let l = lead.last().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    End {
        summary: o.summary,
        leader: [xy(l, 1), xy(l, 2)],
        mean,
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The flock ended around its leader, moving with it, its graph whole.
fn assert_follows(e: &End, what: &str) {
    let s = &e.summary;
    assert!(s.completed, "{what}: {s:?}");
    assert_eq!(s.collisions, 0, "{what}");
    assert_eq!(s.min_connectivity, 1.0, "{what}: connectivity lost");
    let near = dist(e.mean, e.leader);
    eprintln!(
        "{what}: leader ends at {:?}, flock mean {near:.3} m from it, final errors {:?}",
        e.leader, s.final_leader_consensus
    );
    // (the flock gathers around it, trailing by about 1.3 m: within R_s = 3)
    assert!(
        near < 2.0,
        "{what}: the flock's mean is {near} m from the leader"
    );
    let c = s.final_leader_consensus.unwrap();
    assert!(
        c.max() < 0.05,
        "{what}: final errors against the leader {c:?}"
    );
}

#[test]
fn the_flock_follows_a_piecewise_leader_not_the_constant_one() {
    let start = "[leader]\np = [3.5, 2.5]\ntheta = 0.6981317007977318\n";
    let piecewise = run_text(
        &ch6_with(&format!(
            "{start}segments = [\n  {{ until = 6.0, v = 3.0, omega = 0.0 }},\n  {{ until = 10.0, v = 2.0, omega = 0.5 }},\n  {{ v = 2.5, omega = 0.0 }},\n]"
        )),
        "piecewise",
    );
    let constant = run_text(
        &ch6_with(&format!("{start}v = 3.0\nomega = 0.0")),
        "constant",
    );
    assert_follows(&piecewise, "piecewise");
    assert_follows(&constant, "constant");
    // the two leaders end far apart, and each flock with its own
    let apart = dist(piecewise.leader, constant.leader);
    assert!(apart > 10.0, "the leaders end {apart} m apart");
    assert!(dist(piecewise.mean, constant.leader) > apart - 2.0);
}

#[test]
fn the_waypoint_scenario_ends_on_its_last_waypoint_with_the_flock() {
    let text = std::fs::read_to_string(scenario_path("leader-waypoints.toml")).unwrap();
    let e = run_text(&text, "waypoints");
    assert!((e.summary.t_end - 35.0).abs() < 1e-9);
    // the leader rests on the last waypoint, the flock around it
    assert!(dist(e.leader, [12.0, -6.0]) < 1e-6, "{:?}", e.leader);
    assert_follows(&e, "waypoints");
    // summary.json records the profile, planned into its segments
    let j = serde_json::to_value(&e.summary).unwrap();
    let l = &j["leader_profile"];
    assert_eq!(l["kind"], "piecewise");
    assert_eq!(l["p"], serde_json::json!([3.5, 2.5]));
    let segs = l["segments"].as_array().unwrap();
    assert_eq!(segs.iter().filter(|s| s["v"] == 2.0).count(), 3, "{segs:?}");
}
