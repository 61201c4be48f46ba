//! Bounded disturbances (docs/model.md §10): an external generalised force
//! f_i = [F_i, T_i] on each robot, F_i \[N\] along its heading and T_i
//! \[N m\] about the vertical axis, that enters the reduced dynamics as
//! `M̃ v̇_p + Ṽ(ω) v_p = B̃ τ + f` ((4-8) with f added to B̃ τ).
//!
//! f_i(t_k) is held over the RK4 step from t_k to t_k+1, as the torque is
//! (zero-order hold): deterministic, and a stage never asks for a value
//! between two steps. |F_i| ≤ A_F and |T_i| ≤ A_T at every step.
//!
//! Draws ([`SplitMix64::stream`] of the seed, tag [`TAG`]), robot by robot
//! in index order (ids ascending), F before T, whatever the number of
//! threads; every robot draws, removed ones too, so a robot's numbers do
//! not depend on what became of the others:
//! - `constant`: once, F_i = U[−A_F, A_F), T_i = U[−A_T, A_T);
//! - `random_walk`: the start as `constant`, then at every step an
//!   increment A·√(h/t_c)·U[−1, 1) for each of F_i and T_i, reflected at ±A
//!   (and clamped there, should one reflection not do);
//! - `sinusoid`: once, the phases φ_F, φ_T = 2π U[0, 1); then
//!   F_i(t_k) = A_F sin(2π f t_k + φ_F), T_i(t_k) = A_T sin(2π f t_k + φ_T).

use crate::random::SplitMix64;
use serde::{Deserialize, Serialize};

/// The tag of the disturbances' stream ("disturbe" in ASCII).
pub const TAG: u64 = u64::from_be_bytes(*b"disturbe");

/// How a disturbance evolves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceKind {
    /// A seeded constant per robot (the default).
    #[default]
    Constant,
    /// A bounded random walk, reflected at the amplitude.
    RandomWalk,
    /// A sinusoid of seeded phase.
    Sinusoid,
}

/// A resolved `[disturbance]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DisturbanceSpec {
    pub kind: DisturbanceKind,
    /// A_F: the bound of the force along the heading \[N\].
    pub force: f64,
    /// A_T: the bound of the yaw torque \[N m\].
    pub torque: f64,
    /// `sinusoid`: its frequency f \[Hz\].
    pub frequency: f64,
    /// `random_walk`: t_c, the time over which the walk's increments add up
    /// to about one amplitude \[s\].
    pub time_constant: f64,
    pub seed: u64,
}

/// The disturbances of every robot at the current step.
#[derive(Debug, Clone)]
pub struct Disturbances {
    spec: DisturbanceSpec,
    rng: SplitMix64,
    /// f_i at the current step.
    values: Vec<[f64; 2]>,
    /// `sinusoid`: φ_F, φ_T of each robot.
    phases: Vec<[f64; 2]>,
}

impl Disturbances {
    /// The disturbances of `n` robots at t = 0.
    pub fn new(spec: DisturbanceSpec, n: usize) -> Self {
        let mut rng = SplitMix64::stream(spec.seed, TAG);
        let amp = [spec.force, spec.torque];
        let mut d = Disturbances {
            spec,
            values: Vec::new(),
            phases: Vec::new(),
            rng: rng.clone(),
        };
        match spec.kind {
            DisturbanceKind::Constant | DisturbanceKind::RandomWalk => {
                d.values = (0..n)
                    .map(|_| [rng.symmetric(amp[0]), rng.symmetric(amp[1])])
                    .collect();
            }
            DisturbanceKind::Sinusoid => {
                let tau = std::f64::consts::TAU;
                d.phases = (0..n)
                    .map(|_| [tau * rng.next_f64(), tau * rng.next_f64()])
                    .collect();
                d.values = vec![[0.0; 2]; n];
                d.sinusoid_at(0.0);
            }
        }
        d.rng = rng;
        d
    }

    pub fn spec(&self) -> &DisturbanceSpec {
        &self.spec
    }

    /// f_i = [F_i, T_i] over the current step.
    pub fn at(&self, i: usize) -> [f64; 2] {
        self.values[i]
    }

    /// Moves on to the step that starts at `t` (one step h later).
    pub fn advance(&mut self, t: f64, h: f64) {
        match self.spec.kind {
            DisturbanceKind::Constant => {}
            DisturbanceKind::RandomWalk => {
                let amp = [self.spec.force, self.spec.torque];
                let scale = (h / self.spec.time_constant).sqrt();
                for v in &mut self.values {
                    for c in 0..2 {
                        let step = self.rng.symmetric(amp[c] * scale);
                        v[c] = reflect(v[c] + step, amp[c]);
                    }
                }
            }
            DisturbanceKind::Sinusoid => self.sinusoid_at(t),
        }
    }

    fn sinusoid_at(&mut self, t: f64) {
        let amp = [self.spec.force, self.spec.torque];
        let arg = std::f64::consts::TAU * self.spec.frequency * t;
        for (v, ph) in self.values.iter_mut().zip(&self.phases) {
            *v = std::array::from_fn(|c| amp[c] * (arg + ph[c]).sin());
        }
    }
}

/// `x` reflected into [−a, a] (clamped should one reflection not do).
fn reflect(x: f64, a: f64) -> f64 {
    let r = if x > a {
        2.0 * a - x
    } else if x < -a {
        -2.0 * a - x
    } else {
        x
    };
    r.clamp(-a, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: DisturbanceKind) -> DisturbanceSpec {
        DisturbanceSpec {
            kind,
            force: 2.0,
            torque: 0.5,
            frequency: 0.5,
            time_constant: 0.05,
            seed: 9,
        }
    }

    #[test]
    fn every_kind_stays_within_its_amplitude_and_moves_as_it_says() {
        for kind in [
            DisturbanceKind::Constant,
            DisturbanceKind::RandomWalk,
            DisturbanceKind::Sinusoid,
        ] {
            let mut d = Disturbances::new(spec(kind), 5);
            let first = d.at(3);
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            let mut changed = false;
            for k in 1..=5000 {
                d.advance(k as f64 * 0.01, 0.01);
                for i in 0..5 {
                    let f = d.at(i);
                    assert!(f[0].abs() <= 2.0 && f[1].abs() <= 0.5, "{kind:?} {f:?}");
                    for c in 0..2 {
                        lo[c] = lo[c].min(f[c]);
                        hi[c] = hi[c].max(f[c]);
                    }
                }
                changed |= d.at(3) != first;
            }
            match kind {
                DisturbanceKind::Constant => assert!(!changed),
                // the walk and the sinusoid cover most of their range
                _ => {
                    assert!(changed);
                    assert!(hi[0] > 1.5 && lo[0] < -1.5, "{kind:?} {lo:?} {hi:?}");
                    assert!(hi[1] > 0.35 && lo[1] < -0.35, "{kind:?} {lo:?} {hi:?}");
                }
            }
        }
    }

    #[test]
    fn a_sinusoid_is_its_formula_and_the_draws_are_the_seeds() {
        let s = spec(DisturbanceKind::Sinusoid);
        let mut d = Disturbances::new(s, 2);
        let mut g = SplitMix64::stream(9, TAG);
        let tau = std::f64::consts::TAU;
        let ph: Vec<f64> = (0..4).map(|_| tau * g.next_f64()).collect();
        d.advance(0.37, 0.01);
        let want = 2.0 * (tau * 0.5 * 0.37 + ph[2]).sin();
        assert_eq!(d.at(1)[0], want);
        let other = Disturbances::new(DisturbanceSpec { seed: 10, ..s }, 2);
        assert_ne!(other.at(0), Disturbances::new(s, 2).at(0));
    }

    #[test]
    fn reflection_keeps_the_bound() {
        assert_eq!(reflect(2.5, 2.0), 1.5);
        assert_eq!(reflect(-2.25, 2.0), -1.75);
        assert_eq!(reflect(9.0, 2.0), -2.0);
        assert_eq!(reflect(0.3, 2.0), 0.3);
    }
}
