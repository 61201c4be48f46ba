//! Messages between the world, the agents and the leader.
//!
//! Fixed-layout `#[repr(C)]` plain data, sent zero-copy through iceoryx2 (no
//! serialisation on the hot path). Every message carries the step number,
//! the sender's id and CLOCK_MONOTONIC timestamps.
//!
//! Layout guard: each type has an iceoryx2 type name ending in the message
//! version, and iceoryx2 compares type name, size and alignment when a
//! process opens a service: a process built from another layout is refused
//! (`IncompatibleTypes`) instead of misreading the bytes. Bump
//! [`MESSAGE_VERSION`] and the `::vN` suffixes together when a layout
//! changes: a test pins every field's offset, so that a change that keeps
//! size and alignment (fields swapped) cannot go unnoticed either.

use flock::body::Body;
use flock::control::{Gains, Law, LookaheadLinks, Safeguard};
use flock::params::RobotParams;
use flock::potential::{Apf, Apf1Argument};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the message layouts below.
pub const MESSAGE_VERSION: u32 = 4;

/// Sender id of the world.
pub const WORLD_ID: u32 = 0;
/// Sender id (and wake-up event id) of the leader; robots are 1 … N.
pub const LEADER_ID: u32 = 0;

/// Step number of the first message a (re)started agent or leader sends: it
/// says "I am here, with this pid" before the world asks anything.
pub const HELLO_STEP: u64 = u64::MAX;

/// Step number of a message that a relay (the Zenoh bridge) sends for a
/// robot whose controller on another host is gone: its process died, its
/// host's bridge died, or the link between the hosts was lost. The pid of
/// such a controller means nothing on the world's host, so the world learns
/// of its end from this message instead of `kill(pid, 0)`.
pub const GONE_STEP: u64 = u64::MAX - 1;

/// What the world asks of a process with a message.
pub mod command {
    /// Compute and answer for this step.
    pub const STEP: u32 = 0;
    /// The run is over: exit.
    pub const STOP: u32 = 1;
}

/// The monotonic clock lived here before `clock`: callers keep their path.
pub use crate::clock::{monotonic_ns, sleep_until_ns};

/// A sensed body on the wire: [`flock::body::Body`]'s fields, bit for bit,
/// as plain `#[repr(C)]` data that iceoryx2 sends zero-copy (the math crate
/// knows nothing of iceoryx2; this type converts from and to it).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::Body::v1")]
#[repr(C)]
pub struct WireBody {
    pub p: [f64; 2],
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
}

impl From<Body> for WireBody {
    fn from(b: Body) -> Self {
        Self {
            p: b.p,
            theta: b.theta,
            v: b.v,
            omega: b.omega,
        }
    }
}

impl From<WireBody> for Body {
    fn from(w: WireBody) -> Self {
        Self {
            p: w.p,
            theta: w.theta,
            v: w.v,
            omega: w.omega,
        }
    }
}

/// The control law's parameters as plain data, so that an agent needs
/// nothing but its id and the run name (and is restartable at any moment).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::WireLaw::v4")]
#[repr(C)]
pub struct WireLaw {
    /// 1: APF-1 on the distance, 2: APF-1 on the σ-norm, 3: APF-2.
    pub apf_kind: u32,
    pub heading_wrap: u32,
    pub navigation_degree_factor: u32,
    /// The look-ahead's links: 0 all, 1 lone.
    pub lookahead_links: u32,
    /// APF-1: r, R, c, ε. APF-2: R_σ, ε, 0, 0.
    pub apf: [f64; 4],
    /// γ_φ, γ_v, γ_ω, γ_θ, γ_rt, γ_rn.
    pub gains: [f64; 6],
    pub epsilon: f64,
    /// m, I, I_w, L, R, d.
    pub params: [f64; 6],
    /// The safeguard's clamp of u and its bound of Σ a_ij (∞ = off).
    pub max_acceleration: f64,
    pub max_degree: f64,
    /// The safeguard's speed limits v_max, ω_max (∞ = off) and its h.
    pub max_velocity: [f64; 2],
    pub h: f64,
    /// The safeguard's look-ahead margin \[m\] (0 = off).
    pub lookahead_margin: f64,
}

impl From<&Law> for WireLaw {
    fn from(l: &Law) -> Self {
        let (apf_kind, apf) = match l.apf {
            Apf::Apf1 {
                r,
                big_r,
                c,
                argument,
                epsilon,
            } => (
                match argument {
                    Apf1Argument::Euclidean => 1,
                    Apf1Argument::Sigma => 2,
                },
                [r, big_r, c, epsilon],
            ),
            Apf::Apf2 { r_sigma, epsilon } => (3, [r_sigma, epsilon, 0.0, 0.0]),
        };
        let g = l.gains;
        let p = l.params;
        WireLaw {
            apf_kind,
            heading_wrap: l.heading_wrap as u32,
            navigation_degree_factor: l.navigation_degree_factor as u32,
            lookahead_links: match l.safeguard.lookahead_links {
                LookaheadLinks::All => 0,
                LookaheadLinks::Lone => 1,
            },
            apf,
            gains: [
                g.gamma_phi,
                g.gamma_v,
                g.gamma_omega,
                g.gamma_theta,
                g.gamma_rt,
                g.gamma_rn,
            ],
            epsilon: l.epsilon,
            params: [
                p.m,
                p.inertia,
                p.wheel_inertia,
                p.half_axle,
                p.wheel_radius,
                p.d,
            ],
            max_acceleration: l.safeguard.max_acceleration,
            max_degree: l.safeguard.max_degree,
            max_velocity: l.safeguard.max_velocity,
            h: l.safeguard.h,
            lookahead_margin: l.safeguard.lookahead_margin,
        }
    }
}

impl WireLaw {
    /// The law back; `None` for an unknown APF kind.
    pub fn to_law(&self) -> Option<Law> {
        let a = self.apf;
        let apf = match self.apf_kind {
            1 | 2 => Apf::Apf1 {
                r: a[0],
                big_r: a[1],
                c: a[2],
                argument: if self.apf_kind == 1 {
                    Apf1Argument::Euclidean
                } else {
                    Apf1Argument::Sigma
                },
                epsilon: a[3],
            },
            3 => Apf::Apf2 {
                r_sigma: a[0],
                epsilon: a[1],
            },
            _ => return None,
        };
        let g = self.gains;
        let p = self.params;
        Some(Law {
            apf,
            gains: Gains {
                gamma_phi: g[0],
                gamma_v: g[1],
                gamma_omega: g[2],
                gamma_theta: g[3],
                gamma_rt: g[4],
                gamma_rn: g[5],
            },
            epsilon: self.epsilon,
            heading_wrap: self.heading_wrap != 0,
            navigation_degree_factor: self.navigation_degree_factor != 0,
            params: RobotParams {
                m: p[0],
                inertia: p[1],
                wheel_inertia: p[2],
                half_axle: p[3],
                wheel_radius: p[4],
                d: p[5],
                r_b: None,
            },
            safeguard: Safeguard {
                max_acceleration: self.max_acceleration,
                // the world applies it, through the neighbourhood's count
                repulsive_beta: false,
                max_degree: self.max_degree,
                max_velocity: self.max_velocity,
                h: self.h,
                lookahead_margin: self.lookahead_margin,
                lookahead_links: match self.lookahead_links {
                    0 => LookaheadLinks::All,
                    1 => LookaheadLinks::Lone,
                    _ => return None,
                },
            },
        })
    }
}

/// Header of a neighbourhood message (world → agent i); the payload is the
/// slice of `count` neighbour [`Body`]s, in the world's order.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::NeighbourhoodHeader::v4")]
#[repr(C)]
pub struct NeighbourhoodHeader {
    pub step: u64,
    /// [`WORLD_ID`].
    pub sender: u32,
    /// The robot this neighbourhood is for.
    pub robot: u32,
    /// [`command`].
    pub command: u32,
    /// Number of neighbours in the payload.
    pub count: u32,
    /// Monotonic time at which the world published it \[ns\].
    pub t_publish_ns: u64,
    /// Simulated time t_k \[s\].
    pub t: f64,
    /// The robot's own state.
    pub own: WireBody,
    /// Leader broadcast p_0 (valid when `has_leader_broadcast` ≠ 0).
    pub leader_broadcast: [f64; 2],
    pub has_leader_broadcast: u32,
    /// How many neighbours, at the end of the payload, act by their
    /// repulsion only ([`flock::control::View::repulsive`]).
    pub repulsive: u32,
    /// How many neighbours, at the start of the payload, are linked robots.
    pub links: u32,
    /// How long the agent keeps looking for its next neighbourhood after
    /// answering, before it sleeps until woken \[µs\] (0: it sleeps at
    /// once). Looking is cheap (shared memory, the CPU yielded between
    /// looks) and spares the wake-up; the world chooses it (lockstep).
    pub spin_us: u32,
    pub law: WireLaw,
}

/// Torque message (agent i → world) for one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::TorqueMsg::v4")]
#[repr(C)]
pub struct TorqueMsg {
    /// The step whose neighbourhood this torque answers.
    pub step: u64,
    /// Robot id.
    pub sender: u32,
    /// The agent's process id (lets the world tell a slow agent from a dead one).
    pub pid: u32,
    /// [τ_R, τ_L].
    pub tau: [f64; 2],
    /// When the world published the neighbourhood (copied back) \[ns\].
    pub t_world_publish_ns: u64,
    /// When the agent received it \[ns\].
    pub t_receive_ns: u64,
    /// When the agent published this torque \[ns\].
    pub t_publish_ns: u64,
    /// u_i as the law demanded it, before the safeguard's clamp.
    pub u_demanded: [f64; 2],
    /// 1 when the safeguard changed this torque, else 0.
    pub safeguarded: u32,
    /// 1 when the torque came through the bridges from another host; then
    /// `pid` is the world-side bridge's, `hops` holds the hops' durations,
    /// and `t_receive_ns`/`t_publish_ns` are on the world's clock (each of
    /// the two directions is given half the bridges' round trip).
    pub bridged: u32,
    /// The bridges' hops \[ns\]: [`BridgeHops`].
    pub hops: BridgeHops,
}

/// How long each hop of a bridged exchange took \[ns\], every one measured
/// on a single host's clock (the hosts' clocks are not compared), all zero
/// for an agent on the world's host.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::BridgeHops::v4")]
#[repr(C)]
pub struct BridgeHops {
    /// World published → the world-side bridge took the neighbourhood.
    pub world_to_bridge: u64,
    /// Between the two bridges, both ways: the world-side bridge's time
    /// from sending the neighbourhood to receiving the torque, less the
    /// time the remote bridge held them.
    pub bridges_round_trip: u64,
    /// The neighbourhood came out of Zenoh at the remote bridge → the
    /// agent received it (the bridge's hand-over from Zenoh's thread to its
    /// own included).
    pub bridge_to_agent: u64,
    /// Agent published → the remote bridge took the torque.
    pub agent_to_bridge: u64,
    /// When the torque came out of Zenoh at the world-side bridge: the hop
    /// to the world (that bridge's hand-over included) is `world receive −
    /// t_bridge_receive_ns` (the world's clock).
    pub t_bridge_receive_ns: u64,
}

/// Request to the leader process (world → leader).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::LeaderRequest::v4")]
#[repr(C)]
pub struct LeaderRequest {
    pub step: u64,
    pub sender: u32,
    pub command: u32,
    /// Simulated time t_k of the step \[s\].
    pub t: f64,
    pub t_publish_ns: u64,
}

/// The leader's state for a step (leader → world).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::LeaderMsg::v4")]
#[repr(C)]
pub struct LeaderMsg {
    pub step: u64,
    /// [`LEADER_ID`].
    pub sender: u32,
    /// The leader's process id.
    pub pid: u32,
    pub state: WireBody,
    pub t_publish_ns: u64,
}

/// A process that was refused tells the world so (agent → world), so that
/// the refusal is counted and logged where the run is.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("flock::RefusalMsg::v4")]
#[repr(C)]
pub struct RefusalMsg {
    /// The robot id it claimed.
    pub id: u32,
    pub pid: u32,
    /// [`refusal`].
    pub reason: u32,
    pub _pad: u32,
    pub t_publish_ns: u64,
}

/// Why a controller on another host is gone (the `bridged` field of a
/// [`GONE_STEP`] message).
pub mod gone {
    /// Its process ended (the remote bridge saw its pid gone).
    pub const AGENT: u32 = 1;
    /// Its host's bridge, or the link to that host, is gone.
    pub const LINK: u32 = 2;

    /// The reason in words, for the run's events.
    pub fn describe(reason: u32) -> &'static str {
        match reason {
            AGENT => "controller gone on its host (seen by the bridge there)",
            LINK => "controller unreachable: its host's bridge or the link to it is gone",
            _ => "controller gone (its bridge says so)",
        }
    }
}

/// Why a process was refused.
pub mod refusal {
    /// The run has no robot with that id.
    pub const UNKNOWN_ID: u32 = 1;
    /// A live agent already controls that robot.
    pub const ID_TAKEN: u32 = 2;
}

#[cfg(test)]
mod tests {
    use super::*;
    use flock::potential::Apf2Bound;

    /// `Type(size/align): field@offset …` of a message type.
    macro_rules! layout {
        ($t:ty; $($f:ident),+) => {
            format!(
                "{}({}/{}):{}",
                stringify!($t),
                std::mem::size_of::<$t>(),
                std::mem::align_of::<$t>(),
                [$(format!(" {}@{}", stringify!($f), std::mem::offset_of!($t, $f))),+].concat()
            )
        };
    }

    /// The layouts of the current message version, pinned. iceoryx2 refuses a peer
    /// whose type name, size or alignment differ, but not one whose fields
    /// moved within the same size: if this test fails, the layout changed,
    /// so bump [`MESSAGE_VERSION`] and every `::vN` type name, then pin the
    /// new layout here.
    #[test]
    fn the_message_layouts_are_those_of_version_4() {
        assert_eq!(MESSAGE_VERSION, 4);
        let now = [
            layout!(WireBody; p, theta, v, omega),
            layout!(WireLaw; apf_kind, heading_wrap, navigation_degree_factor, lookahead_links, apf, gains, epsilon, params,
                max_acceleration, max_degree, max_velocity, h, lookahead_margin),
            layout!(NeighbourhoodHeader; step, sender, robot, command, count, t_publish_ns, t, own,
                leader_broadcast, has_leader_broadcast, repulsive, links, spin_us, law),
            layout!(TorqueMsg; step, sender, pid, tau, t_world_publish_ns, t_receive_ns, t_publish_ns,
                u_demanded, safeguarded, bridged, hops),
            layout!(BridgeHops; world_to_bridge, bridges_round_trip, bridge_to_agent, agent_to_bridge,
                t_bridge_receive_ns),
            layout!(LeaderRequest; step, sender, command, t, t_publish_ns),
            layout!(LeaderMsg; step, sender, pid, state, t_publish_ns),
            layout!(RefusalMsg; id, pid, reason, _pad, t_publish_ns),
        ];
        let pinned = [
            "WireBody(40/8): p@0 theta@16 v@24 omega@32",
            "WireLaw(200/8): apf_kind@0 heading_wrap@4 navigation_degree_factor@8 lookahead_links@12 apf@16 gains@48 epsilon@96 params@104 max_acceleration@152 max_degree@160 max_velocity@168 h@184 lookahead_margin@192",
            "NeighbourhoodHeader(312/8): step@0 sender@8 robot@12 command@16 count@20 t_publish_ns@24 t@32 own@40 leader_broadcast@80 has_leader_broadcast@96 repulsive@100 links@104 spin_us@108 law@112",
            "TorqueMsg(120/8): step@0 sender@8 pid@12 tau@16 t_world_publish_ns@32 t_receive_ns@40 t_publish_ns@48 u_demanded@56 safeguarded@72 bridged@76 hops@80",
            "BridgeHops(40/8): world_to_bridge@0 bridges_round_trip@8 bridge_to_agent@16 agent_to_bridge@24 t_bridge_receive_ns@32",
            "LeaderRequest(32/8): step@0 sender@8 command@12 t@16 t_publish_ns@24",
            "LeaderMsg(64/8): step@0 sender@8 pid@12 state@16 t_publish_ns@56",
            "RefusalMsg(24/8): id@0 pid@4 reason@8 _pad@12 t_publish_ns@16",
        ];
        for (n, p) in now.iter().zip(pinned) {
            assert_eq!(
                n, p,
                "message layout changed: bump MESSAGE_VERSION and the ::vN type names"
            );
        }
    }

    #[test]
    fn law_round_trips_exactly() {
        let laws = [
            Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean),
            Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Sigma),
            Apf::apf2(3.0, 0.2, Apf2Bound::Sigma),
        ];
        for apf in laws {
            let law = Law {
                apf,
                gains: Gains {
                    gamma_phi: 1.0,
                    gamma_v: 5.0,
                    gamma_omega: 5.0,
                    gamma_theta: 15.0,
                    gamma_rt: 15.0,
                    gamma_rn: 10.0,
                },
                epsilon: 0.2,
                heading_wrap: true,
                navigation_degree_factor: true,
                params: RobotParams::default(),
                safeguard: Safeguard {
                    max_acceleration: 1000.0,
                    repulsive_beta: false,
                    max_degree: f64::INFINITY,
                    max_velocity: [10.0, f64::INFINITY],
                    h: 0.01,
                    lookahead_margin: 0.001,
                    lookahead_links: LookaheadLinks::Lone,
                },
            };
            assert_eq!(WireLaw::from(&law).to_law().unwrap(), law);
        }
        assert!(WireLaw::default().to_law().is_none());
    }

    /// A body crosses the wire to the bit: signed zeros, subnormals,
    /// infinities and NaN payloads included (the agents must see what the
    /// in-process engine sees).
    #[test]
    fn bodies_cross_the_wire_bit_for_bit() {
        let odd = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE / 3.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::from_bits(0x7ff8_0000_dead_beef),
            0.1 + 0.2,
            -1e300,
        ];
        let bits = |b: &Body| [b.p[0], b.p[1], b.theta, b.v, b.omega].map(f64::to_bits);
        for (i, &x) in odd.iter().enumerate() {
            let b = Body {
                p: [x, odd[(i + 1) % odd.len()]],
                theta: odd[(i + 2) % odd.len()],
                v: odd[(i + 3) % odd.len()],
                omega: odd[(i + 4) % odd.len()],
            };
            let w = WireBody::from(b);
            assert_eq!(
                [w.p[0], w.p[1], w.theta, w.v, w.omega].map(f64::to_bits),
                bits(&b)
            );
            assert_eq!(bits(&Body::from(w)), bits(&b));
        }
    }
}
