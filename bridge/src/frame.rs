//! What crosses between the bridges: the very bytes of the iceoryx2
//! messages (`#[repr(C)]` plain data without padding), behind a small
//! frame header. Nothing is converted, so an agent on another host sees
//! the neighbourhood the world sent to the bit, and the world gets the
//! agent's torque to the bit (lockstep over the bridge equals the
//! in-process run).
//!
//! Both hosts must have the same byte order: the magic number is written
//! in the sender's, and a frame whose magic does not read back is refused
//! (the remote bridge checks it once, on the run's description).

use flock::body::Body;
use flock_transport::msg::{LeaderMsg, LeaderRequest, NeighbourhoodHeader, TorqueMsg, WireBody};
use thiserror::Error;

/// "FLB1": the frame format, version 1.
pub const MAGIC: u32 = 0x464c_4231;

/// A frame that cannot be read.
#[derive(Debug, Error, PartialEq)]
pub enum FrameError {
    #[error("a frame of {got} bytes, shorter than its {need}")]
    Short { got: usize, need: usize },
    #[error("a frame that is not the bridge's (magic {0:#x}): another version, or a host of another byte order")]
    Magic(u32),
    #[error("a frame of unknown kind {0}")]
    Kind(u32),
}

/// Plain data without padding: any bit pattern of its size is a value, and
/// its bytes are all initialised.
///
/// # Safety
/// Only for `#[repr(C)]` types of integer and float fields (arrays and
/// structs of them) whose size is the sum of their fields' sizes; the
/// tests check the sizes of the types below.
unsafe trait Plain: Copy + Default {}
// SAFETY: repr(C), f64 and u32/u64 fields only, no padding (tests below
// and the pinned layouts in flock_transport::msg).
unsafe impl Plain for NeighbourhoodHeader {}
// SAFETY: as above.
unsafe impl Plain for WireBody {}
// SAFETY: as above.
unsafe impl Plain for TorqueMsg {}
// SAFETY: as above.
unsafe impl Plain for LeaderRequest {}
// SAFETY: as above.
unsafe impl Plain for LeaderMsg {}

fn bytes_of<T: Plain>(t: &T) -> &[u8] {
    // SAFETY: T is plain data without padding (every byte initialised).
    unsafe { std::slice::from_raw_parts((t as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

fn read<T: Plain>(b: &[u8]) -> T {
    assert!(b.len() >= std::mem::size_of::<T>());
    // SAFETY: enough bytes (checked), any bit pattern is a T (Plain).
    unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_ne_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_ne_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn need(b: &[u8], n: usize) -> Result<(), FrameError> {
    if b.len() < n {
        Err(FrameError::Short {
            got: b.len(),
            need: n,
        })
    } else {
        Ok(())
    }
}

fn check_magic(b: &[u8]) -> Result<(), FrameError> {
    need(b, 8)?;
    match u32_at(b, 0) {
        MAGIC => Ok(()),
        m => Err(FrameError::Magic(m)),
    }
}

/// The world-side bridge's clock at a neighbourhood's two moments \[ns\]:
/// taken from the world, sent over Zenoh. The remote bridge gives them
/// back with the torque, so the world side needs no state to time the hop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outbound {
    pub t_in_ns: u64,
    pub t_out_ns: u64,
}

const NB_KIND: u32 = 1;
const NB_HEAD: usize = 8 + 16;

/// A neighbourhood (world → remote agent): the world-side bridge's
/// stamps, the header, the bodies.
pub fn encode_neighbourhood(
    out: &mut Vec<u8>,
    stamps: Outbound,
    h: &NeighbourhoodHeader,
    bodies: &[Body],
) {
    out.clear();
    out.extend_from_slice(&MAGIC.to_ne_bytes());
    out.extend_from_slice(&NB_KIND.to_ne_bytes());
    out.extend_from_slice(&stamps.t_in_ns.to_ne_bytes());
    out.extend_from_slice(&stamps.t_out_ns.to_ne_bytes());
    out.extend_from_slice(bytes_of(h));
    for &b in bodies {
        out.extend_from_slice(bytes_of(&WireBody::from(b)));
    }
}

/// The neighbourhood back: stamps, header, bodies (into `bodies`).
pub fn decode_neighbourhood(
    b: &[u8],
    bodies: &mut Vec<Body>,
) -> Result<(Outbound, NeighbourhoodHeader), FrameError> {
    check_magic(b)?;
    match u32_at(b, 4) {
        NB_KIND => {}
        k => return Err(FrameError::Kind(k)),
    }
    let hs = std::mem::size_of::<NeighbourhoodHeader>();
    need(b, NB_HEAD + hs)?;
    let stamps = Outbound {
        t_in_ns: u64_at(b, 8),
        t_out_ns: u64_at(b, 16),
    };
    let h: NeighbourhoodHeader = read(&b[NB_HEAD..]);
    let bs = std::mem::size_of::<WireBody>();
    let n = h.count as usize;
    need(b, NB_HEAD + hs + n * bs)?;
    bodies.clear();
    bodies.extend((0..n).map(|i| Body::from(read::<WireBody>(&b[NB_HEAD + hs + i * bs..]))));
    Ok((stamps, h))
}

/// What a remote bridge sends for one of its robots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Upstream {
    /// The agent's message (a hello or a torque), as it sent it but for the
    /// remote host's hops filled in, with the world side's stamps of the
    /// neighbourhood it answers and how long the remote bridge held the
    /// exchange (from taking the neighbourhood to sending this) \[ns\].
    Torque {
        msg: TorqueMsg,
        echo: Outbound,
        held_ns: u64,
    },
    /// The robot's controller (or the leader) is gone
    /// ([`flock_transport::msg::gone`]).
    Gone { reason: u32 },
    /// The leader process's message (a hello or a state).
    Leader(LeaderMsg),
}

const TQ_KIND: u32 = 2;
const GONE_KIND: u32 = 3;
const LEADER_REQUEST_KIND: u32 = 4;
const LEADER_KIND: u32 = 5;
const TQ_HEAD: usize = 8 + 24;

/// An upstream frame (remote → world side).
pub fn encode_upstream(out: &mut Vec<u8>, up: &Upstream) {
    out.clear();
    out.extend_from_slice(&MAGIC.to_ne_bytes());
    match up {
        Upstream::Torque { msg, echo, held_ns } => {
            out.extend_from_slice(&TQ_KIND.to_ne_bytes());
            out.extend_from_slice(&echo.t_in_ns.to_ne_bytes());
            out.extend_from_slice(&echo.t_out_ns.to_ne_bytes());
            out.extend_from_slice(&held_ns.to_ne_bytes());
            out.extend_from_slice(bytes_of(msg));
        }
        Upstream::Gone { reason } => {
            out.extend_from_slice(&GONE_KIND.to_ne_bytes());
            out.extend_from_slice(&reason.to_ne_bytes());
        }
        Upstream::Leader(m) => {
            out.extend_from_slice(&LEADER_KIND.to_ne_bytes());
            out.extend_from_slice(bytes_of(m));
        }
    }
}

pub fn decode_upstream(b: &[u8]) -> Result<Upstream, FrameError> {
    check_magic(b)?;
    match u32_at(b, 4) {
        TQ_KIND => {
            need(b, TQ_HEAD + std::mem::size_of::<TorqueMsg>())?;
            Ok(Upstream::Torque {
                echo: Outbound {
                    t_in_ns: u64_at(b, 8),
                    t_out_ns: u64_at(b, 16),
                },
                held_ns: u64_at(b, 24),
                msg: read(&b[TQ_HEAD..]),
            })
        }
        GONE_KIND => {
            need(b, 12)?;
            Ok(Upstream::Gone {
                reason: u32_at(b, 8),
            })
        }
        LEADER_KIND => {
            need(b, 8 + std::mem::size_of::<LeaderMsg>())?;
            Ok(Upstream::Leader(read(&b[8..])))
        }
        k => Err(FrameError::Kind(k)),
    }
}

/// A request to the leader (world side → the leader's host).
pub fn encode_leader_request(out: &mut Vec<u8>, r: &LeaderRequest) {
    out.clear();
    out.extend_from_slice(&MAGIC.to_ne_bytes());
    out.extend_from_slice(&LEADER_REQUEST_KIND.to_ne_bytes());
    out.extend_from_slice(bytes_of(r));
}

pub fn decode_leader_request(b: &[u8]) -> Result<LeaderRequest, FrameError> {
    check_magic(b)?;
    match u32_at(b, 4) {
        LEADER_REQUEST_KIND => {
            need(b, 8 + std::mem::size_of::<LeaderRequest>())?;
            Ok(read(&b[8..]))
        }
        k => Err(FrameError::Kind(k)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flock_transport::msg::{BridgeHops, WireLaw};

    #[test]
    fn the_plain_types_have_no_padding() {
        use std::mem::size_of;
        assert_eq!(size_of::<WireBody>(), 5 * 8);
        assert_eq!(size_of::<WireLaw>(), 4 * 4 + 21 * 8 + 2 * 8);
        assert_eq!(
            size_of::<NeighbourhoodHeader>(),
            8 + 4 * 4 + 8 + 8 + 40 + 16 + 4 * 4 + 200
        );
        assert_eq!(size_of::<BridgeHops>(), 5 * 8);
        assert_eq!(
            size_of::<TorqueMsg>(),
            8 + 2 * 4 + 16 + 3 * 8 + 16 + 2 * 4 + 40
        );
    }

    fn odd(i: usize) -> f64 {
        [
            0.0,
            -0.0,
            f64::MIN_POSITIVE / 3.0,
            f64::INFINITY,
            f64::from_bits(0x7ff8_0000_dead_beef),
            0.1 + 0.2,
            -1e300,
        ][i % 7]
    }

    #[test]
    fn a_neighbourhood_crosses_bit_for_bit() {
        let bodies: Vec<Body> = (0..5)
            .map(|i| Body {
                p: [odd(i), odd(i + 1)],
                theta: odd(i + 2),
                v: odd(i + 3),
                omega: odd(i + 4),
            })
            .collect();
        let h = NeighbourhoodHeader {
            step: 77,
            robot: 3,
            count: bodies.len() as u32,
            t_publish_ns: 123,
            t: 0.77,
            own: WireBody::from(bodies[2]),
            leader_broadcast: [odd(5), 2.0],
            has_leader_broadcast: 1,
            repulsive: 1,
            links: 3,
            law: WireLaw {
                apf: [1.0, odd(3), 3.0, 0.2],
                ..Default::default()
            },
            ..Default::default()
        };
        let stamps = Outbound {
            t_in_ns: 5,
            t_out_ns: 9,
        };
        let mut buf = Vec::new();
        encode_neighbourhood(&mut buf, stamps, &h, &bodies);
        let mut back = Vec::new();
        let (s, h2) = decode_neighbourhood(&buf, &mut back).unwrap();
        assert_eq!(s, stamps);
        assert_eq!(bytes_of(&h2), bytes_of(&h));
        let bits = |b: &Body| [b.p[0], b.p[1], b.theta, b.v, b.omega].map(f64::to_bits);
        assert_eq!(
            back.iter().map(bits).collect::<Vec<_>>(),
            bodies.iter().map(bits).collect::<Vec<_>>()
        );
        // cut short: refused, not misread
        assert!(matches!(
            decode_neighbourhood(&buf[..buf.len() - 1], &mut back),
            Err(FrameError::Short { .. })
        ));
    }

    #[test]
    fn upstream_frames_cross_and_strangers_are_refused() {
        let msg = TorqueMsg {
            step: 4,
            sender: 2,
            pid: 77,
            tau: [odd(4), -3.5],
            hops: BridgeHops {
                bridge_to_agent: 11,
                ..Default::default()
            },
            ..Default::default()
        };
        let ups = [
            Upstream::Torque {
                msg,
                echo: Outbound {
                    t_in_ns: 1,
                    t_out_ns: 2,
                },
                held_ns: 3,
            },
            Upstream::Gone { reason: 2 },
            Upstream::Leader(LeaderMsg {
                step: 9,
                pid: 3,
                state: WireBody {
                    p: [odd(2), 1.0],
                    ..Default::default()
                },
                ..Default::default()
            }),
        ];
        let mut buf = Vec::new();
        for up in ups {
            encode_upstream(&mut buf, &up);
            let back = decode_upstream(&buf).unwrap();
            match (back, up) {
                (Upstream::Torque { msg: a, .. }, Upstream::Torque { msg: b, .. }) => {
                    assert_eq!(bytes_of(&a), bytes_of(&b))
                }
                (Upstream::Leader(a), Upstream::Leader(b)) => {
                    assert_eq!(bytes_of(&a), bytes_of(&b))
                }
                (a, b) => assert_eq!(a, b),
            }
        }
        assert_eq!(
            decode_upstream(&[1, 2, 3, 4, 0, 0, 0, 0]),
            Err(FrameError::Magic(0x0403_0201))
        );
        let mut k = buf.clone();
        k[4] = 99;
        assert_eq!(decode_upstream(&k), Err(FrameError::Kind(99)));
        assert!(matches!(
            decode_upstream(&buf[..5]),
            Err(FrameError::Short { .. })
        ));
    }
}
