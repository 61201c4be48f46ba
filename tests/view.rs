//! The live view in a real browser: headless Chromium (driven through the
//! DevTools protocol) opens the view of a running ch. 7 realtime flock and
//! reads back from the page and its canvas that 10 robots move and that a
//! killed agent's robot is drawn in the lost colour; then `world view`
//! replays the finished run. Also: bad input is refused, and a client that
//! never reads does not stall the world.

use flock_tests::*;
use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

mod cdp;

static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The realtime runs of this file one at a time (each wants the cores).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}
use cdp::Browser;

/// The lost colour of the page (`COLOURS.lost`, #e31a1c).
const LOST_RGB: [i64; 3] = [227, 26, 28];
const ACTIVE_RGB: [i64; 3] = [40, 120, 181];

/// Starts `cmd` with stderr piped and waits for the `http://…/` it prints.
fn spawn_announcing(procs: &mut Procs, label: &str, cmd: &mut Command) -> String {
    procs.spawn(label, cmd.stderr(Stdio::piped()));
    let tag = label.to_string();
    let err = procs.get(label).stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            eprintln!("[{tag}] {line}");
            if let Some(i) = line.find("http://") {
                let _ = tx.send(
                    line[i..]
                        .split_whitespace()
                        .next()
                        .unwrap_or("")
                        .to_string(),
                );
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(120))
        .expect("the world printed its view's address")
}

fn close(a: [i64; 3], b: &Value) -> bool {
    (0..3).all(|i| (a[i] - b[i].as_i64().unwrap_or(-999)).abs() <= 12)
}

/// The robots the page drew, with the canvas pixel at each one's centre.
const READ_BACK: &str = r#"(() => {
  const s = flockView.state();
  const g = document.getElementById('scene').getContext('2d');
  s.robots.forEach((r) => { r.px = Array.from(g.getImageData(Math.round(r.cx), Math.round(r.cy), 1, 1).data); });
  return s;
})()"#;

fn robot(state: &Value, id: u64) -> Option<&Value> {
    state["robots"]
        .as_array()?
        .iter()
        .find(|r| r["id"].as_u64() == Some(id))
}

#[test]
fn the_live_view_shows_the_flock_and_a_killed_agent_then_replays_it() {
    let _g = serial();
    let tmp = TempDir::new("view");
    let out = tmp.path().join("out");
    let sc_path = with_duration("thesis-ch7.toml", 40.0, tmp.path());
    let sc = flock_transport::load_scenario(&sc_path).unwrap();
    let run = unique_run("view");
    let mut procs = Procs::default();
    let mut w = world_cmd(&sc_path, "realtime", &run, &out);
    w.arg("--view");
    let url = spawn_announcing(&mut procs, "world", &mut w);
    procs.spawn("leader", &mut leader_cmd(&run, &sc_path));
    for id in &sc.ids {
        procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, *id));
    }
    let profile = tmp.path().join("chromium");
    let mut b = Browser::launch(&mut procs, &profile, &url);

    // 10 robots, live, and every one of them moves
    let first = b.wait_for(READ_BACK, Duration::from_secs(90), |s| {
        s["status"] == "live" && s["robots"].as_array().is_some_and(|r| r.len() == 10)
    });
    let moved = b.wait_for(READ_BACK, Duration::from_secs(60), |s| {
        sc.ids.iter().all(|&id| {
            let (Some(a), Some(b)) = (robot(&first, id as u64), robot(s, id as u64)) else {
                return false;
            };
            let d = |k: &str| a[k].as_f64().unwrap() - b[k].as_f64().unwrap();
            d("x").hypot(d("y")) > 0.2
        })
    });
    // the canvas has each robot's status colour at its centre (most of
    // them: two may overlap): active, or rejoined where a busy machine
    // made an agent miss its first steps and come back
    let rgb = |hex: &str| -> [i64; 3] {
        let c = |k: usize| i64::from_str_radix(&hex[k..k + 2], 16).unwrap();
        [c(1), c(3), c(5)]
    };
    let robots = moved["robots"].as_array().unwrap();
    for r in robots {
        let st = r["status"].as_str().unwrap();
        assert!(st == "active" || st == "rejoined", "{st}: {moved}");
        if st == "active" {
            assert_eq!(rgb(r["colour"].as_str().unwrap()), ACTIVE_RGB, "{moved}");
        }
    }
    let drawn = robots
        .iter()
        .filter(|r| close(rgb(r["colour"].as_str().unwrap()), &r["px"]))
        .count();
    assert!(
        drawn >= 6,
        "robots drawn in their colour: {drawn} of 10: {moved}"
    );

    // a killed agent's robot turns to the lost colour
    procs.kill("agent-3", libc::SIGKILL);
    let lost = b.wait_for(READ_BACK, Duration::from_secs(60), |s| {
        robot(s, 3).is_some_and(|r| r["status"] == "lost" && close(LOST_RGB, &r["px"]))
    });
    assert_eq!(lost["robots"].as_array().unwrap().len(), 10, "{lost}");
    let png = b.screenshot();
    std::fs::write(out.join("view.png"), &png).unwrap();
    if let Ok(dir) = std::env::var("FLOCK_VIEW_FIGURE") {
        std::fs::write(Path::new(&dir).join("view.png"), &png).unwrap();
    }

    // a clean stop of the run, then its replay
    procs.kill("world", libc::SIGINT);
    let st = procs.wait("world", Duration::from_secs(60));
    assert_eq!(
        st.and_then(|s| s.code()),
        Some(0),
        "the world stopped cleanly"
    );
    let flock: Vec<String> = std::iter::once("leader".to_string())
        .chain(sc.ids.iter().map(|id| format!("agent-{id}")))
        .collect();
    for label in &flock {
        assert!(
            procs.wait(label, Duration::from_secs(60)).is_some(),
            "{label} ended"
        );
    }
    assert_clean(&run);
    replay_in_browser(&mut b, &out);
}

/// `world view` on the finished run: the frames load, the first shows 10
/// robots, the last the killed agent's robot lost.
fn replay_in_browser(b: &mut Browser, out: &Path) {
    let mut procs = Procs::default();
    let mut v = Command::new(&bins().world);
    v.arg("view").arg(out);
    let url = spawn_announcing(&mut procs, "view", &mut v);
    b.navigate(&url);
    let s = b.wait_for(READ_BACK, Duration::from_secs(60), |s| {
        s["mode"] == "replay"
            && s["frames"].as_u64().unwrap_or(0) > 0
            && s["robots"].as_array().is_some_and(|r| r.len() == 10)
    });
    let frames = s["frames"].as_u64().unwrap();
    let summary = summary(out);
    assert_eq!(
        frames,
        summary["steps_logged"].as_u64().unwrap(),
        "every step of the run"
    );
    b.eval(&format!("flockView.seek({})", frames - 1));
    let end = b.wait_for(READ_BACK, Duration::from_secs(30), |s| {
        s["idx"].as_u64() == Some(frames - 1)
            && robot(s, 3).is_some_and(|r| r["status"] == "lost" && close(LOST_RGB, &r["px"]))
    });
    assert_eq!(end["robots"].as_array().unwrap().len(), 10);
    std::fs::write(out.join("replay.png"), b.screenshot()).unwrap();
    procs.kill("view", libc::SIGINT);
    let st = procs.wait("view", Duration::from_secs(30));
    assert_eq!(
        st.and_then(|s| s.code()),
        Some(0),
        "world view stops on Ctrl-C"
    );
}

#[test]
fn bad_input_is_refused_with_exit_2() {
    let tmp = TempDir::new("viewbad");
    let world = &bins().world;
    let code = |args: &[&str]| {
        let mut c = Command::new(world);
        c.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let o = c.output().unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let empty = tmp.path().to_str().unwrap();
    let (c, e) = code(&["view", empty]);
    assert_eq!(c, Some(2), "{e}");
    assert!(e.contains("not a run's output folder"), "{e}");
    let (c, e) = code(&["view", "/no/such/folder"]);
    assert_eq!(c, Some(2), "{e}");
    let (c, e) = code(&["view", empty, "--addr", "localhost"]);
    assert_eq!(c, Some(2), "{e}");
    let sc = scenario("thesis-ch7.toml");
    let sc = sc.to_str().unwrap();
    let out = tmp.path().join("o");
    let (c, e) = code(&[
        "run",
        sc,
        "--out",
        out.to_str().unwrap(),
        "--view",
        "nowhere",
    ]);
    assert_eq!(c, Some(2), "{e}");
    assert!(!out.exists(), "nothing was touched");
}

/// A client that asks for the live stream and never reads: the world's
/// realtime run still ends on time, every step logged, and the server
/// drops that client (it sees its connection closed).
#[test]
fn a_stalled_client_does_not_stall_the_world() {
    let _g = serial();
    let tmp = TempDir::new("viewstall");
    let out = tmp.path().join("out");
    let sc_path = with_duration("thesis-ch7.toml", 8.0, tmp.path());
    let sc = flock_transport::load_scenario(&sc_path).unwrap();
    let run = unique_run("stall");
    let mut procs = Procs::default();
    let mut w = world_cmd(&sc_path, "realtime", &run, &out);
    w.arg("--view");
    let url = spawn_announcing(&mut procs, "world", &mut w);
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut stalled = TcpStream::connect(addr).unwrap();
    stalled
        .write_all(b"GET /live HTTP/1.1\r\nHost: x\r\n\r\n")
        .unwrap();
    procs.spawn("leader", &mut leader_cmd(&run, &sc_path));
    for id in &sc.ids {
        procs.spawn(&format!("agent-{id}"), &mut agent_cmd(&run, *id));
    }
    let st = procs.wait("world", Duration::from_secs(120));
    assert_eq!(st.and_then(|s| s.code()), Some(0));
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["steps_logged"].as_u64(), Some(sc.steps + 1));
    // what the stalled client would have read ends: the server let it go
    stalled
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut sink = Vec::new();
    let end = Instant::now();
    let r = stalled.read_to_end(&mut sink);
    assert!(r.is_ok(), "the connection was closed, not left open: {r:?}");
    assert!(String::from_utf8_lossy(&sink).contains("text/event-stream"));
    assert!(end.elapsed() < Duration::from_secs(30));
    assert!(procs.wait_all(Duration::from_secs(60)).is_empty());
    assert_clean(&run);
}
