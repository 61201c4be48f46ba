//! Communication and sensing between robots (issue 18; docs/model.md §11):
//! what robot i receives of a neighbour j (a linked robot, or the virtual
//! leader when i senses it) at step k, when messages are lost, late or
//! noisy.
//!
//! Per received message, in this order:
//! 1. **dropout**: lost with probability p (Bernoulli), or with the loss of
//!    the state of a two-state Gilbert–Elliott chain, one chain per directed
//!    pair (receiver i, sender j);
//! 2. **delay**: a message that arrives carries the sender's state at step
//!    k − d − J_k, J_k uniform in 0..=J (the state at step 0 before that);
//! 3. **noise**: Gaussian noise of standard deviation σ on the position (each
//!    coordinate), the heading, v and ω of what arrives;
//! 4. a lost message is replaced according to [`Missing`]: the last state
//!    received from j (`last`), that state moved on at its own v, ω for the
//!    steps since it arrived (`extrapolate`, [`extrapolate`]), or nothing
//!    (`drop`: j is absent from i's view this step). Nothing received from j
//!    yet: absent, whatever the setting.
//!
//! Every random draw is a function of (seed, step, receiver, sender,
//! stream) alone ([`draw`]), never of the order in which pairs are asked
//! nor of the number of threads; so the in-process engine and a
//! multi-process world (which sends the neighbourhoods the same engine
//! builds) give the same bits.

use crate::body::Body;
use crate::random::SplitMix64;
use serde::Serialize;
use std::collections::HashMap;

/// How a robot receives its neighbours (resolved from `[communication]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Communication {
    /// Seed of every draw (default: `[random].seed`, else 0).
    pub seed: u64,
    pub dropout: Dropout,
    pub delay: Delay,
    pub missing: Missing,
    pub noise: Noise,
}

/// Message loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Dropout {
    /// No message is lost.
    None,
    /// Each message is lost with probability p, independently.
    Bernoulli { p: f64 },
    /// Bursts: a two-state Markov chain per directed pair (good G, bad B),
    /// stepping once per step (P(G→B) = `p_good_to_bad`, P(B→G) =
    /// `p_bad_to_good`), that starts in G at step 0; a message is lost with
    /// probability `loss_good` in G and `loss_bad` in B.
    GilbertElliott {
        p_good_to_bad: f64,
        p_bad_to_good: f64,
        loss_good: f64,
        loss_bad: f64,
    },
}

impl Dropout {
    /// The long-run fraction of messages lost: p, or for Gilbert–Elliott
    /// π_G loss_good + π_B loss_bad with π_B = p_gb / (p_gb + p_bg) (the
    /// chain's stationary distribution; π_B = 0 when neither moves).
    pub fn mean_loss(&self) -> f64 {
        match *self {
            Dropout::None => 0.0,
            Dropout::Bernoulli { p } => p,
            Dropout::GilbertElliott {
                p_good_to_bad: a,
                p_bad_to_good: b,
                loss_good,
                loss_bad,
            } => {
                let pi_b = if a + b > 0.0 { a / (a + b) } else { 0.0 };
                (1.0 - pi_b) * loss_good + pi_b * loss_bad
            }
        }
    }

    fn active(&self) -> bool {
        match *self {
            Dropout::None => false,
            Dropout::Bernoulli { p } => p > 0.0,
            Dropout::GilbertElliott {
                loss_good,
                loss_bad,
                ..
            } => loss_good > 0.0 || loss_bad > 0.0,
        }
    }
}

/// Transport delay: `steps` d plus a uniform jitter of 0..=`jitter` J steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Delay {
    pub steps: u32,
    pub jitter: u32,
}

/// What a robot does in place of a lost message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Missing {
    /// **[default]** The last state received from that neighbour.
    #[default]
    Last,
    /// The last state received, moved on at its v, ω ([`extrapolate`]).
    Extrapolate,
    /// The neighbour is absent from the view this step.
    Drop,
}

/// Standard deviations of the sensing noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Noise {
    /// σ of each coordinate of the position \[m\].
    pub position: f64,
    /// σ of the heading \[rad\].
    pub heading: f64,
    /// σ of v \[m/s\].
    pub v: f64,
    /// σ of ω \[rad/s\].
    pub omega: f64,
}

impl Noise {
    fn active(&self) -> bool {
        self.position > 0.0 || self.heading > 0.0 || self.v > 0.0 || self.omega > 0.0
    }
}

impl Communication {
    /// Whether any setting changes what a robot receives (all at zero: the
    /// world builds the neighbourhoods exactly as without the section).
    pub fn active(&self) -> bool {
        self.dropout.active()
            || self.delay.steps > 0
            || self.delay.jitter > 0
            || self.noise.active()
    }

    /// How many past steps of states the channel keeps: d + J + 1.
    pub fn depth(&self) -> usize {
        self.delay.steps as usize + self.delay.jitter as usize + 1
    }
}

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sender {
    /// Robot j, by index.
    Robot(u32),
    Leader,
}

impl Sender {
    fn code(self) -> u64 {
        match self {
            Sender::Robot(j) => j as u64,
            Sender::Leader => u64::MAX,
        }
    }
}

/// The independent random streams of a pair's step.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub enum Stream {
    /// Whether the message is lost.
    Loss = 0,
    /// The Gilbert–Elliott chain's state.
    Chain = 1,
    /// The delay's jitter.
    Jitter = 2,
    /// The sensing noise.
    Noise = 3,
}

/// The generator of one draw: SplitMix64 seeded with a hash of (seed, step,
/// receiver, sender, stream), each folded in through a SplitMix64 output.
pub fn draw(seed: u64, step: u64, receiver: u32, sender: Sender, stream: Stream) -> SplitMix64 {
    let mut h = SplitMix64::new(seed).next_u64();
    for x in [step, receiver as u64, sender.code(), stream as u64] {
        h = SplitMix64::new(h ^ x).next_u64();
    }
    SplitMix64::new(h)
}

/// A standard normal draw (Box–Muller on two uniforms of `g`).
pub fn gauss(g: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - g.next_f64(); // (0, 1]
    let u2 = g.next_f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `b` moved on for τ seconds at constant v, ω, exactly (the kinematics
/// (4-6), (4-7) of the sensed point, d ahead of the axle): θ₁ = θ₀ + ωτ,
/// p₁ = p₀ + (v/ω)(sin θ₁ − sin θ₀, cos θ₀ − cos θ₁) + d (cos θ₁ − cos θ₀,
/// sin θ₁ − sin θ₀), and p₁ = p₀ + vτ (cos θ₀, sin θ₀) when ωτ = 0; v, ω
/// unchanged.
pub fn extrapolate(b: &Body, tau: f64, d: f64) -> Body {
    let (v, w) = (b.v, b.omega);
    let th1 = b.theta + w * tau;
    let (s0, c0) = b.theta.sin_cos();
    let p = if w * tau == 0.0 {
        [b.p[0] + v * tau * c0, b.p[1] + v * tau * s0]
    } else {
        let (s1, c1) = th1.sin_cos();
        [
            b.p[0] + v / w * (s1 - s0) + d * (c1 - c0),
            b.p[1] + v / w * (c0 - c1) + d * (s1 - s0),
        ]
    };
    Body {
        p,
        theta: th1,
        v,
        omega: w,
    }
}

/// The channel's memory: the past states of every sender, the last state
/// each receiver got from each sender, the Gilbert–Elliott chains.
#[derive(Debug, Clone)]
pub struct Channel {
    cfg: Communication,
    /// Step h \[s\], for `extrapolate`.
    h: f64,
    /// d of the sensed point, for `extrapolate`.
    d: f64,
    /// `robots[s % depth]`: every robot's body at step s.
    robots: Vec<Vec<Body>>,
    leader: Vec<Option<Body>>,
    /// (receiver, sender) → the last body received and the step it arrived.
    last: HashMap<(u32, Sender), (Body, u64)>,
    /// (receiver, sender) → the step at which the chain's state was last
    /// drawn, and whether it was bad.
    chains: HashMap<(u32, Sender), (u64, bool)>,
}

impl Channel {
    /// A channel for a run with step `h` and sensed-point offset `d`.
    pub fn new(cfg: Communication, h: f64, d: f64) -> Self {
        let depth = cfg.depth();
        Channel {
            cfg,
            h,
            d,
            robots: vec![Vec::new(); depth],
            leader: vec![None; depth],
            last: HashMap::new(),
            chains: HashMap::new(),
        }
    }

    pub fn settings(&self) -> &Communication {
        &self.cfg
    }

    /// Records what every sender sends at step k (call once per step,
    /// every step, before [`Channel::receive`] at that step).
    pub fn record(&mut self, k: u64, robots: impl Iterator<Item = Body>, leader: Option<Body>) {
        let slot = (k % self.robots.len() as u64) as usize;
        let v = &mut self.robots[slot];
        v.clear();
        v.extend(robots);
        self.leader[slot] = leader;
    }

    /// What `receiver` has of `sender` at step k: `None` when the sender
    /// is absent from its view.
    pub fn receive(&mut self, k: u64, receiver: u32, sender: Sender) -> Option<Body> {
        let key = (receiver, sender);
        if self.lost(k, receiver, sender) {
            let &(b, at) = self.last.get(&key)?;
            return match self.cfg.missing {
                Missing::Drop => None,
                Missing::Last => Some(b),
                Missing::Extrapolate => Some(extrapolate(&b, (k - at) as f64 * self.h, self.d)),
            };
        }
        let c = &self.cfg;
        let jitter = match c.delay.jitter {
            0 => 0,
            j => {
                let mut g = draw(c.seed, k, receiver, sender, Stream::Jitter);
                g.next_u64() % (j as u64 + 1)
            }
        };
        let sent = k.saturating_sub(c.delay.steps as u64 + jitter);
        let slot = (sent % self.robots.len() as u64) as usize;
        let mut b = match sender {
            Sender::Robot(j) => *self.robots[slot].get(j as usize)?,
            Sender::Leader => self.leader[slot]?,
        };
        if c.noise.active() {
            add_noise(
                &mut b,
                &c.noise,
                draw(c.seed, k, receiver, sender, Stream::Noise),
            );
        }
        if c.missing != Missing::Drop && c.dropout.active() {
            self.last.insert(key, (b, k));
        }
        Some(b)
    }

    /// Whether the message to `receiver` from `sender` at step k is lost.
    fn lost(&mut self, k: u64, receiver: u32, sender: Sender) -> bool {
        let seed = self.cfg.seed;
        let loss = match self.cfg.dropout {
            Dropout::None => return false,
            Dropout::Bernoulli { p } => p,
            Dropout::GilbertElliott {
                p_good_to_bad: a,
                p_bad_to_good: b,
                loss_good,
                loss_bad,
            } => {
                let key = (receiver, sender);
                let (at, bad) = self.chains.get(&key).copied().unwrap_or((0, false));
                let bad = if at == k {
                    bad
                } else {
                    let p_bad = chain_bad_after(a, b, bad, k - at);
                    let now = draw(seed, k, receiver, sender, Stream::Chain).next_f64() < p_bad;
                    self.chains.insert(key, (k, now));
                    now
                };
                if bad {
                    loss_bad
                } else {
                    loss_good
                }
            }
        };
        loss > 0.0 && draw(seed, k, receiver, sender, Stream::Loss).next_f64() < loss
    }
}

/// P(bad after n steps | bad or good now) of the two-state chain with
/// P(G→B) = a, P(B→G) = b: π_B + (1{bad} − π_B) λⁿ, λ = 1 − a − b (the
/// n-step transition, so that a chain asked only at some steps still moves
/// as one stepped at every step).
pub fn chain_bad_after(a: f64, b: f64, bad: bool, n: u64) -> f64 {
    if a + b == 0.0 {
        return if bad { 1.0 } else { 0.0 };
    }
    let pi_b = a / (a + b);
    let lambda = 1.0 - a - b;
    let start = if bad { 1.0 } else { 0.0 };
    pi_b + (start - pi_b) * lambda.powi(n.min(i32::MAX as u64) as i32)
}

fn add_noise(b: &mut Body, n: &Noise, mut g: SplitMix64) {
    // five draws, always in this order, whichever σ are zero
    let z: [f64; 5] = std::array::from_fn(|_| gauss(&mut g));
    // a zero σ leaves the value's bits alone (x + 0 would turn −0 into +0)
    let add = |x: &mut f64, s: f64, z: f64| {
        if s > 0.0 {
            *x += s * z
        }
    };
    add(&mut b.p[0], n.position, z[0]);
    add(&mut b.p[1], n.position, z[1]);
    add(&mut b.theta, n.heading, z[2]);
    add(&mut b.v, n.v, z[3]);
    add(&mut b.omega, n.omega, z[4]);
}

#[cfg(test)]
mod tests;
