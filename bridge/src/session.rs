//! The Zenoh session of a bridge, configured from the command line:
//! peer-to-peer, client or router mode, the endpoints to listen on and to
//! connect to, the link lease (how soon a lost link is noticed), scouting,
//! and a Zenoh configuration file for everything else.

use std::path::PathBuf;
use std::time::Duration;
use thiserror::Error;
use zenoh::Wait;

/// Zenoh's modes, as Zenoh offers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer: each bridge listens and/or connects directly.
    Peer,
    /// A client of a Zenoh router (give the router with --connect).
    Client,
    /// A router itself: other bridges (clients or peers) connect to it.
    Router,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// How a bridge reaches the other hosts.
#[derive(Debug, Clone, clap::Args)]
pub struct ZenohOptions {
    /// Zenoh mode.
    #[arg(long, value_enum, default_value_t = Mode::Peer)]
    pub mode: Mode,
    /// An endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// An endpoint to connect to, e.g. `tcp/10.0.0.1:7447` (repeatable);
    /// Zenoh keeps trying while it cannot be reached, and reconnects when
    /// the link comes back.
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// The link lease [ms]: a link silent for this long is taken for lost
    /// (and the robots behind it too). Zenoh's own default is 10000.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(100..=600_000))]
    pub lease_ms: u64,
    /// Find the other bridges by multicast scouting as well (off: only the
    /// endpoints given are used).
    #[arg(long)]
    pub scout: bool,
    /// A Zenoh configuration file (JSON5) to start from; the options above
    /// override what it says.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

#[derive(Debug, Error)]
pub enum SessionError {
    #[error("Zenoh configuration file {path}: {detail}")]
    ConfigFile { path: String, detail: String },
    #[error("Zenoh configuration `{key}` = {value}: {detail} (check the option's value)")]
    Config {
        key: &'static str,
        value: String,
        detail: String,
    },
    #[error("cannot open the Zenoh session: {0} (is the --listen endpoint's address this host's and its port free?)")]
    Open(String),
    #[error(
        "cannot reach {endpoints} within {secs:.0} s: start `bridge world --run <run> --listen …` \
         on the world's host, and check the address, the port and the firewall (Zenoh: {detail})"
    )]
    Unreachable {
        endpoints: String,
        secs: f64,
        detail: String,
    },
}

impl ZenohOptions {
    /// The Zenoh configuration these options say; `wait`: how long the
    /// first connection to the --connect endpoints may take.
    pub fn config(&self, wait: Duration) -> Result<zenoh::Config, SessionError> {
        let mut c = match &self.zenoh_config {
            Some(p) => zenoh::Config::from_file(p).map_err(|e| SessionError::ConfigFile {
                path: p.display().to_string(),
                detail: e.to_string(),
            })?,
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        let mut set = |key: &'static str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| SessionError::Config {
                    key,
                    value,
                    detail: e.to_string(),
                })
        };
        set("mode", format!("\"{}\"", self.mode.name()))?;
        if !self.listen.is_empty() {
            set("listen/endpoints", json(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", json(&self.connect))?;
            // the first connection: tried again and again for up to `wait`
            // (with a timeout of 0 a first try that found nobody listening
            // was never tried again), then a clear error; a connection
            // lost later is re-made by Zenoh for as long as it takes
            set("connect/timeout_ms", wait.as_millis().max(1).to_string())?;
            set("connect/exit_on_failure", "true".into())?;
            set(
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }".into(),
            )?;
        }
        set("scouting/multicast/enabled", self.scout.to_string())?;
        set("transport/link/tx/lease", self.lease_ms.to_string())?;
        Ok(c)
    }

    /// Opens the session, connected to the --connect endpoints (waiting up
    /// to `wait` for them).
    pub fn open(&self, wait: Duration) -> Result<zenoh::Session, SessionError> {
        zenoh::open(self.config(wait)?).wait().map_err(|e| {
            if self.connect.is_empty() {
                SessionError::Open(e.to_string())
            } else {
                SessionError::Unreachable {
                    endpoints: self.connect.join(", "),
                    secs: wait.as_secs_f64(),
                    detail: e.to_string(),
                }
            }
        })
    }

    /// The endpoints, in words, for messages.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if !self.listen.is_empty() {
            parts.push(format!("listening on {}", self.listen.join(", ")));
        }
        if !self.connect.is_empty() {
            parts.push(format!("connecting to {}", self.connect.join(", ")));
        }
        if self.scout {
            parts.push("scouting by multicast".into());
        }
        if parts.is_empty() {
            parts.push("no endpoint given".into());
        }
        format!("{} mode, {}", self.mode.name(), parts.join(", "))
    }

    /// How soon a lost link is noticed.
    pub fn lease(&self) -> Duration {
        Duration::from_millis(self.lease_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> ZenohOptions {
        ZenohOptions {
            mode: Mode::Peer,
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec![],
            lease_ms: 1000,
            scout: false,
            zenoh_config: None,
        }
    }

    #[test]
    fn the_options_become_zenoh_settings() {
        let mut o = opts();
        o.mode = Mode::Client;
        o.connect = vec!["tcp/10.1.2.3:7447".into()];
        o.lease_ms = 2500;
        let c = o.config(Duration::from_secs(3)).unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("mode"), "\"client\"");
        assert_eq!(get("connect/endpoints"), "[\"tcp/10.1.2.3:7447\"]");
        assert_eq!(get("transport/link/tx/lease"), "2500");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(
            get("connect/timeout_ms"),
            "3000",
            "the first connection gets the wait"
        );
        assert!(o.describe().contains("connecting to tcp/10.1.2.3:7447"));
    }

    #[test]
    fn a_bad_endpoint_is_refused_with_its_key() {
        let mut o = opts();
        o.listen = vec!["nonsense".into()];
        let e = o.config(Duration::from_secs(1)).unwrap_err().to_string();
        assert!(e.contains("listen/endpoints"), "{e}");
        let mut o = opts();
        o.zenoh_config = Some("/nonexistent/zenoh.json5".into());
        assert!(o
            .config(Duration::from_secs(1))
            .unwrap_err()
            .to_string()
            .contains("/nonexistent/zenoh.json5"));
    }
}
