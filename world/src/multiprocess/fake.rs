//! A fake in-memory transport for the unit tests of the world's
//! multi-process side: each fake agent answers the neighbourhood it is
//! sent at once, the way its test sets it (a torque, silence, a late
//! answer first, a non-finite torque), and its pid is alive until the test
//! kills it.

use super::Ports;
use flock::body::Body;
use flock::leader::LeaderProfile;
use flock::model::Torque;
use flock_transport::msg::{
    command, LeaderMsg, LeaderRequest, NeighbourhoodHeader, RefusalMsg, TorqueMsg, GONE_STEP,
    HELLO_STEP, LEADER_ID,
};
use flock_transport::IpcError;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::Duration;

/// The pid of the fake leader process.
const LEADER_PID: u32 = 39_999;

/// How a fake agent answers a neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Reply {
    /// This step's torque, [`Fake::tau`].
    Answer,
    /// Nothing at all (a stopped process).
    Silent,
    /// A torque for the step before, then this step's.
    LateThenAnswer,
    /// A NaN torque for this step.
    NonFinite,
    /// This torque, for this step.
    Torque(Torque),
}

struct State {
    ids: Vec<u32>,
    replies: Vec<Reply>,
    inbox: Vec<VecDeque<TorqueMsg>>,
    ready: VecDeque<usize>,
    dead: Vec<bool>,
    /// The fake leader process: its profile and `d`, and whether it is
    /// silent; the states it sent, not taken yet.
    leader: Option<(LeaderProfile, f64, bool)>,
    leader_inbox: VecDeque<LeaderMsg>,
    /// The pids put in the batch class, in order.
    batch: Vec<u32>,
}

/// The fake transport; clones share it (the test keeps one).
#[derive(Clone)]
pub(super) struct Fake(Rc<RefCell<State>>);

impl Fake {
    /// Agents of these robot ids, all there and answering.
    pub fn new(ids: &[u32]) -> Self {
        let n = ids.len();
        Fake(Rc::new(RefCell::new(State {
            ids: ids.to_vec(),
            replies: vec![Reply::Answer; n],
            inbox: vec![VecDeque::new(); n],
            ready: VecDeque::new(),
            dead: vec![false; n],
            leader: None,
            leader_inbox: VecDeque::new(),
            batch: Vec::new(),
        })))
    }

    /// With a leader process that answers each request with `profile` at
    /// the step's time, as the real (stateless) one does.
    pub fn with_leader(self, profile: LeaderProfile, d: f64) -> Self {
        self.0.borrow_mut().leader = Some((profile, d, false));
        self
    }

    /// From now on the leader process answers nothing (stopped).
    pub fn silence_leader(&self) {
        if let Some(l) = self.0.borrow_mut().leader.as_mut() {
            l.2 = true;
        }
    }

    /// The pid of agent `a`'s process.
    pub fn pid(a: usize) -> u32 {
        40_000 + a as u32
    }

    /// The torque agent `a` answers step `k` with.
    pub fn tau(a: usize, k: u64) -> Torque {
        [0.01 * (a + 1) as f64, -0.001 * k as f64]
    }

    /// From now on agent `a` answers so; a silent agent that answers again
    /// (a continued process) says hello first.
    pub fn set(&self, a: usize, r: Reply) {
        let mut s = self.0.borrow_mut();
        if s.replies[a] == Reply::Silent && r != Reply::Silent {
            let hello = msg(a, HELLO_STEP, [0.0, 0.0]);
            s.inbox[a].push_back(hello);
            let id = s.ids[a] as usize;
            s.ready.push_back(id);
        }
        s.replies[a] = r;
    }

    /// The pids the world put in the batch scheduling class, in order.
    pub fn batch_scheduled(&self) -> Vec<u32> {
        self.0.borrow().batch.clone()
    }

    /// Agent `a` is on another host, and the bridge here says its
    /// controller is gone (`reason`): silent from now on, while the pid it
    /// reported (the bridge's) stays alive.
    pub fn bridge_says_gone(&self, a: usize, reason: u32) {
        let mut s = self.0.borrow_mut();
        s.replies[a] = Reply::Silent;
        let mut m = msg(a, GONE_STEP, [0.0, 0.0]);
        m.bridged = reason;
        s.inbox[a].push_back(m);
        let id = s.ids[a] as usize;
        s.ready.push_back(id);
    }

    /// Agent `a`'s process dies: silent, and its pid no longer alive.
    pub fn kill(&self, a: usize) {
        let mut s = self.0.borrow_mut();
        s.dead[a] = true;
        s.replies[a] = Reply::Silent;
    }
}

fn msg(a: usize, step: u64, tau: Torque) -> TorqueMsg {
    TorqueMsg {
        step,
        pid: Fake::pid(a),
        tau,
        ..Default::default()
    }
}

impl Ports for Fake {
    fn send_neighbourhood(
        &self,
        a: usize,
        header: NeighbourhoodHeader,
        _bodies: &[Body],
    ) -> Result<(), IpcError> {
        let mut s = self.0.borrow_mut();
        if header.command != command::STEP {
            return Ok(());
        }
        let k = header.step;
        let answers = match s.replies[a] {
            Reply::Silent => vec![],
            Reply::Answer => vec![msg(a, k, Fake::tau(a, k))],
            Reply::LateThenAnswer => vec![
                msg(a, k.saturating_sub(1), Fake::tau(a, k.saturating_sub(1))),
                msg(a, k, Fake::tau(a, k)),
            ],
            Reply::NonFinite => vec![msg(a, k, [f64::NAN, 0.0])],
            Reply::Torque(tau) => vec![msg(a, k, tau)],
        };
        if !answers.is_empty() {
            s.inbox[a].extend(answers);
            let id = s.ids[a] as usize;
            s.ready.push_back(id);
        }
        Ok(())
    }
    fn drain_torques(&self, a: usize, f: &mut dyn FnMut(TorqueMsg)) -> Result<(), IpcError> {
        let got: Vec<TorqueMsg> = self.0.borrow_mut().inbox[a].drain(..).collect();
        got.into_iter().for_each(f);
        Ok(())
    }
    fn send_leader_request(&self, req: LeaderRequest) -> Result<(), IpcError> {
        let mut s = self.0.borrow_mut();
        let answer = match &s.leader {
            Some((profile, d, false)) if req.command == command::STEP => LeaderMsg {
                step: req.step,
                pid: LEADER_PID,
                state: profile.state_at(req.t, *d).into(),
                ..Default::default()
            },
            _ => return Ok(()),
        };
        s.leader_inbox.push_back(answer);
        s.ready.push_back(LEADER_ID as usize);
        Ok(())
    }
    fn drain_leader(&self, f: &mut dyn FnMut(LeaderMsg)) -> Result<(), IpcError> {
        let got: Vec<LeaderMsg> = self.0.borrow_mut().leader_inbox.drain(..).collect();
        got.into_iter().for_each(f);
        Ok(())
    }
    fn drain_refusals(&self, _f: &mut dyn FnMut(RefusalMsg)) -> Result<(), IpcError> {
        Ok(())
    }
    fn wait_ready(&self, timeout: Duration, f: &mut dyn FnMut(usize)) -> Result<(), IpcError> {
        let got: Vec<usize> = self.0.borrow_mut().ready.drain(..).collect();
        if got.is_empty() {
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
        }
        got.into_iter().for_each(f);
        Ok(())
    }
    fn wait_ready_until(&self, deadline_ns: u64, f: &mut dyn FnMut(usize)) -> Result<(), IpcError> {
        let now = flock_transport::msg::monotonic_ns();
        self.wait_ready(Duration::from_nanos(deadline_ns.saturating_sub(now)), f)
    }
    fn missing_agents(&self) -> Vec<u32> {
        Vec::new()
    }
    fn agent_present(&self, a: usize) -> bool {
        !self.0.borrow().dead[a]
    }
    fn leader_present(&self) -> bool {
        true
    }
    fn has_leader(&self) -> bool {
        self.0.borrow().leader.is_some()
    }
    fn pid_alive(&self, pid: u32) -> bool {
        let s = self.0.borrow();
        pid == LEADER_PID || (0..s.ids.len()).any(|a| Fake::pid(a) == pid && !s.dead[a])
    }
    fn schedule_batch(&self, pid: u32) {
        self.0.borrow_mut().batch.push(pid);
    }
    fn dead_nodes(&self) -> Vec<String> {
        Vec::new()
    }
}
