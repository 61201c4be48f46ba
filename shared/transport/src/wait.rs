//! Waiting on an iceoryx2 listener until an exact deadline.
//!
//! `Listener::timed_wait` (iceoryx2 0.10, unix-datagram events) sets the
//! socket's `SO_RCVTIMEO`, which Linux counts in whole jiffies (4 ms on a
//! 250 Hz kernel): a wait can end up to a jiffy early or late, and a loop of
//! them to the deadline of a realtime step ended 9 ms past it on this
//! project's VM (the step that waited for a just-killed agent took 19 ms of
//! a 10 ms period, so the next step started late and every other agent
//! missed it). Here the listener's file descriptor is waited on with
//! `ppoll`, whose timeout is a high-resolution timer, until the deadline on
//! CLOCK_MONOTONIC ([`crate::msg::monotonic_ns`]); the events are then taken
//! with the listener's non-blocking `try_wait`.

use super::{iox, IpcError};
use crate::msg::monotonic_ns;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;
use std::time::Duration;

/// Calls `f(event id)` for every event of `listener` that arrives before
/// CLOCK_MONOTONIC reaches `deadline_ns`, returning as soon as there is at
/// least one (or at once when some are pending). Without an event it
/// returns at the deadline, never before it. A signal (EINTR) is an early
/// return: the processes check their stop flag after every wait. Returns
/// whether any event came.
pub fn wait_until(
    listener: &Listener<ipc::Service>,
    deadline_ns: u64,
    mut f: impl FnMut(usize),
    what: &str,
) -> Result<bool, IpcError> {
    // SAFETY: the descriptor belongs to the listener, which outlives this
    // call; it is only polled, never closed or read here.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    loop {
        // first what is pending: iceoryx2 sends no datagram for an event
        // that finds the listener already notified, so the descriptor alone
        // can miss it; `try_wait` also resets that state
        match listener.try_wait(|a| f(a.id.as_value())) {
            Ok(0) => {}
            Ok(_) => return Ok(true),
            Err(ListenerWaitError::InterruptSignal) => return Ok(false),
            Err(e) => return Err(iox(what)(e)),
        }
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Ok(false);
        }
        match poll_readable(fd, deadline_ns - now) {
            Ok(_) => {} // readable or timed out: look again (above)
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => return Ok(false),
            Err(e) => {
                return Err(IpcError::Os {
                    what: what.to_string(),
                    source: e,
                })
            }
        }
    }
}

/// [`wait_until`] `timeout` from now, for callers that need no answer.
pub fn wait_events(
    listener: &Listener<ipc::Service>,
    timeout: Duration,
    f: impl FnMut(usize),
    what: &str,
) -> Result<(), IpcError> {
    let ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
    wait_until(listener, monotonic_ns().saturating_add(ns), f, what).map(|_| ())
}

/// Waits at most `ns` nanoseconds until one of `fds` is readable (a
/// listener's descriptor, an eventfd, …) and says which are. For a process
/// that waits on several sources at once (the Zenoh bridge); it must take
/// each listener's pending events with `try_wait` before it waits, as
/// [`wait_until`] does. A signal (EINTR) is an early return with none.
pub fn wait_readable(fds: &[i32], ns: u64) -> std::io::Result<Vec<bool>> {
    let mut p: Vec<libc::pollfd> = fds
        .iter()
        .map(|&fd| libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        })
        .collect();
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000).min(i32::MAX as u64) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: pollfds and a timespec we own; no signal mask change.
    let r = unsafe {
        libc::ppoll(
            p.as_mut_ptr(),
            p.len() as libc::nfds_t,
            &ts,
            std::ptr::null(),
        )
    };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(vec![false; fds.len()]);
        }
        return Err(e);
    }
    Ok(p.iter().map(|q| q.revents != 0).collect())
}

/// `ppoll` on one descriptor for reading, at most `ns` nanoseconds; true
/// when it is readable.
fn poll_readable(fd: i32, ns: u64) -> std::io::Result<bool> {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000).min(i32::MAX as u64) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: one pollfd and one timespec we own; no signal mask change.
    let r = unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(r > 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cleanup::leftovers;
    use crate::{node, RunName};

    /// A listener and a notifier of one event service of a run of its own.
    fn ends(
        run: &RunName,
    ) -> (
        Node<ipc::Service>,
        Listener<ipc::Service>,
        iceoryx2::port::notifier::Notifier<ipc::Service>,
    ) {
        let n = node(run, "waiter").unwrap();
        let name = ServiceName::new(&run.service("ev")).unwrap();
        let svc = n.service_builder(&name).event().create().unwrap();
        let l = svc.listener_builder().create().unwrap();
        let notifier = svc.notifier_builder().create().unwrap();
        (n, l, notifier)
    }

    fn run(tag: &str) -> RunName {
        RunName::new(&format!("wait-{tag}-{}", std::process::id())).unwrap()
    }

    #[test]
    fn without_an_event_it_returns_at_the_deadline_never_before() {
        let r = run("quiet");
        {
            let (_n, l, _notify) = ends(&r);
            // 21 short waits (0.05–4.05 ms): shorter than a jiffy, where a
            // jiffy-counted timeout is coarsest
            let mut over_us = Vec::new();
            for i in 0..21u64 {
                let deadline = monotonic_ns() + 50_000 + i * 200_000;
                let got = wait_until(&l, deadline, |_| panic!("no event was sent"), "t").unwrap();
                let now = monotonic_ns();
                assert!(!got);
                assert!(
                    now >= deadline,
                    "returned {} µs before its deadline",
                    (deadline - now) / 1_000
                );
                over_us.push((now - deadline) / 1_000);
            }
            // precise: the typical wait ends within 2.5 ms of its deadline
            // (tens of µs on this VM even under a load of 8; a loop of
            // iceoryx2's `timed_wait` to the same deadlines overshot by
            // 4 ms at the least, 8.6 ms typically, on its 250 Hz kernel).
            // The median, so that a busy machine's odd late wake-up passes.
            over_us.sort_unstable();
            assert!(
                over_us[10] < 2_500,
                "overshoot of the deadline: median {} µs, all {over_us:?}",
                over_us[10]
            );
        }
        assert_eq!(leftovers(&r), Vec::<String>::new());
    }

    #[test]
    fn an_event_ends_the_wait_long_before_the_deadline() {
        let r = run("event");
        {
            let (_n, l, notifier) = ends(&r);
            let notify = |id: usize| {
                notifier
                    .notify_with_custom_event_id(EventId::new(id))
                    .unwrap();
            };
            // pending before the call: taken at once
            notify(7);
            let mut ids = Vec::new();
            let far = monotonic_ns() + 30_000_000_000;
            assert!(wait_until(&l, far, |id| ids.push(id), "t").unwrap());
            assert_eq!(ids, [7]);
            // arriving during the wait, from another thread (with ports of
            // its own: a notifier is not shared between threads)
            std::thread::scope(|s| {
                s.spawn(|| {
                    let n = node(&r, "notifier").unwrap();
                    let name = ServiceName::new(&r.service("ev")).unwrap();
                    let svc = n.service_builder(&name).event().open().unwrap();
                    let other = svc.notifier_builder().create().unwrap();
                    std::thread::sleep(Duration::from_millis(20));
                    other.notify_with_custom_event_id(EventId::new(3)).unwrap();
                });
                let mut ids = Vec::new();
                let far = monotonic_ns() + 30_000_000_000;
                assert!(wait_until(&l, far, |id| ids.push(id), "t").unwrap());
                assert_eq!(ids, [3]);
                assert!(
                    monotonic_ns() < far - 20_000_000_000,
                    "the event did not end the wait"
                );
            });
            // and every event is taken once: nothing left for the next wait
            let soon = monotonic_ns() + 5_000_000;
            assert!(!wait_until(&l, soon, |id| panic!("event {id} again"), "t").unwrap());
        }
        assert_eq!(leftovers(&r), Vec::<String>::new());
    }
}
