//! The MCAP of a run reads back with the `mcap` crate: its channels and
//! schemas are Foxglove's, and its message counts are the run's — one scene
//! and one robots message per logged step, one metrics message per step,
//! one log message per event — whether written live (`--log-format mcap`,
//! a multi-process run that loses an agent) or by `world export --mcap`.
//! And a run logged as `run.mcap` only is exported, plotted and replayed
//! as its CSV twin is.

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

    // the MCAP alone (no trajectory file) exports, and replays with the loss
    let o = Command::new(&bins().world)
        .arg("export")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let in_mcap: usize = msgs["/robots"]
        .iter()
        .map(|m| m["robots"].as_array().unwrap().len())
        .sum();
    assert_eq!(rows(&out.join("trajectory.csv")), in_mcap);
    std::fs::remove_file(out.join("trajectory.csv")).unwrap();
    let (_, replay) = replay_of(&out);
    let frames = replay["frames"].as_array().unwrap();
    assert_eq!(frames.len(), steps.div_ceil(2));
    let lost: Vec<u64> = frames.last().unwrap()["robots"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["status"] == "lost")
        .map(|r| r["id"].as_u64().unwrap())
        .collect();
    assert_eq!(lost, [4], "the replay shows the loss the events tell");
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

/// `world run --in-process` of `sc` into `out`, with `args`.
fn run_in_process(sc: &Path, out: &Path, args: &[&str]) {
    let o = Command::new(&bins().world)
        .args(["run", "--in-process", "--quiet"])
        .arg(sc)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The body of `GET path` from the server at `addr` (`host:port`).
fn http_get(addr: &str, path: &str) -> Vec<u8> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut all = Vec::new();
    s.read_to_end(&mut all).unwrap();
    let at = all
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("an HTTP answer");
    assert!(all.starts_with(b"HTTP/1.1 200"), "{path}");
    all[at + 4..].to_vec()
}

/// `world view dir`: its `/info` and `/replay.json`, then a Ctrl-C.
fn replay_of(dir: &Path) -> (Value, Value) {
    use std::io::BufRead;
    let mut procs = Procs::default();
    let mut c = Command::new(&bins().world);
    c.arg("view").arg(dir).stderr(std::process::Stdio::piped());
    procs.spawn("view", &mut c);
    let err = procs.get("view").stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if let Some(i) = line.find("http://") {
                let url = line[i + 7..].split_whitespace().next().unwrap_or("");
                let _ = tx.send(url.trim_end_matches('/').to_string());
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(120))
        .expect("world view printed its address");
    let get = |p: &str| -> Value { serde_json::from_slice(&http_get(&addr, p)).unwrap() };
    let (info, replay) = (get("/info"), get("/replay.json"));
    procs.kill("view", libc::SIGINT);
    let st = procs.wait("view", Duration::from_secs(30));
    assert_eq!(st.and_then(|s| s.code()), Some(0));
    (info, replay)
}

/// The figures `world plot dir` draws, by name, with their SVG.
fn figures(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let o = Command::new(&bins().world)
        .arg("plot")
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_dir(dir.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "svg"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
    }
}

/// A run logged as `run.mcap` only (no trajectory file: check) is read by
/// `world export`, `world plot` and `world view` as the CSV run of the
/// same scenario is: the same `trajectory.csv` to the byte, the same
/// figures, the same replayed frames.
#[test]
fn an_mcap_only_run_exports_plots_and_replays_as_its_csv_twin() {
    let tmp = TempDir::new("mcaponly");
    let sc = with_duration("thesis-ch7.toml", 4.0, tmp.path());
    let (csv, mcap) = (tmp.path().join("csv"), tmp.path().join("mcap"));
    run_in_process(&sc, &csv, &[]);
    run_in_process(&sc, &mcap, &["--log-format", "mcap"]);
    for f in ["trajectory.csv", "trajectory.bin", "trajectory.zst"] {
        assert!(!mcap.join(f).exists(), "an MCAP run writes no {f}");
    }
    // each command on a fresh copy of the MCAP-only folder
    let [to_export, to_plot, to_view] =
        ["export", "plot", "view"].map(|n| tmp.path().join(format!("mcap-{n}")));
    for d in [&to_export, &to_plot, &to_view] {
        copy_dir(&mcap, d);
    }

    let o = Command::new(&bins().world)
        .arg("export")
        .arg(&to_export)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = std::fs::read(csv.join("trajectory.csv")).unwrap();
    let got = std::fs::read(to_export.join("trajectory.csv")).unwrap();
    assert_eq!(rows(&csv.join("trajectory.csv")), 401 * 10);
    assert!(
        got == want,
        "world export of run.mcap gives the CSV run's bytes"
    );

    let (a, b) = (figures(&csv), figures(&to_plot));
    assert!(a.len() >= 4, "{:?}", a.keys());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, svg) in &a {
        assert!(*svg == b[name], "{name} differs");
    }

    let (info_a, replay_a) = replay_of(&csv);
    let (info_b, replay_b) = replay_of(&to_view);
    assert_eq!(info_a, info_b);
    assert_eq!(replay_a["frames"].as_array().map(Vec::len), Some(401));
    assert!(replay_a == replay_b, "the replays serve the same frames");
}

/// A killed run's MCAP (no summary section) gives its whole steps and
/// exit 4, naming the file; one that is no MCAP is refused with exit 2.
#[test]
fn a_cut_short_mcap_exports_its_whole_steps_with_exit_4() {
    let tmp = TempDir::new("mcapcut");
    let sc = with_duration("thesis-ch7.toml", 4.0, tmp.path());
    let full = tmp.path().join("full");
    run_in_process(&sc, &full, &["--log-format", "mcap", "--log-every", "2"]);
    let export = |dir: &Path| {
        let o = Command::new(&bins().world)
            .arg("export")
            .arg(dir)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    assert_eq!(export(&full).0, Some(0));
    let every_step = rows(&full.join("trajectory.csv"));
    assert_eq!(every_step, 201 * 10, "every other step of 401");

    let cut = tmp.path().join("cut");
    copy_dir(&full, &cut);
    std::fs::remove_file(cut.join("trajectory.csv")).unwrap();
    let bytes = std::fs::read(full.join("run.mcap")).unwrap();
    std::fs::write(cut.join("run.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let (code, err) = export(&cut);
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("run.mcap") && err.contains("of the 201"),
        "{err}"
    );
    let kept = rows(&cut.join("trajectory.csv"));
    assert!(
        kept > 0 && kept < every_step && kept.is_multiple_of(10),
        "{kept}"
    );
    // what it kept is the start of the whole export, row for row
    let whole = std::fs::read_to_string(full.join("trajectory.csv")).unwrap();
    let part = std::fs::read_to_string(cut.join("trajectory.csv")).unwrap();
    assert!(whole.starts_with(&part));

    std::fs::write(cut.join("run.mcap"), b"not an mcap").unwrap();
    let (code, err) = export(&cut);
    assert_eq!(code, Some(2), "{err}");
}
