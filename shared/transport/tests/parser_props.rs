//! The scenario parser never panics, whatever the text: arbitrary strings,
//! TOML-like documents built from the scenario's own keys, and mutations
//! of the thesis scenarios' text. Every refusal names the file and a line
//! of the text (issue 7).

use flock::scenario::ScenarioError;
use flock::Scenario;
use proptest::prelude::*;
use std::path::Path;

fn thesis(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name),
    )
    .unwrap()
}

/// Parses `text`; a refusal must say where, within the text.
fn parse(text: &str) -> Result<(), TestCaseError> {
    let lines = text.split('\n').count();
    match Scenario::from_str(text, Path::new("prop.toml")) {
        Ok(sc) => {
            prop_assert!(sc.n() >= 1);
            prop_assert!(sc.step > 0.0 && sc.steps >= 1);
            prop_assert!(sc.initial.iter().all(|s| s.is_finite()));
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("prop.toml:"), "{msg}");
            match e {
                ScenarioError::Parse { line, .. } => {
                    prop_assert!(line >= 1 && line <= lines, "line {line} of {lines}: {msg}")
                }
                ScenarioError::Invalid { line, ref key, .. } => {
                    prop_assert!(!key.is_empty(), "{msg}");
                    let l = line.unwrap_or(0);
                    prop_assert!(l >= 1 && l <= lines, "line {l} of {lines}: {msg}");
                }
                ScenarioError::Io { .. } => prop_assert!(false, "I/O error from text: {msg}"),
            }
        }
    }
    Ok(())
}

/// Keys of every table of a scenario, and some that are not.
const KEYS: &[&str] = &[
    "name",
    "algorithm",
    "duration",
    "step",
    "m",
    "I",
    "I_w",
    "L",
    "R",
    "d",
    "r_b",
    "R_s",
    "epsilon",
    "hysteresis",
    "kind",
    "r_t",
    "Q",
    "argument",
    "bound",
    "gamma_phi",
    "gamma_v",
    "gamma_omega",
    "gamma_theta",
    "gamma_rt",
    "gamma_rn",
    "heading_wrap",
    "navigation_degree_factor",
    "beta_velocity",
    "connectivity",
    "sampling",
    "max_speed",
    "max_yaw_rate",
    "seed",
    "headings",
    "position_jitter",
    "p",
    "theta",
    "v",
    "omega",
    "centre",
    "radius",
    "id",
    "n",
    "spacing",
    "origin",
    "lost",
    "brake_time",
    "robots",
    "obstacles",
    "bogus",
    "network.R_s",
    "robot.m",
    "\"quoted key\"",
];

const TABLES: &[&str] = &[
    "[robot]",
    "[network]",
    "[links]",
    "[apf]",
    "[gains]",
    "[reading]",
    "[guard]",
    "[random]",
    "[leader]",
    "[lattice]",
    "[processes]",
    "[[robots]]",
    "[[obstacles]]",
    "[robots]",
    "[network.deep]",
    "[[leader]]",
    "[",
];

const VALUES: &[&str] = &[
    "0",
    "1",
    "2",
    "3",
    "10",
    "-1",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "0.0",
    "-0.0",
    "0.01",
    "0.3",
    "3.0",
    "20.0",
    "1e-300",
    "1e300",
    "1.7976931348623157e308",
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "true",
    "false",
    "\"flocking\"",
    "\"leader\"",
    "\"obstacle\"",
    "\"apf1\"",
    "\"apf2\"",
    "\"sigma\"",
    "\"euclidean\"",
    "\"metres\"",
    "\"scaled\"",
    "\"adjacency\"",
    "\"continuous\"",
    "\"remove\"",
    "\"\"",
    "\"ü\"",
    "[]",
    "[1.0, 2.0]",
    "[0.0, 0.0]",
    "[nan, inf]",
    "[1.0]",
    "[1.0, 2.0, 3.0]",
    "{}",
    "{ m = 1.0 }",
    "1979-05-27T07:32:00Z",
    "'lit'",
    "\"\"\"multi\nline\"\"\"",
    "[[1.0, 2.0]]",
];

/// A line of a TOML-like document.
fn line() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (0..KEYS.len(), 0..VALUES.len())
            .prop_map(|(k, v)| format!("{} = {}", KEYS[k], VALUES[v])),
        2 => (0..TABLES.len()).prop_map(|t| TABLES[t].to_string()),
        1 => "[ -~]{0,30}",
        1 => Just(String::new()),
        1 => Just("# a comment".to_string()),
    ]
}

/// A structural change to a text's lines.
#[derive(Debug, Clone)]
enum Edit {
    Delete(usize),
    Duplicate(usize),
    Swap(usize, usize),
    Insert(usize, String),
    /// Cut the line at a fraction of its length.
    Cut(usize, f64),
    /// Replace one character of the line.
    Char(usize, f64, char),
    /// Replace the value of a `key = value` line.
    Value(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let i = 0usize..200;
    prop_oneof![
        1 => i.clone().prop_map(Edit::Delete),
        1 => i.clone().prop_map(Edit::Duplicate),
        1 => (i.clone(), 0usize..200).prop_map(|(a, b)| Edit::Swap(a, b)),
        1 => (i.clone(), line()).prop_map(|(a, l)| Edit::Insert(a, l)),
        1 => (i.clone(), 0.0f64..1.0).prop_map(|(a, f)| Edit::Cut(a, f)),
        1 => (i.clone(), 0.0f64..1.0, any::<char>()).prop_map(|(a, f, c)| Edit::Char(a, f, c)),
        3 => (i, 0..VALUES.len()).prop_map(|(a, v)| Edit::Value(a, v)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for e in edits {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let n = lines.len();
        match e {
            Edit::Delete(a) => {
                lines.remove(a % n);
            }
            Edit::Duplicate(a) => {
                let l = lines[a % n].clone();
                lines.insert(a % n, l);
            }
            Edit::Swap(a, b) => lines.swap(a % n, b % n),
            Edit::Insert(a, l) => lines.insert(a % (n + 1), l.clone()),
            Edit::Cut(a, f) => {
                let l = &mut lines[a % n];
                let chars: Vec<char> = l.chars().collect();
                *l = chars[..(chars.len() as f64 * f) as usize].iter().collect();
            }
            Edit::Char(a, f, c) => {
                let l = &mut lines[a % n];
                let mut chars: Vec<char> = l.chars().collect();
                if !chars.is_empty() {
                    let k = ((chars.len() as f64 * f) as usize).min(chars.len() - 1);
                    chars[k] = *c;
                    *l = chars.into_iter().collect();
                }
            }
            Edit::Value(a, v) => {
                let l = &mut lines[a % n];
                if let Some((k, _)) = l.split_once('=') {
                    *l = format!("{k}= {}", VALUES[*v]);
                }
            }
        }
    }
    lines.join("\n") + "\n"
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in any::<String>()) {
        parse(&text)?;
    }

    #[test]
    fn printable_text_never_panics(text in "[ -~\n\t]{0,300}") {
        parse(&text)?;
    }

    #[test]
    fn toml_like_documents_never_panic(lines in proptest::collection::vec(line(), 0..40)) {
        parse(&(lines.join("\n") + "\n"))?;
    }

    #[test]
    fn mutated_thesis_scenarios_never_panic(
        which in 0..3usize,
        edits in proptest::collection::vec(edit(), 1..8),
    ) {
        let base = thesis(["thesis-ch5.toml", "thesis-ch6.toml", "thesis-ch7.toml"][which]);
        parse(&apply(&base, &edits))?;
    }

    #[test]
    fn truncated_thesis_scenarios_never_panic(which in 0..3usize, f in 0.0f64..1.0) {
        let base = thesis(["thesis-ch5.toml", "thesis-ch6.toml", "thesis-ch7.toml"][which]);
        let mut cut = (base.len() as f64 * f) as usize;
        while !base.is_char_boundary(cut) {
            cut -= 1;
        }
        parse(&base[..cut])?;
    }
}

#[test]
fn the_thesis_scenarios_parse() {
    for name in ["thesis-ch5.toml", "thesis-ch6.toml", "thesis-ch7.toml"] {
        Scenario::from_str(&thesis(name), Path::new(name)).unwrap();
    }
}
