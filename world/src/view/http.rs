//! The view's HTTP server, on std sockets: one thread accepts, one thread
//! per connection answers (requests parsed by `httparse`, every answer
//! closes its connection). `/live` streams the latest frame as server-sent
//! events; a client that stops reading is dropped after [`WRITE_TIMEOUT`],
//! and nothing it does reaches the world's loop, which only replaces the
//! frame in the [`Hub`]. The server's threads run at nice 19: the frames
//! are encoded (JSON, per client) off the world's thread, and yield the CPU
//! to it and to the agents.

use super::ViewError;
use crate::scene::Frame;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// How long a write to a client may wait before the client is dropped.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections served at once (more are answered 503).
pub const MAX_CLIENTS: usize = 64;
const READ_TIMEOUT: Duration = Duration::from_secs(5);
const KEEPALIVE: Duration = Duration::from_secs(1);

const PAGE: &str = include_str!("page.html");
const SCRIPT: &str = include_str!("view.js");
const STYLE: &str = include_str!("view.css");

/// The latest frame (a lossy slot of one) and who waits for the next.
#[derive(Default)]
pub struct Hub {
    latest: Mutex<(u64, Option<Arc<Frame>>)>,
    fresh: Condvar,
    stop: AtomicBool,
    clients: AtomicUsize,
}

impl Hub {
    /// Replaces the latest frame; never waits for a client.
    pub fn publish(&self, f: Frame) {
        if let Ok(mut l) = self.latest.lock() {
            l.0 += 1;
            l.1 = Some(Arc::new(f));
        }
        self.fresh.notify_all();
    }

    /// The frame after `seen`, waiting at most `timeout`.
    fn next(&self, seen: u64, timeout: Duration) -> Option<(u64, Arc<Frame>)> {
        let l = self.latest.lock().ok()?;
        let (l, _) = self
            .fresh
            .wait_timeout_while(l, timeout, |l| {
                l.0 == seen && !self.stop.load(Ordering::Relaxed)
            })
            .ok()?;
        match &l.1 {
            Some(f) if l.0 != seen => Some((l.0, f.clone())),
            _ => None,
        }
    }

    /// Connections open now.
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Relaxed)
    }
}

/// What the server answers besides the page.
pub struct Content {
    /// `/info`: the run's fixed facts (JSON).
    pub info: String,
    /// `/replay.json`: a finished run's frames (JSON), for `world view`.
    pub replay: Option<String>,
}

/// A running server; stops (and closes its streams) on drop.
pub struct Server {
    pub addr: SocketAddr,
    pub hub: Arc<Hub>,
}

impl Server {
    pub fn start(addr: SocketAddr, content: Content) -> Result<Self, ViewError> {
        let listener =
            TcpListener::bind(addr).map_err(|source| ViewError::Bind { addr, source })?;
        let addr = listener
            .local_addr()
            .map_err(|source| ViewError::Bind { addr, source })?;
        let hub = Arc::new(Hub::default());
        let content = Arc::new(content);
        let h = hub.clone();
        std::thread::Builder::new()
            .name("view-accept".into())
            .spawn(move || accept(listener, h, content))
            .map_err(|source| ViewError::Bind { addr, source })?;
        Ok(Server { addr, hub })
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.hub.stop.store(true, Ordering::Relaxed);
        self.hub.fresh.notify_all();
        // wake the accepting thread so that it sees the stop
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(200));
    }
}

/// Lowers the calling thread to nice 19, and so every thread it starts (a
/// new thread inherits its creator's nice value): encoding the frames as
/// JSON and writing them to the browsers runs when the world's loop and
/// the agents do not need the CPU. Best effort: if it fails, the thread
/// runs as before.
fn lowest_priority() {
    // SAFETY: gettid and setpriority on this thread only (Linux: a tid
    // names one thread for PRIO_PROCESS).
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 19);
    }
}

fn accept(listener: TcpListener, hub: Arc<Hub>, content: Arc<Content>) {
    lowest_priority();
    for stream in listener.incoming() {
        if hub.stop.load(Ordering::Relaxed) {
            return;
        }
        let Ok(mut s) = stream else { continue };
        if hub.clients.fetch_add(1, Ordering::Relaxed) >= MAX_CLIENTS {
            hub.clients.fetch_sub(1, Ordering::Relaxed);
            let _ = s.set_write_timeout(Some(WRITE_TIMEOUT));
            let _ = respond(&mut s, "503 Service Unavailable", "text/plain", b"busy");
            continue;
        }
        let (h, c) = (hub.clone(), content.clone());
        let spawned = std::thread::Builder::new()
            .name("view-client".into())
            .spawn(move || {
                serve(s, &h, &c);
                h.clients.fetch_sub(1, Ordering::Relaxed);
            });
        if spawned.is_err() {
            hub.clients.fetch_sub(1, Ordering::Relaxed);
        }
    }
}

/// The path of the request on `s` (GET only), read within [`READ_TIMEOUT`].
fn request_path(s: &mut TcpStream) -> Option<String> {
    s.set_read_timeout(Some(READ_TIMEOUT)).ok()?;
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    while buf.len() < 16 * 1024 {
        let n = s.read(&mut chunk).ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
        let mut headers = [httparse::EMPTY_HEADER; 64];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(&buf) {
            Ok(httparse::Status::Complete(_)) => {
                return (req.method == Some("GET")).then(|| req.path.unwrap_or("/").to_string())
            }
            Ok(httparse::Status::Partial) => continue,
            Err(_) => return None,
        }
    }
    None
}

fn serve(mut s: TcpStream, hub: &Hub, content: &Content) {
    if s.set_write_timeout(Some(WRITE_TIMEOUT)).is_err() {
        return;
    }
    let Some(path) = request_path(&mut s) else {
        let _ = respond(&mut s, "400 Bad Request", "text/plain", b"bad request");
        return;
    };
    let path = path.split('?').next().unwrap_or("/");
    let _ = match path {
        "/" | "/index.html" => respond(
            &mut s,
            "200 OK",
            "text/html; charset=utf-8",
            PAGE.as_bytes(),
        ),
        "/view.js" => respond(&mut s, "200 OK", "text/javascript", SCRIPT.as_bytes()),
        "/view.css" => respond(&mut s, "200 OK", "text/css", STYLE.as_bytes()),
        "/info" => respond(
            &mut s,
            "200 OK",
            "application/json",
            content.info.as_bytes(),
        ),
        "/replay.json" => match &content.replay {
            Some(r) => respond(&mut s, "200 OK", "application/json", r.as_bytes()),
            None => respond(&mut s, "404 Not Found", "text/plain", b"a live run"),
        },
        "/live" => stream(&mut s, hub),
        _ => respond(&mut s, "404 Not Found", "text/plain", b"not found"),
    };
}

fn respond(s: &mut TcpStream, status: &str, kind: &str, body: &[u8]) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes())?;
    s.write_all(body)?;
    s.flush()
}

/// `/live`: every new frame as an event, a comment line when none came
/// for a second (so that a closed client is noticed).
fn stream(s: &mut TcpStream, hub: &Hub) -> std::io::Result<()> {
    s.write_all(
        b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n\r\nretry: 1000\n\n",
    )?;
    let mut seen = 0;
    while !hub.stop.load(Ordering::Relaxed) {
        match hub.next(seen, KEEPALIVE) {
            Some((k, f)) => {
                seen = k;
                let json = serde_json::to_string(&*f).unwrap_or_default();
                s.write_all(format!("data: {json}\n\n").as_bytes())?;
            }
            None => s.write_all(b": waiting\n\n")?,
        }
    }
    s.write_all(b"event: end\ndata: {}\n\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::RobotView;
    use std::io::BufReader;
    use std::time::Instant;

    /// A frame of about 1,000 robots (~100 kB of JSON).
    fn big_frame(k: u64) -> Frame {
        let robots = (0..1000)
            .map(|i| RobotView {
                id: i,
                x: i as f64 * 0.123456789,
                y: k as f64 * 0.987654321,
                theta: 0.5,
                v: 1.0,
                omega: 0.0,
                tau: None,
                status: Default::default(),
            })
            .collect();
        Frame {
            k,
            robots,
            ..Default::default()
        }
    }

    fn get_live(addr: SocketAddr) -> TcpStream {
        let mut s = TcpStream::connect(addr).unwrap();
        s.write_all(b"GET /live HTTP/1.1\r\nHost: x\r\n\r\n")
            .unwrap();
        s
    }

    #[test]
    fn a_client_that_never_reads_is_dropped_and_publishing_never_waits() {
        let content = Content {
            info: "{}".into(),
            replay: None,
        };
        let server = Server::start("127.0.0.1:0".parse().unwrap(), content).unwrap();
        let stalled = get_live(server.addr);
        let mut reader = BufReader::new(get_live(server.addr));
        let end = Instant::now() + Duration::from_secs(60);
        // publish tens of megabytes while the stalled client holds its
        // connection: every publish returns (the test would hang if not),
        // and the server closes the stalled stream within WRITE_TIMEOUT of
        // its buffers filling
        let mut k = 0;
        let mut got = String::new();
        while server.hub.clients() > 1 || k < 300 {
            assert!(Instant::now() < end, "the stalled client was never dropped");
            k += 1;
            server.hub.publish(big_frame(k));
            // the reading client keeps up
            got.clear();
            let _ = reader
                .get_mut()
                .set_read_timeout(Some(Duration::from_secs(10)));
            while !got.starts_with("data: ") {
                got.clear();
                assert!(std::io::BufRead::read_line(&mut reader, &mut got).unwrap() > 0);
            }
        }
        assert_eq!(
            server.hub.clients(),
            1,
            "the reading client is still served"
        );
        assert!(got.contains("\"robots\""));
        drop(stalled);
    }
}
