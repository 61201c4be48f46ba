//! The sweep's command line: the seeds (`--seeds`) and the values of an
//! axis (`--set key=v1,v2,…`).

use super::edit::parse_key;
use super::{Axis, AxisValue};
use anyhow::{anyhow, bail, Result};
use toml_edit::Value;

/// Parses `--seeds`: `a..b` (inclusive), single seeds, comma-separated;
/// sorted, without repeats.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        if part.is_empty() {
            bail!("--seeds `{s}`: empty item");
        }
        let num = |x: &str| -> Result<u64> {
            x.trim()
                .parse::<u64>()
                .map_err(|_| anyhow!("--seeds `{s}`: `{x}` is not a seed (a whole number ≥ 0)"))
        };
        if let Some((a, b)) = part.split_once("..") {
            let b = b.strip_prefix('=').unwrap_or(b);
            let (a, b) = (num(a)?, num(b)?);
            if b < a {
                bail!("--seeds `{s}`: the range {a}..{b} is empty (both ends are included)");
            }
            if b - a >= 10_000_000 {
                bail!("--seeds `{s}`: more than 10⁷ seeds");
            }
            out.extend(a..=b);
        } else {
            out.push(num(part)?);
        }
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Splits `v1,v2,…` at the commas outside brackets, braces and quotes (so
/// that `leader.p=[3.5,2.5],[4,2]` has two values).
fn split_values(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut cur = String::new();
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out
}

/// A value as TOML; a bare word that is not TOML is a string (`sigma`).
pub(super) fn parse_value(text: &str) -> (Value, String) {
    let t = text.trim();
    match t.parse::<Value>() {
        Ok(v) => {
            let label = match v.as_str() {
                Some(s) => s.to_string(),
                None => t.to_string(),
            };
            (v.decorated("", ""), label)
        }
        Err(_) => (Value::from(t), t.to_string()),
    }
}

/// Parses one `--set key=v1,v2,…`.
pub fn parse_set(s: &str) -> Result<Axis> {
    // the first `=` outside brackets (`robots[id=3].theta=0,1`)
    let mut depth = 0i32;
    let eq = s.char_indices().find_map(|(i, c)| {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            '=' if depth == 0 => return Some(i),
            _ => {}
        }
        None
    });
    let Some((key, values)) = eq.map(|i| (&s[..i], &s[i + 1..])) else {
        bail!("--set `{s}`: expected KEY=V1,V2,… (for example gains.gamma_theta=5,10)");
    };
    let key = key.trim();
    parse_key(key).map_err(|m| anyhow!("--set `{s}`: key `{key}`: {m}"))?;
    if key == "random.seed" {
        bail!("--set `{s}`: give the seeds with --seeds");
    }
    let mut vals = Vec::new();
    for v in split_values(values) {
        if v.trim().is_empty() {
            bail!("--set `{s}`: empty value");
        }
        let (value, label) = parse_value(&v);
        vals.push(AxisValue {
            label,
            edits: vec![(key.to_string(), value)],
        });
    }
    Ok(Axis {
        name: key.to_string(),
        values: vals,
    })
}
