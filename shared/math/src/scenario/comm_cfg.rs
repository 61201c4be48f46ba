//! `[communication]`: dropout, delay, sensing noise and what a robot does
//! with a lost message (docs/model.md §11), as written, and its validation
//! into a [`Communication`].

use super::file::{RandomCfg, Sampling};
use super::validate::{bad, Invalid};
use crate::channel::{Communication, Delay, Dropout, Missing, Noise};
use serde::{Deserialize, Serialize};

/// The largest d + J \[steps\].
pub const MAX_DELAY_STEPS: i64 = 10_000;

/// The most past robot states the channel may keep, (d + J + 1) · N.
pub const MAX_HISTORY: u64 = 50_000_000;

/// `[communication]` as written.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommunicationCfg {
    /// Seed of the channel's draws (default: `[random].seed`, else 0).
    #[serde(default)]
    pub seed: Option<u64>,
    /// `last` (default), `extrapolate` or `drop`.
    #[serde(default)]
    pub missing: Missing,
    #[serde(default)]
    pub dropout: DropoutCfg,
    #[serde(default)]
    pub delay: DelayCfg,
    #[serde(default)]
    pub noise: NoiseCfg,
}

/// `[communication.dropout]`: `p` (Bernoulli) or the Gilbert–Elliott keys.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropoutCfg {
    #[serde(default)]
    pub p: Option<f64>,
    #[serde(default)]
    pub p_good_to_bad: Option<f64>,
    #[serde(default)]
    pub p_bad_to_good: Option<f64>,
    /// Loss in the good state (default 0).
    #[serde(default)]
    pub loss_good: Option<f64>,
    /// Loss in the bad state (default 1).
    #[serde(default)]
    pub loss_bad: Option<f64>,
}

/// `[communication.delay]` \[steps\].
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayCfg {
    #[serde(default)]
    pub steps: i64,
    #[serde(default)]
    pub jitter: i64,
}

/// `[communication.noise]`: standard deviations.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseCfg {
    #[serde(default)]
    pub position: f64,
    #[serde(default)]
    pub heading: f64,
    #[serde(default)]
    pub v: f64,
    #[serde(default)]
    pub omega: f64,
}

fn probability(key: &str, v: f64) -> Result<f64, Invalid> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        bad(
            key,
            format!("is a probability: give a number in [0, 1], got {v}"),
        )
    }
}

fn dropout(d: &DropoutCfg) -> Result<Dropout, Invalid> {
    let k = "communication.dropout";
    let ge = [d.p_good_to_bad, d.p_bad_to_good, d.loss_good, d.loss_bad];
    if ge.iter().all(Option::is_none) {
        return Ok(match d.p {
            None => Dropout::None,
            Some(p) => Dropout::Bernoulli {
                p: probability(&format!("{k}.p"), p)?,
            },
        });
    }
    if d.p.is_some() {
        return bad(
            &format!("{k}.p"),
            "give either p (Bernoulli) or the Gilbert–Elliott keys (p_good_to_bad, p_bad_to_good, loss_good, loss_bad), not both",
        );
    }
    let need = |name: &str, v: Option<f64>| match v {
        Some(v) => probability(&format!("{k}.{name}"), v),
        None => bad(
            &format!("{k}.{name}"),
            "a Gilbert–Elliott dropout needs both p_good_to_bad and p_bad_to_good",
        ),
    };
    Ok(Dropout::GilbertElliott {
        p_good_to_bad: need("p_good_to_bad", d.p_good_to_bad)?,
        p_bad_to_good: need("p_bad_to_good", d.p_bad_to_good)?,
        loss_good: probability(&format!("{k}.loss_good"), d.loss_good.unwrap_or(0.0))?,
        loss_bad: probability(&format!("{k}.loss_bad"), d.loss_bad.unwrap_or(1.0))?,
    })
}

fn delay(d: &DelayCfg, robots: usize) -> Result<Delay, Invalid> {
    for (key, v) in [
        ("communication.delay.steps", d.steps),
        ("communication.delay.jitter", d.jitter),
    ] {
        if v < 0 {
            return bad(key, format!("a number of steps: must be ≥ 0, got {v}"));
        }
    }
    if d.steps + d.jitter > MAX_DELAY_STEPS {
        return bad(
            "communication.delay.steps",
            format!(
                "d + J = {} steps is more than the {MAX_DELAY_STEPS} steps a message may be late",
                d.steps + d.jitter
            ),
        );
    }
    let kept = (d.steps + d.jitter + 1) as u64 * robots as u64;
    if kept > MAX_HISTORY {
        return bad(
            "communication.delay.steps",
            format!("(d + J + 1) · N = {kept} past robot states to keep, more than {MAX_HISTORY}: give a shorter delay or fewer robots"),
        );
    }
    Ok(Delay {
        steps: d.steps as u32,
        jitter: d.jitter as u32,
    })
}

fn noise(n: &NoiseCfg) -> Result<Noise, Invalid> {
    for (name, v) in [
        ("position", n.position),
        ("heading", n.heading),
        ("v", n.v),
        ("omega", n.omega),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(
                &format!("communication.noise.{name}"),
                format!("a standard deviation: must be ≥ 0 and finite, got {v}"),
            );
        }
    }
    Ok(Noise {
        position: n.position,
        heading: n.heading,
        v: n.v,
        omega: n.omega,
    })
}

/// `[communication]`, resolved: `None` when absent or when nothing in it
/// changes what a robot receives (every setting at zero).
pub(super) fn communication(
    c: Option<&CommunicationCfg>,
    random: Option<&RandomCfg>,
    sampling: Sampling,
    robots: usize,
) -> Result<Option<Communication>, Invalid> {
    let Some(c) = c else { return Ok(None) };
    let comm = Communication {
        seed: c.seed.or(random.map(|r| r.seed)).unwrap_or(0),
        dropout: dropout(&c.dropout)?,
        delay: delay(&c.delay, robots)?,
        missing: c.missing,
        noise: noise(&c.noise)?,
    };
    if !comm.active() {
        return Ok(None);
    }
    if sampling == Sampling::Continuous {
        return bad(
            "communication",
            "needs reading.sampling = \"zoh\" (with \"continuous\" the law re-reads the true states at every RK4 stage); remove [communication] or set every value in it to 0",
        );
    }
    Ok(Some(comm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use std::path::Path;

    fn ch5_with(section: &str) -> Result<Scenario, String> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/thesis-ch5.toml");
        let text = std::fs::read_to_string(p).unwrap() + section;
        Scenario::from_str(&text, Path::new("x.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn bad_values_are_refused_with_their_key() {
        for (section, key) in [
            ("[communication.dropout]\np = 1.5\n", "communication.dropout.p"),
            ("[communication.dropout]\np = -0.1\n", "communication.dropout.p"),
            (
                "[communication.dropout]\np_good_to_bad = 0.1\n",
                "communication.dropout.p_bad_to_good",
            ),
            (
                "[communication.dropout]\np_good_to_bad = 0.1\np_bad_to_good = 2.0\n",
                "communication.dropout.p_bad_to_good",
            ),
            (
                "[communication.dropout]\np_good_to_bad = 0.1\np_bad_to_good = 0.2\nloss_bad = -1.0\n",
                "communication.dropout.loss_bad",
            ),
            (
                "[communication.dropout]\np = 0.1\nloss_bad = 0.5\n",
                "communication.dropout.p",
            ),
            ("[communication.delay]\nsteps = -1\n", "communication.delay.steps"),
            ("[communication.delay]\njitter = -2\n", "communication.delay.jitter"),
            ("[communication.delay]\nsteps = 20000\n", "communication.delay.steps"),
            ("[communication.noise]\nposition = -0.1\n", "communication.noise.position"),
            ("[communication.noise]\nomega = nan\n", "communication.noise.omega"),
            (
                "[communication.noise]\nv = 0.1\n[reading]\nsampling = \"continuous\"\n",
                "communication",
            ),
        ] {
            // ch5 has a [reading] table: the sampling case replaces it
            let e = if section.contains("[reading]") {
                let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/thesis-ch5.toml");
                let text = std::fs::read_to_string(p)
                    .unwrap()
                    .replace("[reading]", "[reading]\nsampling = \"continuous\"")
                    + "[communication.noise]\nv = 0.1\n";
                Scenario::from_str(&text, Path::new("x.toml")).unwrap_err().to_string()
            } else {
                ch5_with(section).unwrap_err()
            };
            assert!(e.contains(&format!("`{key}`")), "{section}: {e}");
        }
        let e = ch5_with("[communication]\nmissing = \"guess\"\n").unwrap_err();
        assert!(
            e.contains("communication.missing") || e.contains("missing"),
            "{e}"
        );
    }

    #[test]
    fn settings_resolve_with_their_defaults() {
        assert!(ch5_with("").unwrap().communication.is_none());
        // every value at zero: off
        let z = ch5_with("[communication.dropout]\np = 0\n[communication.delay]\nsteps = 0\n");
        assert!(z.unwrap().communication.is_none());
        let s = ch5_with("[random]\nseed = 9\n[communication.dropout]\np_good_to_bad = 0.1\np_bad_to_good = 0.3\n")
            .unwrap();
        let c = s.communication.unwrap();
        assert_eq!(c.seed, 9);
        assert_eq!(c.missing, Missing::Last);
        assert_eq!(
            c.dropout,
            Dropout::GilbertElliott {
                p_good_to_bad: 0.1,
                p_bad_to_good: 0.3,
                loss_good: 0.0,
                loss_bad: 1.0
            }
        );
        let s = ch5_with("[communication]\nseed = 3\nmissing = \"drop\"\n[communication.delay]\nsteps = 2\njitter = 1\n").unwrap();
        let c = s.communication.unwrap();
        assert_eq!(
            (c.seed, c.missing, c.delay),
            (
                3,
                Missing::Drop,
                Delay {
                    steps: 2,
                    jitter: 1
                }
            )
        );
        let s = ch5_with("[communication.noise]\nheading = 0.01\n").unwrap();
        assert_eq!(s.communication.unwrap().seed, 0);
    }
}
