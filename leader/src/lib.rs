//! The virtual leader as a process: it owns the leader's reference (the
//! scenario's profile) and answers each world step with the leader's state
//! at that step. Stateless, so a restarted leader resynchronises to
//! whatever step the world asks for.

use flock::leader::LeaderProfile;
use flock_transport::msg::{command, monotonic_ns, LeaderMsg, LeaderRequest, LEADER_ID};
use flock_transport::ports::LeaderPorts;
use flock_transport::serve::{serve, serve_worlds, Server};
use flock_transport::{signal, IpcError, RunName};
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct Options {
    pub run: RunName,
    pub profile: LeaderProfile,
    /// The robots' offset d between A and C (the leader has their kinematics).
    pub d: f64,
    pub wait_world: Duration,
    pub wait_again: bool,
}

pub use flock_transport::Exit;

impl Options {
    /// The options of `leader --scenario <file> [--run <name>]`: the
    /// scenario's leader profile and d, the run named or else the
    /// scenario's name. Refused (the message for exit code 2) when the
    /// scenario does not load, has no `[leader]`, or the run name is bad.
    pub fn from_scenario(
        scenario: &std::path::Path,
        run: Option<&str>,
        wait_world: Duration,
        wait_again: bool,
    ) -> Result<Self, String> {
        let sc = flock_transport::load_scenario(scenario).map_err(|e| e.to_string())?;
        let Some(profile) = sc.leader else {
            return Err(format!("{} has no [leader]", scenario.display()));
        };
        let run = match run {
            Some(r) => RunName::new(r).map_err(|e| e.to_string())?,
            None => RunName::from_scenario_name(&sc.name),
        };
        Ok(Options {
            run,
            profile,
            d: sc.params.d,
            wait_world,
            wait_again,
        })
    }
}

/// The leader's answer to the world's request for one step: its state at
/// that step's time, from the profile alone (no state is kept).
pub fn reply(profile: &LeaderProfile, d: f64, req: &LeaderRequest) -> LeaderMsg {
    LeaderMsg {
        step: req.step,
        sender: LEADER_ID,
        pid: flock_transport::registry::own_pid(),
        state: profile.state_at(req.t, d).into(),
        t_publish_ns: monotonic_ns(),
    }
}

/// Runs the leader until the world stops it, disappears, or a signal comes.
pub fn run(opts: &Options) -> Result<Exit, IpcError> {
    serve_worlds(
        &opts.run,
        opts.wait_world,
        opts.wait_again,
        "leader",
        |world| {
            if !world.leader {
                return Err(IpcError::Refused(format!(
                    "run `{}` has no leader (its scenario's algorithm is flocking)",
                    opts.run
                )));
            }
            let ports =
                LeaderPorts::open(&opts.run, world.pid, opts.wait_world, &signal::requested)?;
            serve(&mut Leader { ports, opts }, &opts.run, world.pid)
        },
    )
}

/// The leader's side of the serve loop: its ports and its profile.
struct Leader<'a> {
    ports: LeaderPorts,
    opts: &'a Options,
}

impl Server for Leader<'_> {
    type Request = LeaderRequest;

    fn hello(&mut self) -> Result<(), IpcError> {
        self.ports.send_hello()
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), IpcError> {
        self.ports.wait_wake(timeout)
    }

    fn newest(&mut self) -> Result<Option<LeaderRequest>, IpcError> {
        self.ports.newest_request()
    }

    fn is_stop(&self, req: &LeaderRequest) -> bool {
        req.command == command::STOP
    }

    fn answer(&mut self, req: LeaderRequest) -> Result<(), IpcError> {
        self.ports
            .send_state(reply(&self.opts.profile, self.opts.d, &req))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flock::leader::LeaderSpec;
    use std::path::{Path, PathBuf};

    fn scenario(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name)
    }

    fn request(step: u64, t: f64) -> LeaderRequest {
        LeaderRequest {
            step,
            t,
            ..Default::default()
        }
    }

    fn profile(p: [f64; 2], theta: f64, v: f64, omega: f64) -> LeaderProfile {
        LeaderProfile::Constant(LeaderSpec { p, theta, v, omega })
    }

    #[test]
    fn the_reply_is_the_leaders_state_at_the_steps_time() {
        let pr = profile([3.5, 2.5], 0.61, 3.0, 0.0);
        let m = reply(&pr, 0.2, &request(250, 2.5));
        assert_eq!(m.step, 250);
        assert_eq!(m.sender, LEADER_ID);
        assert_eq!(m.pid, std::process::id());
        assert!(m.t_publish_ns > 0);
        // ω = 0: a straight line at v along θ, computed here
        let (s, c) = 0.61f64.sin_cos();
        let want = [3.5 + 3.0 * 2.5 * c, 2.5 + 3.0 * 2.5 * s];
        assert!((m.state.p[0] - want[0]).abs() < 1e-12, "{:?}", m.state);
        assert!((m.state.p[1] - want[1]).abs() < 1e-12, "{:?}", m.state);
        assert_eq!((m.state.theta, m.state.v, m.state.omega), (0.61, 3.0, 0.0));
        // at t = 0 the scenario's own state
        let m0 = reply(&pr, 0.2, &request(0, 0.0));
        assert_eq!(m0.state.p, [3.5, 2.5]);
    }

    #[test]
    fn a_turning_leader_follows_the_unicycle_arc() {
        // ω ≠ 0: the axle midpoint A = C − d t̂ runs on a circle of radius
        // v/ω, and C sits d ahead of it along the heading
        let (p0, th0, v, w, d) = ([1.0, -2.0], 0.3f64, 2.0, -0.4, 0.2);
        let pr = profile(p0, th0, v, w);
        let a0 = [p0[0] - d * th0.cos(), p0[1] - d * th0.sin()];
        for k in [1u64, 37, 400, 1234] {
            let t = k as f64 * 0.01;
            let m = reply(&pr, d, &request(k, t));
            let th = th0 + w * t;
            assert!(
                (m.state.theta - th).abs() < 1e-12,
                "step {k}: {:?}",
                m.state
            );
            let r = v / w;
            let a = [
                a0[0] + r * (th.sin() - th0.sin()),
                a0[1] - r * (th.cos() - th0.cos()),
            ];
            let c = [a[0] + d * th.cos(), a[1] + d * th.sin()];
            for i in 0..2 {
                assert!(
                    (m.state.p[i] - c[i]).abs() < 1e-9,
                    "step {k}: {:?} vs {c:?}",
                    m.state
                );
            }
            assert_eq!((m.state.v, m.state.omega), (v, w));
        }
    }

    #[test]
    fn the_leader_keeps_no_state_between_requests() {
        // any order, repeats, or a fresh process: the same answer per step
        let pr = profile([0.0, 0.0], 1.0, 1.5, 0.2);
        let a = reply(&pr, 0.2, &request(500, 5.0));
        let b = reply(&pr, 0.2, &request(3, 0.03));
        let c = reply(&pr, 0.2, &request(500, 5.0));
        assert_eq!(a.state, c.state);
        assert_ne!(a.state, b.state);
        assert_eq!(b.state, reply(&pr, 0.2, &request(3, 0.03)).state);
        // the time is what counts, the step is only echoed
        assert_eq!(reply(&pr, 0.2, &request(7, 5.0)).state, a.state);
    }

    #[test]
    fn options_come_from_the_scenario() {
        let w = Duration::from_secs(5);
        let path = scenario("thesis-ch6.toml");
        let o = Options::from_scenario(&path, None, w, false).unwrap();
        let sc = flock_transport::load_scenario(&path).unwrap();
        assert_eq!(o.run.as_str(), "thesis-ch6");
        assert_eq!(Some(&o.profile), sc.leader.as_ref());
        assert_eq!(o.d, sc.params.d);
        assert_eq!((o.wait_world, o.wait_again), (w, false));
        // the scenario's [leader] as written: p, θ, v, ω
        let s0 = o.profile.state_at(0.0, o.d);
        assert_eq!(s0.p, [3.5, 2.5]);
        assert_eq!((s0.theta, s0.v, s0.omega), (0.6981317007977318, 3.0, -0.3));
        let o = Options::from_scenario(&path, Some("my_run-2"), w, true).unwrap();
        assert_eq!(o.run.as_str(), "my_run-2");
        assert!(o.wait_again);
        // refusals, each saying why
        let e = Options::from_scenario(&scenario("thesis-ch5.toml"), None, w, false).unwrap_err();
        assert!(e.contains("thesis-ch5.toml has no [leader]"), "{e}");
        let e = Options::from_scenario(&path, Some("a b"), w, false).unwrap_err();
        assert!(e.contains("a b"), "{e}");
        let e =
            Options::from_scenario(Path::new("/nonexistent/l.toml"), None, w, false).unwrap_err();
        assert!(e.contains("l.toml"), "{e}");
    }

    #[test]
    fn a_waypoint_leader_replies_with_the_present_segments_velocity() {
        let w = Duration::from_secs(5);
        let o = Options::from_scenario(&scenario("leader-waypoints.toml"), None, w, false).unwrap();
        let LeaderProfile::Piecewise(pw) = &o.profile else {
            panic!("{:?}", o.profile)
        };
        // straight at the speed, turning in place at the turn rate, and at
        // rest on the last waypoint after the last segment
        let mut from = 0.0;
        for s in &pw.segments {
            let mid = 0.5 * (from + s.until);
            let m = reply(&o.profile, o.d, &request(1, mid));
            assert_eq!((m.state.v, m.state.omega), (s.v, s.omega), "at {mid}");
            assert!(s.v == 2.0 && s.omega == 0.0 || s.v == 0.0 && s.omega.abs() == 0.5);
            from = s.until;
        }
        let end = reply(&o.profile, o.d, &request(3500, 35.0)).state;
        assert_eq!((end.v, end.omega), (0.0, 0.0));
        assert!(
            (end.p[0] - 12.0).abs() < 1e-9 && (end.p[1] + 6.0).abs() < 1e-9,
            "{end:?}"
        );
    }
}
