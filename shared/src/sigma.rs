//! The σ-norm of Definition 4 and its gradient.

/// `‖z‖_σ = (√(1 + ε‖z‖²) − 1)/ε` (Definition 4).
pub fn sigma_norm(z: [f64; 2], epsilon: f64) -> f64 {
    sigma_of_distance((z[0] * z[0] + z[1] * z[1]).sqrt(), epsilon)
}

/// σ-norm of a vector of Euclidean length `x`.
pub fn sigma_of_distance(x: f64, epsilon: f64) -> f64 {
    ((1.0 + epsilon * x * x).sqrt() - 1.0) / epsilon
}

/// Gradient of the σ-norm, `σ_ε(z) = z/√(1 + ε‖z‖²)` (= z/(1 + ε‖z‖_σ), the
/// thesis's form in Lemma 12).
pub fn sigma_grad(z: [f64; 2], epsilon: f64) -> [f64; 2] {
    let k = 1.0 / (1.0 + epsilon * (z[0] * z[0] + z[1] * z[1])).sqrt();
    [z[0] * k, z[1] * k]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        // SPEC §3: ‖0.57 m‖_σ ≈ 0.157, ‖R_s = 3‖_σ ≈ 3.367.
        assert!((sigma_of_distance(0.57, 0.2) - 0.157).abs() < 5e-3);
        assert!((sigma_of_distance(3.0, 0.2) - 3.367).abs() < 5e-4);
        assert_eq!(sigma_norm([0.0, 0.0], 0.2), 0.0);
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let eps = 0.2;
        for &z in &[[0.3, -0.4], [2.0, 1.0], [-1.5, 0.1]] {
            let g = sigma_grad(z, eps);
            let h = 1e-6;
            for k in 0..2 {
                let mut a = z;
                let mut b = z;
                a[k] += h;
                b[k] -= h;
                let fd = (sigma_norm(a, eps) - sigma_norm(b, eps)) / (2.0 * h);
                assert!((fd - g[k]).abs() < 1e-8, "{fd} vs {}", g[k]);
            }
            // the thesis's printed form z/(1 + ε‖z‖_σ) is the same thing
            let s = sigma_norm(z, eps);
            assert!((g[0] - z[0] / (1.0 + eps * s)).abs() < 1e-12);
        }
    }
}
