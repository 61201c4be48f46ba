//! A small, documented, stable random generator, so that a seed means the same
//! initial conditions on every machine and every version of this tool.
//!
//! SplitMix64 (Steele, Lea, Flood 2014), as used to seed xoshiro: the state
//! advances by 0x9E3779B97F4A7C15 and each output is the state through the
//! finaliser `z ^= z >> 30; z *= 0xBF58476D1CE4E5B9; z ^= z >> 27;
//! z *= 0x94D049BB133111EB; z ^= z >> 31`. A uniform f64 in [0, 1) is the top
//! 53 bits of an output times 2⁻⁵³. Changing any of this changes every seeded
//! scenario: don't.

#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform heading in (−π, π].
    pub fn heading(&mut self) -> f64 {
        std::f64::consts::PI - std::f64::consts::TAU * self.next_f64()
    }

    /// A generator of its own for one use of a seed (`tag` names the use,
    /// e.g. `[variation]`): the state is the first output of
    /// `SplitMix64::new(seed ^ tag)`, so that sections given the same seed
    /// draw unrelated numbers, and none repeats `[random]`'s stream.
    pub fn stream(seed: u64, tag: u64) -> Self {
        Self::new(Self::new(seed ^ tag).next_u64())
    }

    /// Uniform in [−a, a).
    pub fn symmetric(&mut self, a: f64) -> f64 {
        a * (2.0 * self.next_f64() - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_values_never_change() {
        // Reference outputs of SplitMix64 for seed 1234567 (from the
        // published C implementation).
        let mut g = SplitMix64::new(1234567);
        let got: Vec<u64> = (0..5).map(|_| g.next_u64()).collect();
        assert_eq!(
            got,
            vec![
                6457827717110365317,
                3203168211198807973,
                9817491932198370423,
                4593380528125082431,
                16408922859458223821
            ]
        );
    }

    #[test]
    fn ranges() {
        let mut g = SplitMix64::new(7);
        for _ in 0..10000 {
            let h = g.heading();
            assert!(h > -std::f64::consts::PI && h <= std::f64::consts::PI);
            let u = g.next_f64();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
