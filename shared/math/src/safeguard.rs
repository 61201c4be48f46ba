//! The sampled-data safeguard (docs/model.md §9): what keeps a law whose
//! potentials are nearly singular at R_s from throwing a robot out when its
//! torque is held for a whole 10 ms step.
//!
//! [`SafeguardCfg`] is the scenario's `[safeguard]` table as written;
//! [`Safeguard`] the resolved rules the control law applies.

use crate::scenario::Invalid;
use serde::{Deserialize, Serialize};

/// The resolved safeguard, part of the control law. Every part has a value
/// that turns it off; [`Safeguard::OFF`] turns off all (the thesis's law).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safeguard {
    /// Each component of u_i is clamped to ±this (u_1 in m/s², u_2 in
    /// rad/s²); `f64::INFINITY`: no clamp.
    pub max_acceleration: f64,
    /// Obstacles' β-agents only repel: the attracting part of the potential
    /// gradient (φ′ > 0) is dropped for them, so an obstacle never pulls a
    /// robot towards its surface. `false`: (7-3) as printed, where it does.
    /// The world applies it (it marks such neighbours in the neighbourhood,
    /// [`crate::control::View::repulsive`]); a lost robot's β-agent always
    /// only repels.
    pub repulsive_beta: bool,
    /// Upper bound of the weighted degree Σ_j a_ij used by the consensus
    /// terms: above it, robot i's consensus weights are scaled down so that
    /// they sum to it. `f64::INFINITY`: off.
    pub max_degree: f64,
    /// Speed limits [v_max \[m/s\], ω_max \[rad/s\]] of the robot (its motors'):
    /// u_i is clamped so that one held step, v + h u, does not pass them.
    /// `f64::INFINITY`: none.
    pub max_velocity: [f64; 2],
    /// The sampling period h \[s\] the speed limits look ahead by.
    pub h: f64,
    /// Look-ahead potential: a robot or leader neighbour moving away is
    /// pulled by the gradient at where the pair will be after one held step,
    /// kept this far \[m\] inside the potential's bound (R_s), so that a link
    /// cannot jump over the barrier at R_s within one sample. 0: off (the
    /// gradient at t_k).
    pub lookahead_margin: f64,
    /// Which links the look-ahead acts on ([`LookaheadLinks`]).
    pub lookahead_links: LookaheadLinks,
}

impl Safeguard {
    /// The law exactly as the thesis writes it.
    pub const OFF: Safeguard = Safeguard {
        max_acceleration: f64::INFINITY,
        repulsive_beta: false,
        max_degree: f64::INFINITY,
        max_velocity: [f64::INFINITY, f64::INFINITY],
        h: 0.0,
        lookahead_margin: 0.0,
        lookahead_links: LookaheadLinks::All,
    };

    /// u clamped by the acceleration limit and the speed limits, for a robot
    /// moving at (v, ω); whether anything changed.
    pub fn limit(&self, u: [f64; 2], v: f64, omega: f64) -> ([f64; 2], bool) {
        let a = self.max_acceleration;
        let mut c = [u[0].clamp(-a, a), u[1].clamp(-a, a)];
        for (k, s) in [(0, v), (1, omega)] {
            let m = self.max_velocity[k];
            if m.is_finite() && self.h > 0.0 {
                // the held u may take the speed to ±m within the step, not past it
                let (lo, hi) = ((-m - s) / self.h, (m - s) / self.h);
                c[k] = c[k].min(hi.max(0.0)).max(lo.min(0.0));
            }
        }
        // a NaN stays NaN (min/max would drop it: keep the world's guard seeing it)
        for k in 0..2 {
            if u[k].is_nan() {
                c[k] = u[k];
            }
        }
        (c, c[0] != u[0] || c[1] != u[1])
    }
}

impl Default for Safeguard {
    fn default() -> Self {
        Self::OFF
    }
}

/// How β-agents act on a robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaAction {
    /// Only the repulsive part of the potential.
    Repulsive,
    /// **[default]** The whole potential, attraction towards the surface
    /// included, as (7-3) prints it.
    Potential,
}

/// Which links the look-ahead potential acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LookaheadLinks {
    /// Every link of robot i moving towards R_s.
    All,
    /// **[default]** Only a link (i, j) that closes no triangle robot i can
    /// see: no other linked neighbour k of i lies within R_s of j. Such a
    /// link is the one whose break can split the flock; a link in a
    /// triangle can break without C(t) dropping, and leaving it alone keeps
    /// the law as it is there (docs/study.md, "The look-ahead").
    Lone,
}

/// The `[safeguard]` table of a scenario file.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafeguardCfg {
    /// `false` turns every part off (the behaviour before the safeguard).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Clamp of each component of u_i \[m/s², rad/s²\]; 0 = no clamp.
    #[serde(default = "default_max_acceleration")]
    pub max_acceleration: f64,
    /// How obstacles' β-agents act: `potential` (default, as the thesis)
    /// or `repulsive`.
    #[serde(default = "default_beta")]
    pub beta: BetaAction,
    /// κ: the consensus weights of robot i are scaled so that
    /// h · max(γ_v, γ_ω) · Σ_j a_ij ≤ κ (the gain of one sampled step of the
    /// velocity consensus, which must stay below 2); 0 = no cap.
    #[serde(default = "default_step_gain")]
    pub consensus_step_gain: f64,
    /// The robot's top speed \[m/s\]: u_1 never takes v past it; 0 = none.
    #[serde(default = "default_max_speed")]
    pub max_speed: f64,
    /// The robot's top yaw rate \[rad/s\]: u_2 never takes ω past it; 0 = none.
    #[serde(default = "default_max_yaw_rate")]
    pub max_yaw_rate: f64,
    /// The look-ahead potential's margin inside R_s \[m\]
    /// ([`Safeguard::lookahead_margin`]); 0 = off.
    #[serde(default = "default_lookahead_margin")]
    pub lookahead_margin: f64,
    /// The links the look-ahead acts on: `lone` (default) or `all`.
    #[serde(default = "default_lookahead_links")]
    pub lookahead_links: LookaheadLinks,
}

fn yes() -> bool {
    true
}
fn default_max_acceleration() -> f64 {
    DEFAULT_MAX_ACCELERATION
}
fn default_beta() -> BetaAction {
    BetaAction::Potential
}
fn default_step_gain() -> f64 {
    DEFAULT_STEP_GAIN
}
fn default_lookahead_margin() -> f64 {
    DEFAULT_LOOKAHEAD_MARGIN
}
fn default_lookahead_links() -> LookaheadLinks {
    LookaheadLinks::Lone
}
fn default_max_speed() -> f64 {
    DEFAULT_MAX_SPEED
}
fn default_max_yaw_rate() -> f64 {
    DEFAULT_MAX_YAW_RATE
}

/// Default margin of the look-ahead potential \[m\] (docs/study.md); 0 = off.
pub const DEFAULT_LOOKAHEAD_MARGIN: f64 = 0.001;
/// Default top speed \[m/s\]; 0 = none.
pub const DEFAULT_MAX_SPEED: f64 = 10.0;
/// Default top yaw rate \[rad/s\]; 0 = none.
pub const DEFAULT_MAX_YAW_RATE: f64 = 30.0;

/// Default clamp of u \[m/s², rad/s²\] (docs/study.md, "The safeguard").
pub const DEFAULT_MAX_ACCELERATION: f64 = 3000.0;
/// Default κ (docs/study.md, "The safeguard"); 0 = off.
pub const DEFAULT_STEP_GAIN: f64 = 0.0;

impl Default for SafeguardCfg {
    fn default() -> Self {
        Self {
            enabled: true,
            max_acceleration: DEFAULT_MAX_ACCELERATION,
            beta: BetaAction::Potential,
            consensus_step_gain: DEFAULT_STEP_GAIN,
            max_speed: DEFAULT_MAX_SPEED,
            max_yaw_rate: DEFAULT_MAX_YAW_RATE,
            lookahead_margin: DEFAULT_LOOKAHEAD_MARGIN,
            lookahead_links: LookaheadLinks::Lone,
        }
    }
}

impl SafeguardCfg {
    /// The rules for a law sampled every `h` seconds with velocity gains
    /// `gamma_v`, `gamma_omega`. Errors name the key and what is wrong.
    pub fn resolve(&self, h: f64, gamma_v: f64, gamma_omega: f64) -> Result<Safeguard, Invalid> {
        let non_negative = |k: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(Invalid::new(
                    format!("safeguard.{k}"),
                    format!("must be ≥ 0 and finite (0 turns it off), got {v}"),
                ))
            }
        };
        let a = non_negative("max_acceleration", self.max_acceleration)?;
        let kappa = non_negative("consensus_step_gain", self.consensus_step_gain)?;
        let v_max = non_negative("max_speed", self.max_speed)?;
        let w_max = non_negative("max_yaw_rate", self.max_yaw_rate)?;
        let margin = non_negative("lookahead_margin", self.lookahead_margin)?;
        let off = |x: f64| if x == 0.0 { f64::INFINITY } else { x };
        if !self.enabled {
            return Ok(Safeguard::OFF);
        }
        let gamma = gamma_v.max(gamma_omega);
        Ok(Safeguard {
            max_acceleration: off(a),
            max_velocity: [off(v_max), off(w_max)],
            h,
            lookahead_margin: margin,
            lookahead_links: self.lookahead_links,
            repulsive_beta: self.beta == BetaAction::Repulsive,
            max_degree: if kappa == 0.0 || gamma == 0.0 {
                f64::INFINITY
            } else {
                kappa / (h * gamma)
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_and_disabled_turn_the_parts_off() {
        let c = SafeguardCfg {
            max_acceleration: 0.0,
            consensus_step_gain: 0.0,
            beta: BetaAction::Potential,
            max_speed: 0.0,
            max_yaw_rate: 0.0,
            lookahead_margin: 0.0,
            ..Default::default()
        };
        let s = c.resolve(0.01, 5.0, 5.0).unwrap();
        assert_eq!(s.max_acceleration, f64::INFINITY);
        assert_eq!(s.max_degree, f64::INFINITY);
        assert_eq!(s.max_velocity, [f64::INFINITY; 2]);
        assert!(!s.repulsive_beta);
        let off = SafeguardCfg {
            enabled: false,
            ..Default::default()
        };
        assert_eq!(off.resolve(0.01, 5.0, 5.0).unwrap(), Safeguard::OFF);
    }

    #[test]
    fn the_step_gain_becomes_a_degree_bound() {
        let c = SafeguardCfg {
            consensus_step_gain: 0.5,
            max_acceleration: 300.0,
            beta: BetaAction::Repulsive,
            ..Default::default()
        };
        let s = c.resolve(0.01, 5.0, 2.0).unwrap();
        assert_eq!(s.max_degree, 0.5 / (0.01 * 5.0));
        assert_eq!(s.max_acceleration, 300.0);
        assert!(s.repulsive_beta);
        assert_eq!(s.max_velocity, [DEFAULT_MAX_SPEED, DEFAULT_MAX_YAW_RATE]);
        assert_eq!(s.h, 0.01);
    }

    #[test]
    fn negative_or_non_finite_values_are_refused_with_their_key() {
        for v in [-1.0, f64::NAN, f64::INFINITY] {
            let c = SafeguardCfg {
                max_acceleration: v,
                ..Default::default()
            };
            let Invalid { key: k, message: m } = c.resolve(0.01, 5.0, 5.0).unwrap_err();
            assert_eq!(k, "safeguard.max_acceleration");
            assert!(m.contains("0 turns it off"), "{m}");
        }
    }
}
