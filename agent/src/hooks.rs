//! Test hooks (cargo feature `test-hooks`, which a release build does not
//! enable): `agent --misbehave` answers wrongly from some step on, or is
//! slow at one answer, or dies right after its hello, so that the tests can
//! see how the world copes with a bad agent.

use flock_transport::msg::{monotonic_ns, TorqueMsg};
use std::time::Duration;

/// A wrong answer, for testing how the world copes (`agent --misbehave`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Misbehave {
    /// Non-finite torques.
    Nan,
    /// Torques stamped with another step than the one asked.
    WrongStep,
    /// Right torques, 25 ms late (after any 10 ms period's deadline).
    Slow,
    /// The right torque, [`SLOW_ONCE`] late, at the `from` step only (an
    /// agent slow at its first answer: page faults, a loaded machine).
    SlowOnce,
    /// Says hello, then exits at once without answering anything (a
    /// process that dies between its hello and step 0); its ports are left
    /// as a killed process leaves them.
    ExitAfterHello,
}

/// How late a `slow-once` answer is.
pub const SLOW_ONCE: Duration = Duration::from_millis(300);

/// What to answer wrongly, and from which step on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Misbehaviour {
    pub kind: Misbehave,
    pub from_step: u64,
}

impl std::str::FromStr for Misbehave {
    type Err = String;
    /// `nan`, `wrong-step`, `slow`, `slow-once` or `exit-after-hello`
    /// (`agent --misbehave`).
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "nan" => Ok(Misbehave::Nan),
            "wrong-step" => Ok(Misbehave::WrongStep),
            "slow" => Ok(Misbehave::Slow),
            "slow-once" => Ok(Misbehave::SlowOnce),
            "exit-after-hello" => Ok(Misbehave::ExitAfterHello),
            _ => Err(format!(
                "`{s}`: nan, wrong-step, slow, slow-once or exit-after-hello"
            )),
        }
    }
}

/// Called right after the hello went out: `exit-after-hello` ends the
/// process here, dropping nothing (as a crash would: its ports stay until
/// someone cleans up what a dead process left).
pub fn after_hello(id: u32, m: Option<Misbehaviour>) {
    if m.is_some_and(|m| m.kind == Misbehave::ExitAfterHello) {
        eprintln!("agent {id}: exiting after its hello (--misbehave exit-after-hello)");
        std::process::exit(1);
    }
}

/// Turns the right answer `msg` to the request of `step` into the wrong
/// one `m` asks for, from its step on.
pub fn misbehave(msg: &mut TorqueMsg, step: u64, m: Option<Misbehaviour>) {
    let Some(m) = m.filter(|m| step >= m.from_step) else {
        return;
    };
    match m.kind {
        Misbehave::Nan => msg.tau = [f64::NAN, f64::NAN],
        Misbehave::WrongStep => msg.step = step + 1000,
        Misbehave::Slow => {
            std::thread::sleep(Duration::from_millis(25));
            msg.t_publish_ns = monotonic_ns();
        }
        Misbehave::SlowOnce if step == m.from_step => {
            std::thread::sleep(SLOW_ONCE);
            msg.t_publish_ns = monotonic_ns();
        }
        Misbehave::SlowOnce | Misbehave::ExitAfterHello => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::answer;
    use crate::tests::{body, header, scenario};

    #[test]
    fn misbehaviours_parse_by_name() {
        assert_eq!("nan".parse::<Misbehave>(), Ok(Misbehave::Nan));
        assert_eq!("wrong-step".parse::<Misbehave>(), Ok(Misbehave::WrongStep));
        assert_eq!("slow".parse::<Misbehave>(), Ok(Misbehave::Slow));
        assert_eq!("slow-once".parse::<Misbehave>(), Ok(Misbehave::SlowOnce));
        assert_eq!(
            "exit-after-hello".parse::<Misbehave>(),
            Ok(Misbehave::ExitAfterHello)
        );
        let e = "late".parse::<Misbehave>().unwrap_err();
        assert!(e.contains("`late`") && e.contains("wrong-step"), "{e}");
        assert!("NaN".parse::<Misbehave>().is_err());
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
                {
                    let mut a = answer(&law, &h, &nb, 3, 0);
                    misbehave(&mut a, h.step, Some(m));
                    a
                },
                answer(&law, &h, &nb, 3, 0),
            )
        };
        for kind in [
            Misbehave::Nan,
            Misbehave::WrongStep,
            Misbehave::Slow,
            Misbehave::SlowOnce,
            Misbehave::ExitAfterHello,
        ] {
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
        // slow once: the right torque, late at its step only
        let before = monotonic_ns();
        let (bad, good) = at(10, Misbehave::SlowOnce);
        let late = SLOW_ONCE.as_nanos() as u64;
        assert!(bad.t_publish_ns >= before + late, "{bad:?}");
        assert_eq!((bad.step, bad.tau), (good.step, good.tau));
        let before = monotonic_ns();
        let (bad, good) = at(11, Misbehave::SlowOnce);
        assert!(bad.t_publish_ns < before + late, "{bad:?}");
        assert_eq!((bad.step, bad.tau), (good.step, good.tau));
        // exit after hello: every answer is the right one (it never answers)
        let (bad, good) = at(10, Misbehave::ExitAfterHello);
        assert_eq!((bad.step, bad.tau), (good.step, good.tau));
    }
}
