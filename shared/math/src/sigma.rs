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
        // (√(1 + εx²) − 1)/ε at ε = 0.2, computed independently to 40 digits
        // (Python's decimal module): x = 0.57 gives 0.1598934097517944755…,
        // x = R_s = 3 gives 3.3666002653407554797…, and robots 6–7 of
        // ch. 7, 0.4√2 ≈ 0.566 m apart (x² = 0.32), give
        // (√1.064 − 1)/0.2 = 0.1575187832910507006… (docs/model.md: 0.1575;
        // the 0.157 this test once took for ‖0.57 m‖_σ)
        assert!((sigma_of_distance(0.57, 0.2) - 0.159_893_409_751_794_5).abs() < 1e-15);
        assert!((sigma_of_distance(3.0, 0.2) - 3.366_600_265_340_755_5).abs() < 1e-14);
        let d67 = (3.9f64 - 3.5).hypot(3.9 - 3.5);
        assert!((sigma_of_distance(d67, 0.2) - 0.157_518_783_291_050_7).abs() < 1e-15);
        assert!((sigma_norm([0.3, 0.4], 0.2) - sigma_of_distance(0.5, 0.2)).abs() < 1e-16);
        assert_eq!(sigma_norm([0.0, 0.0], 0.2), 0.0);
        // small x: ‖x‖_σ = x²/2 − εx⁴/8 + …, large x: ‖x‖_σ → x/√ε
        assert!((sigma_of_distance(0.01, 0.2) - (0.5e-4 - 0.2e-8 / 8.0)).abs() < 1e-14);
        let big = 1e6;
        assert!((sigma_of_distance(big, 0.2) / (big / 0.2f64.sqrt()) - 1.0).abs() < 1e-5);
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
