//! The virtual leader as a process: it owns the leader's reference (the
//! scenario's profile) and answers each world step with the leader's state
//! at that step. Stateless, so a restarted leader resynchronises to
//! whatever step the world asks for.

use flock::ipc::ports::LeaderPorts;
use flock::ipc::{iox, registry, signal, IpcError, RunName};
use flock::leader::LeaderProfile;
use flock::msg::{command, monotonic_ns, LeaderMsg, HELLO_STEP, LEADER_ID};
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

pub use flock::ipc::Exit;

pub fn run(opts: &Options) -> Result<Exit, IpcError> {
    signal::install();
    loop {
        let world = registry::wait_for_world(&opts.run, opts.wait_world, &signal::requested)?;
        if !world.leader {
            return Err(IpcError::Refused(format!(
                "run `{}` has no leader (its scenario's algorithm is flocking)",
                opts.run
            )));
        }
        let ports = LeaderPorts::open(&opts.run, world.pid, opts.wait_world, &signal::requested)?;
        let exit = serve(&ports, opts, world.pid)?;
        drop(ports);
        if exit == Exit::WorldGone && opts.wait_again && !signal::requested() {
            eprintln!(
                "leader: the world of run `{}` is gone; waiting for a new one",
                opts.run
            );
            continue;
        }
        return Ok(exit);
    }
}

fn serve(ports: &LeaderPorts, opts: &Options, world_pid: u32) -> Result<Exit, IpcError> {
    ports
        .state_pub
        .send_copy(LeaderMsg {
            step: HELLO_STEP,
            sender: LEADER_ID,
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
    loop {
        if signal::requested() {
            return Ok(Exit::Signal);
        }
        flock::ipc::ports::wait_events(
            &ports.wake_listener,
            Duration::from_millis(100),
            |_| {},
            "waiting for a request",
        )?;
        let mut newest = None;
        while let Some(s) = ports
            .request_sub
            .receive()
            .map_err(iox("receiving a request"))?
        {
            newest = Some(*s.payload());
        }
        let Some(req) = newest else {
            if watch.gone() {
                return Ok(Exit::WorldGone);
            }
            continue;
        };
        watch.heard();
        if req.command == command::STOP {
            return Ok(Exit::Stopped);
        }
        let state = opts.profile.state_at(req.t, opts.d);
        let msg = LeaderMsg {
            step: req.step,
            sender: LEADER_ID,
            pid: std::process::id(),
            state,
            t_publish_ns: monotonic_ns(),
        };
        ports
            .state_pub
            .send_copy(msg)
            .map_err(iox("sending the leader's state"))?;
        ports
            .ready_notifier
            .notify()
            .map_err(iox("notifying the world"))?;
    }
}
