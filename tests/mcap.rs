//! The MCAP of a run reads back with the `mcap` crate: its channels and
//! schemas are Foxglove's, and its message counts are the run's — one scene
//! and one robots message per logged step, one metrics message per step,
//! one log message per event — whether written live (`--log-format mcap`,
//! a multi-process run that loses an agent) or by `world export --mcap`.

use flock_tests::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Messages per topic, and every message's JSON per topic.
fn read(path: &Path) -> (BTreeMap<String, Vec<Value>>, mcap::read::Summary) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::read::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section: the file was finished");
    let mut by_topic: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: Value = serde_json::from_slice(&m.data).expect("JSON messages");
        by_topic.entry(m.channel.topic.clone()).or_default().push(v);
    }
    (by_topic, summary)
}

fn check_schemas(summary: &mcap::read::Summary) {
    let want = [
        ("/scene", "foxglove.SceneUpdate"),
        ("/robots", "flock.Robots"),
        ("/metrics", "flock.Metrics"),
        ("/events", "foxglove.Log"),
    ];
    assert_eq!(summary.channels.len(), 4);
    for (topic, schema) in want {
        let c = summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        assert_eq!(c.message_encoding, "json");
        let s = c.schema.as_ref().expect("a schema");
        assert_eq!(s.name, schema);
        assert_eq!(s.encoding, "jsonschema");
        let _: Value = serde_json::from_slice(&s.data).expect("a JSON schema");
    }
}

fn rows(path: &Path) -> usize {
    csv::Reader::from_path(path).unwrap().records().count()
}

#[test]
fn a_live_mcap_of_a_multi_process_run_matches_its_files() {
    let tmp = TempDir::new("mcaplive");
    let out = tmp.path().join("out");
    let sc_path = with_duration("thesis-ch7.toml", 3.0, tmp.path());
    let run = unique_run("mcap");
    let mut procs = Procs::default();
    let args = ["--log-format", "mcap", "--log-every", "2"];
    start_flock_with(&mut procs, &sc_path, "lockstep", &run, &out, &args);
    // an agent lost mid-run: its events are in the MCAP too
    let summary_says = |k: u64| {
        std::fs::read_to_string(out.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|v| v["last_step"].as_u64())
            .is_some_and(|s| s >= k)
    };
    assert!(wait_until(Duration::from_secs(120), || summary_says(20)));
    procs.kill("agent-4", libc::SIGKILL);
    let st = procs.wait("world", Duration::from_secs(180));
    assert_eq!(st.and_then(|s| s.code()), Some(0));
    assert!(procs.wait_all(Duration::from_secs(60)).is_empty());
    assert_clean(&run);

    let s = summary(&out);
    let steps = s["steps_logged"].as_u64().unwrap() as usize;
    assert_eq!(steps, 301);
    let (msgs, summary) = read(&out.join("run.mcap"));
    check_schemas(&summary);
    let count = |t: &str| msgs.get(t).map_or(0, Vec::len);
    assert_eq!(
        count("/scene"),
        steps.div_ceil(2),
        "a scene per logged step"
    );
    assert_eq!(count("/robots"), steps.div_ceil(2));
    assert_eq!(count("/metrics"), rows(&out.join("metrics.csv")));
    assert_eq!(count("/metrics"), steps);
    let events = rows(&out.join("events.csv"));
    assert!(events >= 1, "the loss is an event");
    assert_eq!(count("/events"), events);
    let stats = summary.stats.expect("statistics");
    assert_eq!(
        stats.message_count as usize,
        2 * steps.div_ceil(2) + steps + events
    );
    assert!(msgs["/events"].iter().any(|e| e["message"]
        .as_str()
        .unwrap()
        .starts_with("agent_lost robot 4")));
    // the last scene draws robot 4 in the lost colour, the others not
    let last = msgs["/robots"].last().unwrap();
    let status: BTreeMap<u64, &str> = last["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["id"].as_u64().unwrap(), r["status"].as_str().unwrap()))
        .collect();
    assert_eq!(status.len(), 10);
    assert_eq!(status[&4], "lost");
    assert!(status
        .iter()
        .filter(|(id, _)| **id != 4)
        .all(|(_, s)| *s == "active"));
    let scene = msgs["/scene"].last().unwrap();
    let ids: Vec<&str> = scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids.iter().filter(|i| i.starts_with("robot/")).count(), 10);
    for want in ["links", "leader", "obstacles"] {
        assert!(ids.contains(&want), "{want} in {ids:?}");
    }
}

#[test]
fn world_export_mcap_writes_the_files_of_a_run() {
    let tmp = TempDir::new("mcapexp");
    let out = tmp.path().join("out");
    let sc_path = with_duration("thesis-ch7.toml", 2.0, tmp.path());
    std::fs::create_dir_all(&out).unwrap();
    in_process(&sc_path, &out);
    // (`world run` keeps the scenario beside its results; the library does not)
    std::fs::copy(&sc_path, out.join("scenario.toml")).unwrap();
    let o = Command::new(&bins().world)
        .arg("export")
        .arg(&out)
        .arg("--mcap")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (msgs, summary) = read(&out.join("run.mcap"));
    check_schemas(&summary);
    let steps = rows(&out.join("metrics.csv"));
    assert_eq!(steps, 201);
    assert_eq!(msgs["/scene"].len(), steps);
    assert_eq!(msgs["/metrics"].len(), steps);
    assert!(
        !msgs.contains_key("/events"),
        "an in-process run has no event"
    );
    // the robots' states are those of trajectory.csv, row for row
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let logged: Vec<(u64, f64, f64)> = rd
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[1].parse().unwrap(),
                r[2].parse().unwrap(),
                r[3].parse().unwrap(),
            )
        })
        .collect();
    let from_mcap: Vec<(u64, f64, f64)> = msgs["/robots"]
        .iter()
        .flat_map(|m| m["robots"].as_array().unwrap().clone())
        .map(|r| {
            (
                r["id"].as_u64().unwrap(),
                r["x"].as_f64().unwrap(),
                r["y"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(logged.len(), from_mcap.len());
    for (a, b) in logged.iter().zip(&from_mcap) {
        assert_eq!(a.0, b.0);
        assert!(
            (a.1 - b.1).abs() < 1e-12 && (a.2 - b.2).abs() < 1e-12,
            "{a:?} {b:?}"
        );
    }
    // and the metrics' C(t) is metrics.csv's
    let c0 = msgs["/metrics"][0]["connectivity"].as_f64().unwrap();
    let mut rd = csv::Reader::from_path(out.join("metrics.csv")).unwrap();
    let first = rd.records().next().unwrap().unwrap();
    let col = rd
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "connectivity")
        .unwrap();
    assert_eq!(first[col].parse::<f64>().unwrap(), c0);
}

#[test]
fn export_mcap_refuses_a_folder_that_is_no_run() {
    let tmp = TempDir::new("mcapbad");
    let o = Command::new(&bins().world)
        .arg("export")
        .arg(tmp.path())
        .arg("--mcap")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!tmp.path().join("run.mcap").exists());
}
