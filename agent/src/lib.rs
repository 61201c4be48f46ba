//! One robot's controller as a process: wait for the neighbourhood of step
//! k, compute the torque with the same pure control law as the in-process
//! engine, answer. Stateless between steps, so it can be killed and
//! restarted at any moment.

use flock::body::Body;
use flock::control::{command, View};
use flock_transport::msg::{command, monotonic_ns, NeighbourhoodHeader, TorqueMsg, WireLaw};
use flock_transport::ports::AgentPorts;
use flock_transport::serve::{serve, serve_worlds, Server};
use flock_transport::{signal, IpcError, RunName};
use std::time::Duration;

/// How the agent is started.
#[derive(Debug, Clone)]
pub struct Options {
    pub run: RunName,
    pub id: u32,
    /// How long to wait for the world to appear.
    pub wait_world: Duration,
    /// After the world is gone, wait for a new world of the same run
    /// instead of exiting.
    pub wait_again: bool,
    /// Write every neighbour the agent receives to this CSV file
    /// (`step,x,y,theta,v,omega`; a step with no neighbour gives one row
    /// with empty fields): what this robot saw.
    pub trace: Option<std::path::PathBuf>,
    /// Test only: answer wrongly from some step on.
    #[cfg(feature = "test-hooks")]
    pub misbehave: Option<Misbehaviour>,
}

#[cfg(feature = "test-hooks")]
mod hooks;
#[cfg(feature = "test-hooks")]
pub use hooks::{Misbehave, Misbehaviour, SLOW_ONCE};

pub use flock_transport::Exit;

fn id_list(ids: &[u32]) -> String {
    match (ids.first(), ids.last()) {
        (Some(a), Some(b)) if (*b - *a) as usize + 1 == ids.len() => format!("{a}…{b}"),
        _ => ids
            .iter()
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// Runs the agent until the world stops it, disappears, or a signal comes.
pub fn run(opts: &Options) -> Result<Exit, IpcError> {
    let who = format!("agent {}", opts.id);
    serve_worlds(&opts.run, opts.wait_world, opts.wait_again, &who, |world| {
        if !world.robots.contains(&opts.id) {
            flock_transport::ports::report_refusal(
                &opts.run,
                world.pid,
                opts.id,
                flock_transport::msg::refusal::UNKNOWN_ID,
            );
            return Err(IpcError::Refused(format!(
                "robot {} is not part of run `{}` (its robots: {})",
                opts.id,
                opts.run,
                id_list(&world.robots)
            )));
        }
        let ports = AgentPorts::open(
            &opts.run,
            world.pid,
            opts.id,
            opts.wait_world,
            &signal::requested,
        )?;
        let mut agent = Agent::new(&ports, opts)?;
        serve(&mut agent, &opts.run, world.pid)
    })
}

/// The agent's side of the serve loop: its ports, the neighbours of the
/// last neighbourhood, the decoded law and the trace file.
struct Agent<'a> {
    ports: &'a AgentPorts,
    opts: &'a Options,
    neighbours: Vec<Body>,
    law_cache: Option<(WireLaw, flock::Law)>,
    trace: Option<std::io::BufWriter<std::fs::File>>,
}

impl<'a> Agent<'a> {
    fn new(ports: &'a AgentPorts, opts: &'a Options) -> Result<Self, IpcError> {
        let trace = match &opts.trace {
            Some(p) => Some(open_trace(p)?),
            None => None,
        };
        Ok(Agent {
            ports,
            opts,
            neighbours: Vec::new(),
            law_cache: None,
            trace,
        })
    }
}

/// Opens (appending) the trace file and writes its header.
fn open_trace(p: &std::path::Path) -> Result<std::io::BufWriter<std::fs::File>, IpcError> {
    use std::io::Write;
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(p)
        .map_err(|e| IpcError::Refused(format!("cannot open trace file {}: {e}", p.display())))?;
    let mut w = std::io::BufWriter::new(f);
    let _ = writeln!(w, "step,x,y,theta,v,omega");
    Ok(w)
}

impl Server for Agent<'_> {
    /// The header and when it was received \[ns\] (the bodies are in
    /// `neighbours`).
    type Request = (NeighbourhoodHeader, u64);

    fn hello(&mut self) -> Result<(), IpcError> {
        self.ports.send_hello()?;
        #[cfg(feature = "test-hooks")]
        hooks::after_hello(self.opts.id, self.opts.misbehave);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<(), IpcError> {
        self.ports.wait_wake(timeout)
    }

    fn newest(&mut self) -> Result<Option<Self::Request>, IpcError> {
        let h = self.ports.newest_neighbourhood(&mut self.neighbours)?;
        Ok(h.map(|h| (h, monotonic_ns())))
    }

    fn is_stop(&self, (h, _): &Self::Request) -> bool {
        h.command == command::STOP
    }

    fn spin_after(&self, (h, _): &Self::Request) -> Duration {
        Duration::from_micros(h.spin_us.into())
    }

    fn answer(&mut self, (h, t_receive_ns): Self::Request) -> Result<(), IpcError> {
        if let Some(t) = self.trace.as_mut() {
            let _ = write_trace(t, h.step, &self.neighbours);
        }
        let law = law_of(&mut self.law_cache, &h.law)?;
        #[allow(unused_mut)]
        let mut msg = answer(&law, &h, &self.neighbours, self.opts.id, t_receive_ns);
        #[cfg(feature = "test-hooks")]
        hooks::misbehave(&mut msg, h.step, self.opts.misbehave);
        self.ports.send_torque(msg)
    }

    fn stopped(&mut self) {
        use std::io::Write;
        if let Some(t) = self.trace.as_mut() {
            let _ = t.flush();
        }
    }
}

/// One neighbourhood's rows of the trace file (`step,x,y,theta,v,omega`;
/// a step with no neighbour gives one row with empty fields).
pub fn write_trace(
    w: &mut impl std::io::Write,
    step: u64,
    neighbours: &[Body],
) -> std::io::Result<()> {
    if neighbours.is_empty() {
        writeln!(w, "{step},,,,,")?;
    }
    for b in neighbours {
        writeln!(
            w,
            "{step},{},{},{},{},{}",
            b.p[0], b.p[1], b.theta, b.v, b.omega
        )?;
    }
    Ok(())
}

/// The control law the world sent, decoded once and kept while it does not
/// change; an unknown one is refused.
pub fn law_of(
    cache: &mut Option<(WireLaw, flock::Law)>,
    wire: &WireLaw,
) -> Result<flock::Law, IpcError> {
    match cache {
        Some((w, l)) if w == wire => Ok(*l),
        _ => {
            let l = wire.to_law().ok_or_else(|| {
                IpcError::Refused(format!("unknown control law (APF kind {})", wire.apf_kind))
            })?;
            *cache = Some((*wire, l));
            Ok(l)
        }
    }
}

/// The answer to the neighbourhood of one step: the torque of the pure
/// control law on what the header and payload say robot `id` sees.
pub fn answer(
    law: &flock::Law,
    h: &NeighbourhoodHeader,
    neighbours: &[Body],
    id: u32,
    t_receive_ns: u64,
) -> TorqueMsg {
    let view = View {
        own: h.own.into(),
        neighbours,
        leader_broadcast: (h.has_leader_broadcast != 0).then_some(h.leader_broadcast),
        repulsive: h.repulsive as usize,
        links: h.links as usize,
    };
    let c = command(law, &view);
    TorqueMsg {
        step: h.step,
        sender: id,
        pid: flock_transport::registry::own_pid(),
        tau: c.tau,
        t_world_publish_ns: h.t_publish_ns,
        t_receive_ns,
        t_publish_ns: monotonic_ns(),
        u_demanded: c.u_demanded,
        safeguarded: c.safeguarded as u32,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// A shipped scenario, loaded.
    pub(crate) fn scenario(name: &str) -> flock::Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name);
        flock_transport::load_scenario(&p).unwrap()
    }

    pub(crate) fn body(x: f64, y: f64, theta: f64, v: f64, omega: f64) -> Body {
        Body {
            p: [x, y],
            theta,
            v,
            omega,
        }
    }

    /// A neighbourhood header for robot 3 at step `step` under `law`.
    pub(crate) fn header(law: &flock::Law, step: u64, own: Body) -> NeighbourhoodHeader {
        NeighbourhoodHeader {
            step,
            robot: 3,
            t_publish_ns: 12345,
            t: step as f64 * 0.01,
            own: own.into(),
            law: WireLaw::from(law),
            ..Default::default()
        }
    }

    #[test]
    fn id_lists_are_ranges_when_contiguous() {
        assert_eq!(id_list(&[1, 2, 3, 4]), "1…4");
        assert_eq!(id_list(&[7]), "7…7");
        assert_eq!(id_list(&[1, 3, 4]), "1, 3, 4");
        assert_eq!(id_list(&[]), "");
    }

    #[test]
    fn the_trace_has_one_row_per_neighbour_and_an_empty_row_for_none() {
        let mut out = Vec::new();
        write_trace(&mut out, 7, &[]).unwrap();
        let a = body(1.5, -0.25, 0.3, 1.0, -0.1);
        let b = body(0.1 + 0.2, 1e-300, -3.0, 0.0, 2.5);
        write_trace(&mut out, 8, &[a, b]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert_eq!(lines[0], "7,,,,,");
        assert_eq!(lines[1], "8,1.5,-0.25,0.3,1,-0.1");
        // every value reads back to the same f64: tests match positions exactly
        let f: Vec<f64> = lines[2]
            .split(',')
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(f, [b.p[0], b.p[1], b.theta, b.v, b.omega]);
        assert!(lines[2].starts_with("8,"));
    }

    #[test]
    fn the_law_on_the_wire_is_the_scenarios_law() {
        // what the agent decodes is exactly what the in-process engine uses,
        // for every shipped scenario
        for name in ["thesis-ch5.toml", "thesis-ch6.toml", "thesis-ch7.toml"] {
            let law = scenario(name).law;
            let mut cache = None;
            assert_eq!(
                law_of(&mut cache, &WireLaw::from(&law)).unwrap(),
                law,
                "{name}"
            );
            assert!(cache.is_some());
        }
        // decoded once, and again when the world sends another law
        let (l5, l7) = (
            scenario("thesis-ch5.toml").law,
            scenario("thesis-ch7.toml").law,
        );
        assert_ne!(l5, l7);
        let mut cache = None;
        law_of(&mut cache, &WireLaw::from(&l5)).unwrap();
        assert_eq!(law_of(&mut cache, &WireLaw::from(&l7)).unwrap(), l7);
        assert_eq!(cache.unwrap().1, l7);
        // an unknown potential is refused, naming it
        let mut bad = WireLaw::from(&l5);
        bad.apf_kind = 99;
        match law_of(&mut None, &bad) {
            Err(IpcError::Refused(m)) => assert!(m.contains("APF kind 99"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_answer_is_the_control_law_on_what_the_header_says() {
        let law = scenario("thesis-ch7.toml").law;
        let own = body(1.0, 0.5, 0.4, 0.8, 0.05);
        // two linked robots, the leader, an obstacle's β-agent
        let nb = [
            body(2.2, 0.9, 0.2, 1.0, 0.0),
            body(-0.5, 1.9, 1.0, 0.5, 0.1),
            body(3.0, 2.0, 0.61, 3.0, 0.0),
            body(1.2, -1.9, -0.2, 0.6, 0.05),
        ];
        let mut h = header(&law, 42, own);
        h.count = nb.len() as u32;
        h.links = 2;
        h.repulsive = 1;
        h.has_leader_broadcast = 1;
        h.leader_broadcast = [3.0, 2.0];
        let m = answer(&law, &h, &nb, 3, 999);
        let want = command(
            &law,
            &View {
                own,
                neighbours: &nb,
                leader_broadcast: Some([3.0, 2.0]),
                repulsive: 1,
                links: 2,
            },
        );
        assert_eq!(m.tau, want.tau);
        assert_eq!(m.u_demanded, want.u_demanded);
        assert_eq!(m.safeguarded, want.safeguarded as u32);
        assert!(m.tau.iter().all(|t| t.is_finite() && *t != 0.0), "{m:?}");
        assert_eq!((m.step, m.sender, m.pid), (42, 3, std::process::id()));
        assert_eq!((m.t_world_publish_ns, m.t_receive_ns), (12345, 999));
        assert!(m.t_publish_ns > 0);
        // every field of the header counts: the broadcast only with its flag…
        let mut no_bc = h;
        no_bc.has_leader_broadcast = 0;
        let without = answer(&law, &no_bc, &nb, 3, 0);
        assert_ne!(without.tau, m.tau);
        let mut junk = no_bc;
        junk.leader_broadcast = [1e9, -1e9];
        assert_eq!(answer(&law, &junk, &nb, 3, 0).tau, without.tau);
        // …and how many neighbours are repulsive-only
        let mut rep0 = h;
        rep0.repulsive = 0;
        assert_eq!(
            answer(&law, &rep0, &nb, 3, 0).u_demanded,
            command(
                &law,
                &View {
                    own,
                    neighbours: &nb,
                    leader_broadcast: Some([3.0, 2.0]),
                    repulsive: 0,
                    links: 2,
                },
            )
            .u_demanded
        );
        // alone and at rest: no torque
        let alone = answer(&law, &header(&law, 0, Body::default()), &[], 3, 0);
        assert_eq!(alone.tau, [0.0, 0.0]);
    }
}
