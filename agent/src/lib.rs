//! One robot's controller as a process: wait for the neighbourhood of step
//! k, compute the torque with the same pure control law as the in-process
//! engine, answer. Stateless between steps, so it can be killed and
//! restarted at any moment.

use flock::control::{command, View};
use flock::ipc::ports::AgentPorts;
use flock::ipc::{iox, registry, signal, IpcError, RunName};
use flock::msg::{command, monotonic_ns, TorqueMsg, HELLO_STEP};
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
            if sample.payload().is_empty() {
                let _ = writeln!(t, "{},,,,,", h.step);
            }
            for b in sample.payload() {
                let _ = writeln!(
                    t,
                    "{},{},{},{},{},{}",
                    h.step, b.p[0], b.p[1], b.theta, b.v, b.omega
                );
            }
        }
        let law = match &law_cache {
            Some((w, l)) if *w == h.law => *l,
            _ => {
                let l = h.law.to_law().ok_or_else(|| {
                    IpcError::Refused(format!("unknown control law (APF kind {})", h.law.apf_kind))
                })?;
                law_cache = Some((h.law, l));
                l
            }
        };
        let view = View {
            own: h.own,
            neighbours: sample.payload(),
            leader_broadcast: (h.has_leader_broadcast != 0).then_some(h.leader_broadcast),
            repulsive: h.repulsive as usize,
        };
        let c = command(&law, &view);
        let mut msg = TorqueMsg {
            step: h.step,
            sender: opts.id,
            pid: std::process::id(),
            tau: c.tau,
            t_world_publish_ns: h.t_publish_ns,
            t_receive_ns,
            t_publish_ns: monotonic_ns(),
            u_demanded: c.u_demanded,
            safeguarded: c.safeguarded as u32,
            _pad: 0,
        };
        if let Some(m) = opts.misbehave.filter(|m| h.step >= m.from_step) {
            match m.kind {
                Misbehave::Nan => msg.tau = [f64::NAN, f64::NAN],
                Misbehave::WrongStep => msg.step = h.step + 1000,
                Misbehave::Slow => {
                    std::thread::sleep(Duration::from_millis(25));
                    msg.t_publish_ns = monotonic_ns();
                }
            }
        }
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
