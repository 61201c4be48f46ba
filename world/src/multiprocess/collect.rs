//! What a torque message of an agent is worth at step k: the judgement of
//! one message, apart from the ports it came through and the world it is
//! applied to.

use flock::model::Torque;
use flock_transport::msg::{gone, BridgeHops, TorqueMsg, GONE_STEP, HELLO_STEP};

/// A torque to apply: the torque, the law's demand before the clamp, and
/// whether the agent's safeguard changed it.
pub(super) type Answer = (Torque, [f64; 2], bool);

/// What one message is.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Verdict {
    /// A hello (the agent is there): nothing to apply.
    Hello,
    /// The relay of a controller on another host says it is gone
    /// ([`GONE_STEP`]): why, in words.
    Gone(&'static str),
    /// This step's torque, to apply.
    Fresh(Answer),
    /// Refused and logged (`torque_rejected`). `answers` says whether it
    /// still counts as this step's answer when none came before it (a bad
    /// one: the robot keeps its held torque and lockstep does not wait for
    /// another).
    Rejected { why: String, answers: bool },
    /// This step's answer, but not one to apply (not finite): refused and
    /// logged, and it replaces any answer before it.
    Bad { why: String },
}

/// Judges a torque message at step `k`. A torque for another step is
/// rejected: a late one for an earlier step is followed by the real one;
/// one for a future step is, in lockstep, this step's (bad) answer. A
/// non-finite torque answers the step but is not applied.
pub(super) fn judge(m: &TorqueMsg, k: u64, lockstep: bool) -> Verdict {
    if m.step == HELLO_STEP {
        Verdict::Hello
    } else if m.step == GONE_STEP {
        Verdict::Gone(gone::describe(m.bridged))
    } else if m.step != k {
        Verdict::Rejected {
            why: format!("torque for step {}, not {k}", m.step),
            answers: lockstep && m.step > k,
        }
    } else if !(m.tau[0].is_finite() && m.tau[1].is_finite()) {
        Verdict::Bad {
            why: format!("non-finite torque {:?}", m.tau),
        }
    } else {
        Verdict::Fresh((m.tau, m.u_demanded, m.safeguarded != 0))
    }
}

/// What the messages of one agent drained at once come to: the step's
/// answer (the first one that answers; `Some(None)` a bad answer), and the
/// rejections to log.
#[derive(Debug, Default, PartialEq)]
pub(super) struct Drained {
    pub answer: Option<Option<Answer>>,
    pub rejected: Vec<String>,
    /// The last message's pid (any message but a gone one says the
    /// process is there).
    pub pid: Option<u32>,
    /// The last message said the controller is gone (why).
    pub gone: Option<&'static str>,
    /// The last applied message's timestamps: world publish, agent
    /// receive, agent publish \[ns\].
    pub stamps: Option<[u64; 3]>,
    /// The bridges' hops of that message, when it came from another host.
    pub hops: Option<BridgeHops>,
}

impl Drained {
    /// Folds one message in, as the world does while draining the port.
    pub fn take(&mut self, m: &TorqueMsg, k: u64, lockstep: bool) {
        let verdict = judge(m, k, lockstep);
        if let Verdict::Gone(why) = verdict {
            self.gone = Some(why);
            return;
        }
        self.pid = Some(m.pid);
        self.gone = None;
        match verdict {
            Verdict::Hello | Verdict::Gone(_) => {}
            Verdict::Fresh(a) => {
                self.answer = Some(Some(a));
                self.stamps = Some([m.t_world_publish_ns, m.t_receive_ns, m.t_publish_ns]);
                self.hops = (m.bridged != 0).then_some(m.hops);
            }
            Verdict::Bad { why } => {
                self.rejected.push(why);
                self.answer = Some(None);
            }
            Verdict::Rejected { why, answers } => {
                self.rejected.push(why);
                if answers && self.answer.is_none() {
                    self.answer = Some(None);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(step: u64, tau: [f64; 2]) -> TorqueMsg {
        TorqueMsg {
            step,
            pid: 7,
            tau,
            ..Default::default()
        }
    }

    #[test]
    fn a_torque_for_this_step_is_applied() {
        let v = judge(&msg(5, [1.0, -2.0]), 5, false);
        assert_eq!(v, Verdict::Fresh(([1.0, -2.0], [0.0, 0.0], false)));
    }

    #[test]
    fn a_torque_for_a_wrong_step_is_rejected() {
        for (step, lockstep, answers) in [(4, true, false), (6, true, true), (6, false, false)] {
            match judge(&msg(step, [1.0, 1.0]), 5, lockstep) {
                Verdict::Rejected { why, answers: a } => {
                    assert_eq!(why, format!("torque for step {step}, not 5"));
                    assert_eq!(a, answers, "step {step}, lockstep {lockstep}");
                }
                v => panic!("step {step} at 5 was taken: {v:?}"),
            }
        }
    }

    #[test]
    fn a_non_finite_torque_answers_but_is_not_applied() {
        let mut d = Drained::default();
        d.take(&msg(5, [1.0, 0.0]), 5, false);
        d.take(&msg(5, [f64::NAN, 0.0]), 5, false);
        assert_eq!(d.answer, Some(None), "the bad answer replaces the good one");
        assert_eq!(d.rejected.len(), 1);
        assert!(d.rejected[0].starts_with("non-finite torque"));
    }

    #[test]
    fn a_gone_message_ends_the_controller_unless_it_says_hello_again() {
        let mut d = Drained::default();
        d.take(&msg(5, [1.0, 2.0]), 5, true);
        let mut g = msg(GONE_STEP, [0.0, 0.0]);
        g.pid = 99;
        g.bridged = gone::LINK;
        d.take(&g, 5, true);
        assert_eq!(
            d.answer,
            Some(Some(([1.0, 2.0], [0.0, 0.0], false))),
            "sent before it went"
        );
        assert_eq!(d.gone, Some(gone::describe(gone::LINK)));
        assert_eq!(d.pid, Some(7), "a gone message is no sign of life");
        // a restarted controller's hello after it
        d.take(&msg(HELLO_STEP, [0.0, 0.0]), 5, true);
        assert_eq!(d.gone, None);
        assert_ne!(gone::describe(gone::AGENT), gone::describe(gone::LINK));
    }

    #[test]
    fn a_late_torque_then_the_right_one_applies_the_right_one() {
        let mut d = Drained::default();
        d.take(&msg(HELLO_STEP, [0.0, 0.0]), 5, true);
        assert_eq!(d.answer, None, "a hello answers nothing");
        assert_eq!(d.pid, Some(7), "but says the process is there");
        d.take(&msg(4, [9.0, 9.0]), 5, true);
        d.take(&msg(5, [1.0, 2.0]), 5, true);
        assert_eq!(d.answer, Some(Some(([1.0, 2.0], [0.0, 0.0], false))));
        assert_eq!(d.rejected, ["torque for step 4, not 5"]);
    }
}
