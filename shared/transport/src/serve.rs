//! The one serve loop of the processes the world drives (the agents and the
//! leader): find the run's world, open the ports, say hello, then answer
//! the newest request after each wake-up until the world says stop, goes
//! away or a signal comes; with `wait_again`, wait for the next world.
//!
//! What differs between an agent and the leader (their ports, what they
//! answer) is a [`Server`]; the loop is written once, here.

use crate::registry::{self, WorldRecord, WorldWatch};
use crate::{signal, Exit, IpcError, RunName};
use std::time::Duration;

/// How long one wait for a wake-up lasts before the loop looks at the stop
/// flag and at the world's liveness again.
pub const POLL: Duration = Duration::from_millis(100);

/// One process's side of the exchange with a world: what the loop of
/// [`serve`] calls, in order, for each request.
pub trait Server {
    /// What the world asks for one step (owned: taken out of the ports).
    type Request;
    /// Announces this process (step `HELLO_STEP`) to the world.
    fn hello(&mut self) -> Result<(), IpcError>;
    /// Waits up to `timeout` for the world's wake-up.
    fn wait(&mut self, timeout: Duration) -> Result<(), IpcError>;
    /// The newest request waiting, if any.
    fn newest(&mut self) -> Result<Option<Self::Request>, IpcError>;
    /// The request says the run is over.
    fn is_stop(&self, req: &Self::Request) -> bool;
    /// Answers one request.
    fn answer(&mut self, req: Self::Request) -> Result<(), IpcError>;
    /// Called once when the world said stop (flush what is buffered).
    fn stopped(&mut self) {}
    /// How long, after answering `req`, to keep looking for the next
    /// request before sleeping until woken (what the world asks for).
    fn spin_after(&self, _req: &Self::Request) -> Duration {
        Duration::ZERO
    }
}

/// Serves one world (of pid `world_pid`) until it says stop, is gone, or a
/// signal comes.
pub fn serve<S: Server>(s: &mut S, run: &RunName, world_pid: u32) -> Result<Exit, IpcError> {
    s.hello()?;
    let mut watch = WorldWatch::new(run, world_pid);
    let mut spin = Duration::ZERO;
    loop {
        if signal::requested() {
            return Ok(Exit::Signal);
        }
        let req = match look_for(s, spin)? {
            Some(req) => req,
            None => {
                s.wait(POLL)?;
                let Some(req) = s.newest()? else {
                    if watch.gone() {
                        return Ok(Exit::WorldGone);
                    }
                    continue;
                };
                req
            }
        };
        watch.heard();
        if s.is_stop(&req) {
            s.stopped();
            return Ok(Exit::Stopped);
        }
        spin = s.spin_after(&req);
        s.answer(req)?;
    }
}

/// The next request, looked for (not waited for) for up to `spin`, the CPU
/// yielded between looks: in lockstep it comes within tens of µs, and a
/// look is a read of shared memory where a sleep costs a wake-up. `None`
/// when none came (or `spin` is zero): then the loop sleeps until woken.
fn look_for<S: Server>(s: &mut S, spin: Duration) -> Result<Option<S::Request>, IpcError> {
    if spin.is_zero() {
        return Ok(None);
    }
    let end = std::time::Instant::now() + spin;
    loop {
        if let Some(req) = s.newest()? {
            return Ok(Some(req));
        }
        if std::time::Instant::now() >= end {
            return Ok(None);
        }
        std::thread::yield_now();
    }
}

/// Serves the worlds of `run` one after the other: waits up to `wait_world`
/// for a world, lets `one` open its ports and [`serve`] it; when that world
/// is gone and `wait_again` is set, waits for the next one (`who` names
/// this process in the note it prints). Installs the signal handlers.
pub fn serve_worlds(
    run: &RunName,
    wait_world: Duration,
    wait_again: bool,
    who: &str,
    mut one: impl FnMut(&WorldRecord) -> Result<Exit, IpcError>,
) -> Result<Exit, IpcError> {
    signal::install();
    loop {
        // the world's registry entry comes first: it names the world (its
        // services carry its pid) and says whether this build can talk to it
        let world = registry::wait_for_world(run, wait_world, &signal::requested)?;
        let exit = one(&world)?;
        if exit == Exit::WorldGone && wait_again && !signal::requested() {
            eprintln!("{who}: the world of run `{run}` is gone; waiting for a new one");
            continue;
        }
        return Ok(exit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scripted world: requests handed out one per wake-up (`None` = a
    /// wake-up with nothing new), every call recorded.
    struct Scripted {
        script: std::collections::VecDeque<Option<u32>>,
        /// Once the script is out: silence (`true`) or an error.
        then_silence: bool,
        log: Vec<String>,
    }

    impl Server for Scripted {
        type Request = u32;
        fn hello(&mut self) -> Result<(), IpcError> {
            self.log.push("hello".into());
            Ok(())
        }
        fn wait(&mut self, _: Duration) -> Result<(), IpcError> {
            std::thread::sleep(Duration::from_millis(5));
            Ok(())
        }
        fn newest(&mut self) -> Result<Option<u32>, IpcError> {
            match self.script.pop_front() {
                Some(r) => Ok(r),
                None if self.then_silence => Ok(None),
                None => Err(IpcError::Refused("script ran out".into())),
            }
        }
        fn is_stop(&self, req: &u32) -> bool {
            *req == 0
        }
        fn answer(&mut self, req: u32) -> Result<(), IpcError> {
            self.log.push(format!("answer {req}"));
            Ok(())
        }
        fn stopped(&mut self) {
            self.log.push("stopped".into());
        }
    }

    #[test]
    fn the_loop_says_hello_answers_in_order_and_ends_on_stop() {
        let run = RunName::new("serve-loop-unit").unwrap();
        let mut s = Scripted {
            script: [Some(3), None, Some(4), Some(0), Some(9)]
                .into_iter()
                .collect(),
            then_silence: false,
            log: Vec::new(),
        };
        // the world's pid is this process: alive, so silence is not "gone"
        let exit = serve(&mut s, &run, std::process::id()).unwrap();
        assert_eq!(exit, Exit::Stopped);
        assert_eq!(s.log, ["hello", "answer 3", "answer 4", "stopped"]);
        // the request after the stop was never taken
        assert_eq!(s.script, [Some(9)]);
    }

    /// A server whose requests come while it looks for them after an
    /// answer (lockstep's spin).
    struct Spinner {
        looks: std::collections::VecDeque<Option<u32>>,
        waits: usize,
        answered: Vec<u32>,
    }

    impl Server for Spinner {
        type Request = u32;
        fn hello(&mut self) -> Result<(), IpcError> {
            Ok(())
        }
        fn wait(&mut self, _: Duration) -> Result<(), IpcError> {
            self.waits += 1;
            Ok(())
        }
        fn newest(&mut self) -> Result<Option<u32>, IpcError> {
            Ok(self.looks.pop_front().unwrap_or(Some(0)))
        }
        fn is_stop(&self, req: &u32) -> bool {
            *req == 0
        }
        fn answer(&mut self, req: u32) -> Result<(), IpcError> {
            self.answered.push(req);
            Ok(())
        }
        fn spin_after(&self, req: &u32) -> Duration {
            // the first answer asks for a spin, the second for none
            if *req == 1 {
                Duration::from_secs(5)
            } else {
                Duration::ZERO
            }
        }
    }

    #[test]
    fn after_an_answer_the_next_request_is_looked_for_before_sleeping() {
        let run = RunName::new("serve-loop-spin").unwrap();
        let mut s = Spinner {
            // request 1 after a wait; request 2 found on the third look;
            // then nothing, then the stop after a wait
            looks: [Some(1), None, None, Some(2), None, Some(0)]
                .into_iter()
                .collect(),
            waits: 0,
            answered: Vec::new(),
        };
        assert_eq!(
            serve(&mut s, &run, std::process::id()).unwrap(),
            Exit::Stopped
        );
        assert_eq!(s.answered, [1, 2]);
        // a wait before 1, none before 2 (looked for), one before the stop
        // (no spin asked after 2), then the stop taken
        assert_eq!(s.waits, 3, "{}", s.waits);
    }

    #[test]
    fn an_error_of_the_ports_ends_the_loop_with_it() {
        let run = RunName::new("serve-loop-unit").unwrap();
        let mut s = Scripted {
            script: [Some(5)].into_iter().collect(),
            then_silence: false,
            log: Vec::new(),
        };
        match serve(&mut s, &run, std::process::id()) {
            Err(IpcError::Refused(m)) => assert_eq!(m, "script ran out"),
            other => panic!("{other:?}"),
        }
        assert_eq!(s.log, ["hello", "answer 5"]);
    }

    #[test]
    fn a_silent_world_missing_from_the_registry_is_gone() {
        // no world of this run is registered: after the watch's silence
        // (half a second) the loop ends with WorldGone, not a hang
        let run = RunName::new("serve-loop-unit-gone").unwrap();
        let mut s = Scripted {
            script: [Some(7)].into_iter().collect(),
            then_silence: true,
            log: Vec::new(),
        };
        let exit = serve(&mut s, &run, u32::MAX).unwrap();
        assert_eq!(exit, Exit::WorldGone);
        assert_eq!(s.log, ["hello", "answer 7"]);
    }
}
