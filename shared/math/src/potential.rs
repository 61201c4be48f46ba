//! Artificial potential functions (SPEC §3): APF-1 (Definition 5) and APF-2
//! (Definition 6), with their exact derivatives and the gradient ∂φ/∂p_i.

use crate::sigma::{sigma_grad, sigma_norm, sigma_of_distance};
use serde::{Deserialize, Serialize};

/// What APF-1 is evaluated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Apf1Argument {
    /// **[decision]** x = ‖p_ij‖ (Euclidean), bounds r = 2L + r_t, R = R_s.
    #[default]
    Euclidean,
    /// The literal thesis reading: x = ‖p_ij‖_σ, bounds ‖r_t‖_σ and ‖R_s‖_σ.
    Sigma,
}

/// What bound APF-2 uses in σ-space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Apf2Bound {
    /// R_σ = ‖R_s‖_σ (as Olfati-Saber maps the bound; keeps φ finite on the
    /// whole sensing disc).
    #[default]
    Sigma,
    /// The literal Definition 6: `ln(R_s² − s²)` with R_s in metres, which is
    /// undefined for ‖p_ij‖_σ ≥ R_s (i.e. ‖p_ij‖ ≳ 2.73 m with ε = 0.2).
    Metres,
}

/// A pairwise potential, ready to evaluate (all bounds resolved).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Apf {
    /// APF-1 (Definition 5): `φ(x) = (x² − r²)/(R² − x² + c) + (R² − x²)/(x² − r² + c)`, c = R²/Q.
    Apf1 {
        r: f64,
        big_r: f64,
        c: f64,
        argument: Apf1Argument,
        epsilon: f64,
    },
    /// APF-2 (Definition 6): `φ(s) = 1/s² − ln(R_σ² − s²)`, s = ‖p_ij‖_σ.
    Apf2 { r_sigma: f64, epsilon: f64 },
}

impl Apf {
    /// APF-1 from the scenario's parameters: clearance r_t, Q, R_s, L, ε.
    pub fn apf1(
        r_t: f64,
        q: f64,
        r_s: f64,
        half_axle: f64,
        epsilon: f64,
        argument: Apf1Argument,
    ) -> Self {
        let (r, big_r) = match argument {
            Apf1Argument::Euclidean => (2.0 * half_axle + r_t, r_s),
            Apf1Argument::Sigma => (
                sigma_of_distance(r_t, epsilon),
                sigma_of_distance(r_s, epsilon),
            ),
        };
        Apf::Apf1 {
            r,
            big_r,
            c: big_r * big_r / q,
            argument,
            epsilon,
        }
    }

    /// APF-2 from R_s and ε.
    pub fn apf2(r_s: f64, epsilon: f64, bound: Apf2Bound) -> Self {
        let r_sigma = match bound {
            Apf2Bound::Sigma => sigma_of_distance(r_s, epsilon),
            Apf2Bound::Metres => r_s,
        };
        Apf::Apf2 { r_sigma, epsilon }
    }

    /// The scalar argument of φ for a relative position p_ij.
    pub fn argument(&self, p_ij: [f64; 2]) -> f64 {
        match *self {
            Apf::Apf1 {
                argument: Apf1Argument::Euclidean,
                ..
            } => (p_ij[0] * p_ij[0] + p_ij[1] * p_ij[1]).sqrt(),
            Apf::Apf1 { epsilon, .. } | Apf::Apf2 { epsilon, .. } => sigma_norm(p_ij, epsilon),
        }
    }

    /// φ of the scalar argument.
    pub fn phi(&self, x: f64) -> f64 {
        match *self {
            Apf::Apf1 { r, big_r, c, .. } => {
                let a = x * x - r * r;
                let b = big_r * big_r - x * x;
                a / (b + c) + b / (a + c)
            }
            Apf::Apf2 { r_sigma, .. } => 1.0 / (x * x) - (r_sigma * r_sigma - x * x).ln(),
        }
    }

    /// φ′, the exact derivative with respect to the scalar argument.
    pub fn dphi(&self, x: f64) -> f64 {
        match *self {
            Apf::Apf1 { r, big_r, c, .. } => {
                // φ = a/(b+c) + b/(a+c), a = x² − r², b = R² − x²
                // φ′ = 2x (a+b+c) [1/(b+c)² − 1/(a+c)²]
                let a = x * x - r * r;
                let b = big_r * big_r - x * x;
                let s = a + b + c;
                2.0 * x * s * (1.0 / ((b + c) * (b + c)) - 1.0 / ((a + c) * (a + c)))
            }
            Apf::Apf2 { r_sigma, .. } => -2.0 / (x * x * x) + 2.0 * x / (r_sigma * r_sigma - x * x),
        }
    }

    /// φ of a relative position p_ij = p_i − p_j.
    pub fn phi_of(&self, p_ij: [f64; 2]) -> f64 {
        self.phi(self.argument(p_ij))
    }

    /// ∂φ/∂p_i for p_ij = p_i − p_j (and ∂φ/∂p_j = −∂φ/∂p_i).
    pub fn gradient(&self, p_ij: [f64; 2]) -> [f64; 2] {
        match *self {
            Apf::Apf1 {
                argument: Apf1Argument::Euclidean,
                ..
            } => {
                let x = (p_ij[0] * p_ij[0] + p_ij[1] * p_ij[1]).sqrt();
                let k = self.dphi(x) / x;
                [k * p_ij[0], k * p_ij[1]]
            }
            Apf::Apf1 { epsilon, .. } | Apf::Apf2 { epsilon, .. } => {
                let s = sigma_norm(p_ij, epsilon);
                let g = sigma_grad(p_ij, epsilon);
                let k = self.dphi(s);
                [k * g[0], k * g[1]]
            }
        }
    }

    /// The distance \[m\] at which the argument reaches the potential's
    /// outer bound (R_s for the decisions' APF-1 and APF-2).
    pub fn bound_distance(&self) -> f64 {
        let (bound, eps) = match *self {
            Apf::Apf1 {
                big_r,
                argument: Apf1Argument::Euclidean,
                ..
            } => return big_r,
            Apf::Apf1 { big_r, epsilon, .. } => (big_r, epsilon),
            Apf::Apf2 { r_sigma, epsilon } => (r_sigma, epsilon),
        };
        // σ(x) = (√(1 + ε x²) − 1)/ε, inverted
        (((eps * bound + 1.0).powi(2) - 1.0) / eps).sqrt()
    }

    /// The repulsive part of ∂φ/∂p_i: the gradient where φ′ < 0 (the
    /// potential pushes i away from j), zero where φ′ ≥ 0; the flag says
    /// whether an attraction was dropped. For neighbours that should only
    /// be avoided (β-agents, docs/model.md §9).
    pub fn repulsive_gradient(&self, p_ij: [f64; 2]) -> ([f64; 2], bool) {
        let x = self.argument(p_ij);
        if self.dphi(x) > 0.0 {
            ([0.0, 0.0], true)
        } else {
            (self.gradient(p_ij), false)
        }
    }

    /// The minimum of APF-1, `x₀ = √((R² + r²)/2)`, in the units of its argument.
    pub fn apf1_minimum(&self) -> Option<f64> {
        match *self {
            Apf::Apf1 { r, big_r, .. } => Some(((big_r * big_r + r * r) / 2.0).sqrt()),
            Apf::Apf2 { .. } => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all() -> Vec<Apf> {
        vec![
            Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean),
            Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Sigma),
            Apf::apf1(0.05, 50.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean),
            Apf::apf2(3.0, 0.2, Apf2Bound::Sigma),
            Apf::apf2(3.0, 0.2, Apf2Bound::Metres),
        ]
    }

    #[test]
    fn dphi_matches_finite_difference() {
        for apf in all() {
            let (lo, hi) = match apf {
                Apf::Apf1 { r, big_r, .. } => (r, big_r),
                Apf::Apf2 { r_sigma, .. } => (0.05, r_sigma),
            };
            for k in 1..50 {
                let x = lo + (hi - lo) * k as f64 / 50.0;
                let h = 1e-6 * x.max(1e-3);
                let fd = (apf.phi(x + h) - apf.phi(x - h)) / (2.0 * h);
                let an = apf.dphi(x);
                let tol = 1e-5 * (1.0 + an.abs());
                assert!((fd - an).abs() < tol, "{apf:?} x={x}: fd {fd} vs {an}");
            }
        }
    }

    #[test]
    fn gradient_matches_finite_difference_in_the_plane() {
        for apf in all() {
            for &p in &[[0.8, 0.3], [-1.2, 1.9], [0.5, -0.2], [2.0, 1.0]] {
                if !apf.phi_of(p).is_finite() {
                    continue;
                }
                let g = apf.gradient(p);
                for k in 0..2 {
                    let h = 1e-7;
                    let (mut a, mut b) = (p, p);
                    a[k] += h;
                    b[k] -= h;
                    let fd = (apf.phi_of(a) - apf.phi_of(b)) / (2.0 * h);
                    let tol = 1e-5 * (1.0 + g[k].abs());
                    assert!((fd - g[k]).abs() < tol, "{apf:?} p={p:?}: {fd} vs {}", g[k]);
                }
                // ∂φ/∂p_j = −∂φ/∂p_i: swapping i and j negates p_ij
                let gj = apf.gradient([-p[0], -p[1]]);
                assert_eq!(gj, [-g[0], -g[1]]);
            }
        }
    }

    #[test]
    fn apf1_minimum_and_end_values() {
        let apf = Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean);
        let x0 = apf.apf1_minimum().unwrap();
        assert!((x0 - ((9.0f64 + 0.45 * 0.45) / 2.0).sqrt()).abs() < 1e-12);
        assert!((x0 - 2.145).abs() < 1e-3);
        assert!(apf.dphi(x0).abs() < 1e-9);
        assert!(apf.phi(x0 - 0.01) > apf.phi(x0));
        assert!(apf.phi(x0 + 0.01) > apf.phi(x0));
        // φ tends to (1 − r²/R²) Q at both ends
        let end = (1.0 - 0.45f64.powi(2) / 9.0) * 20000.0;
        assert!((apf.phi(0.45) - end).abs() / end < 1e-3);
        assert!((apf.phi(3.0) - end).abs() / end < 1e-3);
        // finite below r (outside the domain), because c > 0
        assert!(apf.phi(0.2).is_finite());
    }

    #[test]
    fn literal_reading_puts_huge_repulsion_on_close_pairs() {
        // SPEC §3: with the σ-norm argument two robots 0.57 m apart feel
        // a repulsion of the order of thousands of m/s².
        let lit = Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Sigma);
        let g = lit.gradient([0.57, 0.0]);
        assert!(g[0].abs() > 1000.0, "{g:?}");
        let dec = Apf::apf1(0.05, 20000.0, 3.0, 0.2, 0.2, Apf1Argument::Euclidean);
        assert!(dec.gradient([0.57, 0.0])[0].abs() < lit.gradient([0.57, 0.0])[0].abs());
    }

    #[test]
    fn apf2_is_repulsive_close_and_attractive_far() {
        let apf = Apf::apf2(3.0, 0.2, Apf2Bound::Sigma);
        assert!(apf.gradient([0.5, 0.0])[0] < 0.0); // −γ g pushes i away from j
        assert!(apf.gradient([2.9, 0.0])[0] > 0.0);
        assert!(apf.phi_of([2.99, 0.0]).is_finite());
    }
}
