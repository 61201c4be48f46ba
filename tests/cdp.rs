//! Headless Chromium driven through the DevTools protocol (a websocket):
//! evaluate an expression in the page, navigate, take a screenshot. The
//! browser is one of the test's [`Procs`] (killed by pid on drop).

use base64::Engine as _;
use flock_tests::{wait_until, Procs};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Debian's Chromium; installed with apt-get when missing (CI installs it
/// in `.ci/run` first).
pub fn chromium() -> PathBuf {
    let p = PathBuf::from("/usr/bin/chromium");
    if !p.exists() {
        let st = Command::new("apt-get")
            .args(["install", "-y", "-q", "chromium"])
            .status();
        assert!(
            st.is_ok_and(|s| s.success()) && p.exists(),
            "chromium is missing and `apt-get install -y chromium` failed"
        );
    }
    p
}

pub struct Browser {
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
}

/// A GET on the DevTools HTTP endpoint.
fn get(port: u16, path: &str) -> Option<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    // (Chromium keeps the connection open: read what Content-Length says)
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        let n = s.read(&mut chunk).ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
        let text = String::from_utf8_lossy(&buf);
        let Some((head, body)) = text.split_once("\r\n\r\n") else {
            continue;
        };
        let len: usize = head.lines().find_map(|l| {
            l.to_ascii_lowercase()
                .strip_prefix("content-length:")
                .map(|v| v.trim().parse().ok())
        })??;
        if body.len() >= len {
            return Some(body.to_string());
        }
    }
}

impl Browser {
    /// Starts Chromium on `url` with its profile in `profile` and connects
    /// to the page.
    pub fn launch(procs: &mut Procs, profile: &Path, url: &str) -> Self {
        let mut c = Command::new(chromium());
        c.args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--disable-extensions",
            "--window-size=1280,800",
            "--remote-debugging-port=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(url)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
        procs.spawn("chromium", &mut c);
        let port_file = profile.join("DevToolsActivePort");
        let mut port = None;
        assert!(
            wait_until(Duration::from_secs(60), || {
                port = std::fs::read_to_string(&port_file)
                    .ok()
                    .and_then(|t| t.lines().next()?.trim().parse::<u16>().ok());
                port.is_some()
            }),
            "chromium did not open its DevTools port"
        );
        let port = port.unwrap();
        let mut ws_url = None;
        assert!(
            wait_until(Duration::from_secs(30), || {
                ws_url = get(port, "/json/list")
                    .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                    .and_then(|v| {
                        v.as_array()?.iter().find(|t| t["type"] == "page")?["webSocketDebuggerUrl"]
                            .as_str()
                            .map(String::from)
                    });
                ws_url.is_some()
            }),
            "no page target in chromium"
        );
        let (ws, _) = tungstenite::connect(ws_url.unwrap()).expect("DevTools websocket");
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        }
        Browser { ws, next_id: 1 }
    }

    /// Calls a DevTools method; returns its result.
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        let msg = json!({"id": id, "method": method, "params": params});
        self.ws.send(Message::text(msg.to_string())).expect("send");
        let end = Instant::now() + Duration::from_secs(30);
        while Instant::now() < end {
            let m = self.ws.read().expect("a DevTools answer");
            let Ok(text) = m.to_text() else { continue };
            let Ok(v) = serde_json::from_str::<Value>(text) else {
                continue;
            };
            if v["id"].as_u64() == Some(id) {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
        panic!("no answer to {method} within 30 s");
    }

    /// The value of a JavaScript expression in the page (null when it throws).
    pub fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        );
        if r.get("exceptionDetails").is_some() {
            return Value::Null;
        }
        r["result"]["value"].clone()
    }

    /// Evaluates `expr` until `ok` holds of it, at most `timeout`.
    pub fn wait_for(
        &mut self,
        expr: &str,
        timeout: Duration,
        ok: impl Fn(&Value) -> bool,
    ) -> Value {
        let end = Instant::now() + timeout;
        let mut last = Value::Null;
        while Instant::now() < end {
            last = self.eval(expr);
            if ok(&last) {
                return last;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        panic!("the page did not show what was expected within {timeout:?}; last: {last}");
    }

    pub fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({"url": url}));
    }

    /// A PNG of the page.
    pub fn screenshot(&mut self) -> Vec<u8> {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().expect("screenshot data"))
            .expect("base64");
        assert!(png.starts_with(b"\x89PNG"), "a PNG");
        png
    }
}
