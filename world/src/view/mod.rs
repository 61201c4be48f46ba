//! The live view of a run in the browser (`world run --view`) and the
//! replay of a finished one (`world view <dir>`): a page served by the
//! world itself, drawn on a canvas by a script shipped in the binary (no
//! internet, no build step).
//!
//! The world's loop hands a decimated [`Frame`] (at most every
//! [`LIVE_EVERY`] of wall time) to the server's [`http::Hub`], a slot of
//! one that the newest frame replaces: the loop never waits for a browser.

use crate::engine::World;
use crate::output::recorded::{Recorded, RecordedError};
use crate::report::{Event, StepMetrics};
use crate::scene::{Frame, StatusBook};
use flock::Scenario;
use serde_json::json;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

pub mod http;

/// The default address: this machine only, a free port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:0";
/// Wall time between two frames sent to the live view.
pub const LIVE_EVERY: Duration = Duration::from_millis(100);
/// A replay keeps at most this many robot-steps (frames × robots).
pub const REPLAY_BUDGET: usize = 2_000_000;

/// Why the view could not be served.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("cannot serve the view on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error(transparent)]
    Read(#[from] RecordedError),
}

/// `--view ADDR`: an address with a port (`127.0.0.1:8080`, `[::1]:0`).
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    s.parse().map_err(|_| {
        format!("`{s}` is not an address with a port such as 127.0.0.1:8080 (put --view after the scenario, or write --view=ADDR)")
    })
}

/// `/info`: what the page needs to know of the run once.
fn info(sc: &Scenario, mode: &str) -> String {
    let obstacles: Vec<[f64; 3]> = sc
        .obstacles
        .iter()
        .map(|o| [o.centre[0], o.centre[1], o.radius])
        .collect();
    json!({
        "mode": mode, "name": sc.name, "ids": sc.ids, "step": sc.step,
        "duration": sc.time(sc.steps), "r_s": sc.r_s,
        "body_radius": sc.params.body_radius(), "obstacles": obstacles,
        "leader": sc.leader.is_some()
    })
    .to_string()
}

/// The live view of a running world.
pub struct LiveFeed {
    server: http::Server,
    book: StatusBook,
    last: Option<Instant>,
}

impl LiveFeed {
    pub fn start(addr: SocketAddr, sc: &Scenario) -> Result<Self, ViewError> {
        let content = http::Content {
            info: info(sc, "live"),
            replay: None,
        };
        Ok(LiveFeed {
            server: http::Server::start(addr, content)?,
            book: StatusBook::default(),
            last: None,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.server.addr
    }

    /// A step of the world: its events always, its frame when one is due
    /// (and at the last step).
    pub fn observed(&mut self, w: &World, m: &StepMetrics, events: &[Event]) {
        self.book.events(events);
        let due = self.last.is_none_or(|l| l.elapsed() >= LIVE_EVERY);
        if due || w.finished() {
            self.last = Some(Instant::now());
            self.server
                .hub
                .publish(Frame::of_world(w, None, &self.book, Some(m)));
        }
    }
}

/// `world view <dir>`: the finished run in `dir`, served at `addr` until
/// `stop` says so.
pub fn replay(
    dir: &std::path::Path,
    addr: SocketAddr,
    announce: impl FnOnce(SocketAddr),
    stop: &dyn Fn() -> bool,
) -> Result<(), ViewError> {
    let sc = flock_transport::load_scenario(&dir.join("scenario.toml")).ok();
    let robot_steps = sc
        .as_ref()
        .map_or(1, |s| s.n().max(1) * (s.steps as usize + 1));
    let stride = robot_steps.div_ceil(REPLAY_BUDGET).max(1);
    let r = Recorded::load(dir, stride)?;
    let events: Vec<_> = r
        .events
        .iter()
        .filter(|e| e.kind != "deadline_miss")
        .map(|e| json!({"t": e.t, "kind": e.kind, "robot": e.robot, "detail": e.detail}))
        .collect();
    let replay = json!({"frames": r.frames, "events": events, "steps_logged": r.steps_logged});
    let content = http::Content {
        info: info(&r.scenario, "replay"),
        replay: Some(replay.to_string()),
    };
    drop(r);
    let server = http::Server::start(addr, content)?;
    announce(server.addr);
    while !stop() {
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}
