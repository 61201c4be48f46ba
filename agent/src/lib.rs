//! One robot's controller as a process: wait for the neighbourhood of step
//! k, compute the torque with the same pure control law as the in-process
//! engine, answer. Stateless between steps, so it can be killed and
//! restarted at any moment.

use flock::body::Body;
use flock::control::{command, View};
use flock::ipc::ports::AgentPorts;
use flock::ipc::{iox, registry, signal, IpcError, RunName};
use flock::msg::{command, monotonic_ns, NeighbourhoodHeader, TorqueMsg, WireLaw, HELLO_STEP};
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
    pub misbehave: Option<Misbehaviour>,
}

/// A wrong answer, for testing how the world copes (`agent --misbehave`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Misbehave {
    /// Non-finite torques.
    Nan,
    /// Torques stamped with another step than the one asked.
    WrongStep,
    /// Right torques, 25 ms late (after any 10 ms period's deadline).
    Slow,
}

/// What to answer wrongly, and from which step on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Misbehaviour {
    pub kind: Misbehave,
    pub from_step: u64,
}

impl std::str::FromStr for Misbehave {
    type Err = String;
    /// `nan`, `wrong-step` or `slow` (`agent --misbehave`).
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "nan" => Ok(Misbehave::Nan),
            "wrong-step" => Ok(Misbehave::WrongStep),
            "slow" => Ok(Misbehave::Slow),
            _ => Err(format!("`{s}`: nan, wrong-step or slow")),
        }
    }
}

pub use flock::ipc::Exit;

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
    signal::install();
    loop {
        // the world's registry entry comes first: it names the world (its
        // services carry its pid) and says whether this build can talk to it
        let world = registry::wait_for_world(&opts.run, opts.wait_world, &signal::requested)?;
        if !world.robots.contains(&opts.id) {
            flock::ipc::ports::report_refusal(
                &opts.run,
                world.pid,
                opts.id,
                flock::msg::refusal::UNKNOWN_ID,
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
        let exit = serve(&ports, opts, world.pid)?;
        drop(ports);
        if exit == Exit::WorldGone && opts.wait_again && !signal::requested() {
            eprintln!(
                "agent {}: the world of run `{}` is gone; waiting for a new one",
                opts.id, opts.run
            );
            continue;
        }
        return Ok(exit);
    }
}

fn serve(ports: &AgentPorts, opts: &Options, world_pid: u32) -> Result<Exit, IpcError> {
    use std::io::Write;
    let mut trace = match &opts.trace {
        Some(p) => {
            let f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(|e| {
                    IpcError::Refused(format!("cannot open trace file {}: {e}", p.display()))
                })?;
            let mut w = std::io::BufWriter::new(f);
            let _ = writeln!(w, "step,x,y,theta,v,omega");
            Some(w)
        }
        None => None,
    };
    // announce this process (the world takes a restarted agent back on it)
    ports
        .torque_pub
        .send_copy(TorqueMsg {
            step: HELLO_STEP,
            sender: opts.id,
            pid: std::process::id(),
            t_publish_ns: monotonic_ns(),
            ..Default::default()
        })
        .map_err(iox("sending hello"))?;
    ports
        .ready_notifier
        .notify()
        .map_err(iox("notifying the world"))?;
    let mut watch = registry::WorldWatch::new(&opts.run, world_pid);
    let mut law_cache: Option<(flock::msg::WireLaw, flock::Law)> = None;
    loop {
        if signal::requested() {
            return Ok(Exit::Signal);
        }
        flock::ipc::ports::wait_events(
            &ports.wake_listener,
            Duration::from_millis(100),
            |_| {},
            "waiting for a neighbourhood",
        )?;
        // only the newest neighbourhood matters
        let mut newest = None;
        while let Some(s) = ports
            .nbhd_sub
            .receive()
            .map_err(iox("receiving a neighbourhood"))?
        {
            newest = Some(s);
        }
        let Some(sample) = newest else {
            if watch.gone() {
                return Ok(Exit::WorldGone);
            }
            continue;
        };
        let t_receive_ns = monotonic_ns();
        watch.heard();
        let h = *sample.user_header();
        if h.command == command::STOP {
            if let Some(t) = trace.as_mut() {
                let _ = t.flush();
            }
            return Ok(Exit::Stopped);
        }
        if let Some(t) = trace.as_mut() {
            let _ = write_trace(t, h.step, sample.payload());
        }
        let law = law_of(&mut law_cache, &h.law)?;
        let msg = answer(
            &law,
            &h,
            sample.payload(),
            opts.id,
            t_receive_ns,
            opts.misbehave,
        );
        drop(sample);
        ports
            .torque_pub
            .send_copy(msg)
            .map_err(iox("sending a torque"))?;
        ports
            .ready_notifier
            .notify()
            .map_err(iox("notifying the world"))?;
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
/// control law on what the header and payload say robot `id` sees (or the
/// wrong answer `misbehave` asks for, from its step on).
pub fn answer(
    law: &flock::Law,
    h: &NeighbourhoodHeader,
    neighbours: &[Body],
    id: u32,
    t_receive_ns: u64,
    misbehave: Option<Misbehaviour>,
) -> TorqueMsg {
    let view = View {
        own: h.own,
        neighbours,
        leader_broadcast: (h.has_leader_broadcast != 0).then_some(h.leader_broadcast),
        repulsive: h.repulsive as usize,
        links: h.links as usize,
    };
    let c = command(law, &view);
    let mut msg = TorqueMsg {
        step: h.step,
        sender: id,
        pid: std::process::id(),
        tau: c.tau,
        t_world_publish_ns: h.t_publish_ns,
        t_receive_ns,
        t_publish_ns: monotonic_ns(),
        u_demanded: c.u_demanded,
        safeguarded: c.safeguarded as u32,
        _pad: 0,
    };
    if let Some(m) = misbehave.filter(|m| h.step >= m.from_step) {
        match m.kind {
            Misbehave::Nan => msg.tau = [f64::NAN, f64::NAN],
            Misbehave::WrongStep => msg.step = h.step + 1000,
            Misbehave::Slow => {
                std::thread::sleep(Duration::from_millis(25));
                msg.t_publish_ns = monotonic_ns();
            }
        }
    }
    msg
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn scenario(name: &str) -> flock::Scenario {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name);
        flock::Scenario::load(&p).unwrap()
    }

    fn body(x: f64, y: f64, theta: f64, v: f64, omega: f64) -> Body {
        Body {
            p: [x, y],
            theta,
            v,
            omega,
        }
    }

    /// A neighbourhood header for robot 3 at step `step` under `law`.
    fn header(law: &flock::Law, step: u64, own: Body) -> NeighbourhoodHeader {
        NeighbourhoodHeader {
            step,
            robot: 3,
            t_publish_ns: 12345,
            t: step as f64 * 0.01,
            own,
            law: WireLaw::from(law),
            ..Default::default()
        }
    }

    #[test]
    fn misbehaviours_parse_by_name() {
        assert_eq!("nan".parse::<Misbehave>(), Ok(Misbehave::Nan));
        assert_eq!("wrong-step".parse::<Misbehave>(), Ok(Misbehave::WrongStep));
        assert_eq!("slow".parse::<Misbehave>(), Ok(Misbehave::Slow));
        let e = "late".parse::<Misbehave>().unwrap_err();
        assert!(e.contains("`late`") && e.contains("wrong-step"), "{e}");
        assert!("NaN".parse::<Misbehave>().is_err());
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
        let m = answer(&law, &h, &nb, 3, 999, None);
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
        let without = answer(&law, &no_bc, &nb, 3, 0, None);
        assert_ne!(without.tau, m.tau);
        let mut junk = no_bc;
        junk.leader_broadcast = [1e9, -1e9];
        assert_eq!(answer(&law, &junk, &nb, 3, 0, None).tau, without.tau);
        // …and how many neighbours are repulsive-only
        let mut rep0 = h;
        rep0.repulsive = 0;
        assert_eq!(
            answer(&law, &rep0, &nb, 3, 0, None).u_demanded,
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
        let alone = answer(&law, &header(&law, 0, Body::default()), &[], 3, 0, None);
        assert_eq!(alone.tau, [0.0, 0.0]);
    }

    #[test]
    fn misbehaviour_starts_at_its_step() {
        let law = scenario("thesis-ch5.toml").law;
        let own = body(0.0, 0.0, 0.0, 0.5, 0.0);
        let nb = [body(1.0, 0.5, 0.3, 0.2, 0.1)];
        let at = |step: u64, kind: Misbehave| {
            let mut h = header(&law, step, own);
            h.count = 1;
            h.links = 1;
            let m = Misbehaviour {
                kind,
                from_step: 10,
            };
            (
                answer(&law, &h, &nb, 3, 0, Some(m)),
                answer(&law, &h, &nb, 3, 0, None),
            )
        };
        for kind in [Misbehave::Nan, Misbehave::WrongStep, Misbehave::Slow] {
            let (bad, good) = at(9, kind);
            assert_eq!(
                (bad.step, bad.tau),
                (good.step, good.tau),
                "{kind:?} before its step"
            );
        }
        let (bad, good) = at(10, Misbehave::Nan);
        assert!(bad.tau.iter().all(|t| t.is_nan()) && good.tau.iter().all(|t| t.is_finite()));
        assert_eq!(bad.step, 10);
        let (bad, good) = at(11, Misbehave::WrongStep);
        assert_eq!((bad.step, bad.tau), (1011, good.tau));
        // slow: the right torque, published 25 ms after it was computed
        let before = monotonic_ns();
        let (bad, good) = at(10, Misbehave::Slow);
        assert!(bad.t_publish_ns >= before + 25_000_000, "{bad:?}");
        assert_eq!((bad.step, bad.tau), (good.step, good.tau));
    }
}
