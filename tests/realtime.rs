//! Realtime runs: they measure time, so they run one at a time (a lock) and
//! in a test binary of their own (cargo runs test binaries one after
//! another), and assert on what the run reports.

use flock_tests::*;
use std::sync::Mutex;
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

#[test]
fn realtime_ch7_runs_in_real_time_and_reports_its_misses() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = unique_run("rt7");
    let dir = TempDir::new("rt7");
    let out = dir.path().join("out");
    let mut procs = Procs::default();
    start_flock(
        &mut procs,
        &scenario("thesis-ch7.toml"),
        "realtime",
        &run,
        &out,
    );
    let st = procs
        .wait("world", Duration::from_secs(120))
        .expect("the world finishes");
    assert!(st.success(), "{st:?}");
    assert!(procs.wait_all(Duration::from_secs(20)).is_empty());
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["steps_logged"], 2001);
    // 2000 periods of 10 ms against absolute deadlines: no drift, so the
    // run lasts 20 s (plus the last period's own work), not 20 s + Σ lateness
    let wall = s["wall_seconds"].as_f64().unwrap();
    assert!((19.99..23.0).contains(&wall), "wall time {wall} s");
    let p = &s["processes"];
    assert_eq!(p["timing"], "realtime");
    assert!(p["deadline_misses"].as_u64().is_some());
    assert!(p["max_start_jitter_ms"].as_f64().is_some());
    assert_eq!(s["min_connectivity"], 1.0);
    assert_eq!(s["collisions"], 0);
    let rate = p["deadline_miss_rate"].as_f64().unwrap();
    let misses = s["events"]["deadline_miss"].as_u64().unwrap_or(0);
    assert_eq!(misses, p["deadline_misses"].as_u64().unwrap());
    if rate < 0.01 {
        assert!(
            s["consensus_time"].is_number(),
            "no consensus with {rate} misses per agent-step"
        );
        assert!(s["leader_consensus_time"].is_number());
    }
    assert_left_nothing(&run);
}
