//! Command-line value parsers shared by the `world`, `agent` and `leader`
//! binaries (for clap's `value_parser`), so a bad value is a clap error
//! (exit 2) instead of a panic further on.

/// The longest wait or time a command line may give \[s\] (~31 years).
pub const MAX_SECONDS: f64 = 1e9;

/// A duration in seconds: a finite number from 0 to [`MAX_SECONDS`].
pub fn seconds(s: &str) -> Result<f64, String> {
    bounded(s, MAX_SECONDS, "seconds")
}

/// A duration in milliseconds: a finite number from 0 to 1e12.
pub fn millis(s: &str) -> Result<f64, String> {
    bounded(s, MAX_SECONDS * 1e3, "milliseconds")
}

fn bounded(s: &str, max: f64, unit: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of {unit}"))?;
    if !(0.0..=max).contains(&v) {
        return Err(format!(
            "{unit} must be a finite number from 0 to {max:e}, got `{s}`"
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_are_finite_and_not_negative() {
        assert_eq!(seconds("2.5"), Ok(2.5));
        assert_eq!(seconds("0"), Ok(0.0));
        for bad in ["nan", "inf", "-1", "1e10", "soon", ""] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(millis("1.0"), Ok(1.0));
        assert!(millis("NaN").is_err());
    }
}
