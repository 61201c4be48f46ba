//! Bad input gets a clear error and loses nothing (issue 7):
//! - broken scenario files, each refused naming the file, the line and the
//!   key, with exit code 2 and nothing run (a table of variants of the
//!   thesis scenarios, checked through the library and the `world` binary);
//! - any scenario the parser accepts runs one step without an unreported
//!   non-finite value (proptest);
//! - the command line: clap's errors, non-empty and unwritable output
//!   folders refused before anything runs, disconnected G(0);
//! - the divergence guard: a bound set in the scenario stops the run naming
//!   the robot, the quantity and the time, keeping valid output.

use flock::scenario::ScenarioError;
use flock::Scenario;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

fn scenario_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name),
    )
    .unwrap()
}

/// A fresh temporary folder, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-bad-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

// ---------------------------------------------------------------------------
// Editing scenario text, marking the line an error must name

/// Appended to the line the error must point at; the expected line number
/// is wherever it ends up in the generated text.
const HERE: &str = "# <-- HERE";

/// A scenario's text as lines, with its sections: `""` (the root),
/// `robot`, `network`, …, `robots#3` (the `[[robots]]` table of id 3),
/// `obstacles#0` (the first `[[obstacles]]`).
#[derive(Clone)]
struct Doc {
    lines: Vec<String>,
}

fn is_header(l: &str) -> bool {
    l.trim_start().starts_with('[')
}

impl Doc {
    fn new(text: &str) -> Self {
        Doc {
            lines: text.lines().map(str::to_string).collect(),
        }
    }
    fn ch5() -> Self {
        Doc::new(&scenario_text("thesis-ch5.toml"))
    }
    fn ch7() -> Self {
        Doc::new(&scenario_text("thesis-ch7.toml"))
    }
    fn text(&self) -> String {
        self.lines.join("\n") + "\n"
    }

    /// The name of the section that a header line opens.
    fn section_name(&self, h: usize) -> String {
        let l = self.lines[h].trim();
        if let Some(name) = l.strip_prefix("[[") {
            let name = name.trim_end_matches("]]").trim();
            let end = self.section_end(h + 1);
            if name == "robots" {
                for l in &self.lines[h + 1..end] {
                    if let Some(v) = l.trim().strip_prefix("id = ") {
                        return format!("robots#{}", v.trim());
                    }
                }
            }
            let k = self.lines[..h]
                .iter()
                .filter(|l| l.trim() == format!("[[{name}]]"))
                .count();
            format!("{name}#{k}")
        } else {
            l.trim_start_matches('[')
                .split(']')
                .next()
                .unwrap()
                .trim()
                .to_string()
        }
    }

    fn section_end(&self, from: usize) -> usize {
        (from..self.lines.len())
            .find(|&i| is_header(&self.lines[i]))
            .unwrap_or(self.lines.len())
    }

    /// (header line index or None for the root, first body line, end).
    fn section(&self, sec: &str) -> (Option<usize>, usize, usize) {
        if sec.is_empty() {
            return (None, 0, self.section_end(0));
        }
        let h = (0..self.lines.len())
            .find(|&i| is_header(&self.lines[i]) && self.section_name(i) == sec)
            .unwrap_or_else(|| panic!("no section {sec}"));
        (Some(h), h + 1, self.section_end(h + 1))
    }

    fn key_line(&self, sec: &str, key: &str) -> usize {
        let (_, a, b) = self.section(sec);
        (a..b)
            .find(|&i| {
                let l = self.lines[i].trim_start();
                l.strip_prefix(key)
                    .is_some_and(|r| r.trim_start().starts_with('='))
            })
            .unwrap_or_else(|| panic!("no key {key} in section {sec:?}"))
    }

    /// `key = value`, marked.
    fn set(mut self, sec: &str, key: &str, value: &str) -> Self {
        let i = self.key_line(sec, key);
        self.lines[i] = format!("{key} = {value}   {HERE}");
        self
    }
    /// `key = value`, unmarked (a change the error is not about).
    fn set_quiet(mut self, sec: &str, key: &str, value: &str) -> Self {
        let i = self.key_line(sec, key);
        self.lines[i] = format!("{key} = {value}");
        self
    }
    /// Marks an existing key's line.
    fn mark(mut self, sec: &str, key: &str) -> Self {
        let i = self.key_line(sec, key);
        self.lines[i] = format!("{}   {HERE}", self.lines[i]);
        self
    }
    /// Marks a section's header (line 1 for the root).
    fn mark_table(mut self, sec: &str) -> Self {
        let i = self.section(sec).0.unwrap_or(0);
        self.lines[i] = format!("{}   {HERE}", self.lines[i]);
        self
    }
    /// Removes a key; the mark goes to its table (line 1 for the root).
    fn remove(mut self, sec: &str, key: &str) -> Self {
        let h = self.section(sec).0.unwrap_or(0);
        let i = self.key_line(sec, key);
        self.lines.remove(i);
        self.lines[h] = format!("{}   {HERE}", self.lines[h]);
        self
    }
    /// Removes a key, unmarked.
    fn remove_quiet(mut self, sec: &str, key: &str) -> Self {
        let i = self.key_line(sec, key);
        self.lines.remove(i);
        self
    }
    /// Adds a marked line at the end of a section's keys.
    fn add(mut self, sec: &str, line: &str) -> Self {
        let (h, a, b) = self.section(sec);
        let last = (a..b)
            .rev()
            .find(|&i| {
                let l = self.lines[i].trim();
                !l.is_empty() && !l.starts_with('#')
            })
            .unwrap_or(h.unwrap_or(0));
        self.lines.insert(last + 1, format!("{line}   {HERE}"));
        self
    }
    /// Removes a whole section.
    fn remove_table(mut self, sec: &str) -> Self {
        let (h, _, b) = self.section(sec);
        self.lines.drain(h.unwrap()..b);
        self
    }
    /// Removes every `[[robots]]` table.
    fn without_robots(mut self) -> Self {
        while let Some(h) = (0..self.lines.len()).find(|&i| self.lines[i].trim() == "[[robots]]") {
            let b = self.section_end(h + 1);
            self.lines.drain(h..b);
        }
        self
    }
    /// Appends lines at the end (a new table, say); `marked` (0-based,
    /// within `lines`) gets the mark.
    fn append(mut self, lines: &[&str], marked: usize) -> Self {
        for (k, l) in lines.iter().enumerate() {
            if k == marked {
                self.lines.push(format!("{l}   {HERE}"));
            } else {
                self.lines.push(l.to_string());
            }
        }
        self
    }
}

struct Case {
    name: &'static str,
    text: String,
    key: &'static str,
    /// Words the message must hold.
    says: &'static str,
}

fn case(name: &'static str, doc: Doc, key: &'static str, says: &'static str) -> Case {
    Case {
        name,
        text: doc.text(),
        key,
        says,
    }
}

/// The broken scenario files: (what, text with the offending line marked,
/// the key the error must name, a word of the message).
fn cases() -> Vec<Case> {
    let ch5 = Doc::ch5;
    let ch7 = Doc::ch7;
    vec![
        // unknown keys
        case(
            "unknown top-level key",
            ch7().add("", "stepsize = 0.01"),
            "stepsize",
            "unknown key",
        ),
        case(
            "unknown key in [robot]",
            ch5()
                .set_quiet("robot", "m", "6.64")
                .add("robot", "mass = 6.64"),
            "robot.mass",
            "unknown key",
        ),
        case(
            "unknown key in a robot",
            ch5().add("robots#3", "vx = 1.0"),
            "robots[id=3].vx",
            "unknown key",
        ),
        case(
            "unknown key in [apf]",
            ch7().add("apf", "r_tt = 0.05"),
            "apf.r_tt",
            "unknown key",
        ),
        case(
            "unknown table",
            ch5().append(&["[flock]", "size = 10"], 0),
            "flock",
            "unknown key",
        ),
        case(
            "misspelt key in [network]",
            ch5()
                .remove_quiet("network", "epsilon")
                .add("network", "epsilonn = 0.2"),
            "network.epsilonn",
            "unknown key",
        ),
        // missing keys: the line of their table
        case(
            "missing R_s",
            ch5().remove("network", "R_s"),
            "network.R_s",
            "missing key",
        ),
        case(
            "missing gamma_v",
            ch7().remove("gains", "gamma_v"),
            "gains.gamma_v",
            "missing key",
        ),
        case(
            "missing robot id",
            ch5().remove("robots#3", "id"),
            "robots[2].id",
            "missing key",
        ),
        case(
            "missing robot position",
            ch5().remove("robots#3", "p"),
            "robots[id=3].p",
            "missing key",
        ),
        case(
            "missing duration",
            ch5().remove("", "duration"),
            "duration",
            "missing key",
        ),
        case(
            "missing [network]",
            ch5().remove_table("network").mark_table(""),
            "network",
            "missing key",
        ),
        case(
            "missing apf kind",
            ch7().remove("apf", "kind"),
            "apf.kind",
            "missing key",
        ),
        case(
            "missing obstacle radius",
            ch7().remove("obstacles#0", "radius"),
            "obstacles[0].radius",
            "missing key",
        ),
        case(
            "missing Q of APF-1",
            ch5().remove("apf", "Q"),
            "apf.Q",
            "needs Q",
        ),
        case(
            "missing heading",
            ch5().remove("robots#4", "theta"),
            "robots[id=4].theta",
            "missing heading",
        ),
        case(
            "missing [leader] for algorithm 3",
            ch7().remove_table("leader").mark("", "algorithm"),
            "leader",
            "needs a [leader]",
        ),
        // wrong types
        case(
            "heading is a string",
            ch5().set("robots#2", "theta", "\"up\""),
            "robots[id=2].theta",
            "invalid type",
        ),
        case(
            "mass is a boolean",
            ch5().set("robot", "m", "true"),
            "robot.m",
            "invalid type",
        ),
        case(
            "position of one coordinate",
            ch5().set("robots#3", "p", "[4.0]"),
            "robots[id=3].p",
            "invalid length",
        ),
        case(
            "unknown APF kind",
            ch5().set("apf", "kind", "\"apf3\""),
            "apf.kind",
            "unknown variant",
        ),
        case(
            "negative robot id",
            ch5().set("robots#3", "id", "-3"),
            "robots[2].id",
            "invalid value",
        ),
        case(
            "fractional seed",
            ch5().append(&["[random]", "seed = 1.5"], 1),
            "random.seed",
            "invalid type",
        ),
        case("not TOML", ch5().set("robot", "m", "= 6.64"), "robot.m", ""),
        // out of range
        case(
            "no robot (N = 0)",
            ch5().without_robots().add("", "robots = []"),
            "robots",
            "N = 0",
        ),
        case(
            "empty lattice (N = 0)",
            ch5()
                .without_robots()
                .append(&["[lattice]", "n = 0", "spacing = 1.0"], 1),
            "lattice.n",
            "at least one robot",
        ),
        case(
            "zero mass",
            ch5().set("robot", "m", "0.0"),
            "robot.m",
            "positive",
        ),
        case(
            "negative mass",
            ch7().set("robot", "m", "-6.64"),
            "robot.m",
            "positive",
        ),
        case(
            "negative inertia",
            ch5().set("robot", "I", "-0.06363"),
            "robot.I",
            "positive",
        ),
        case(
            "zero wheel inertia",
            ch5().set("robot", "I_w", "0"),
            "robot.I_w",
            "positive",
        ),
        case(
            "zero wheel radius",
            ch5().set("robot", "R", "0.0"),
            "robot.R",
            "positive",
        ),
        case(
            "negative half axle",
            ch5().set("robot", "L", "-0.2"),
            "robot.L",
            "positive",
        ),
        case(
            "body wider than R_s",
            ch7().set("robot", "L", "1.6"),
            "robot.L",
            "body diameter",
        ),
        case(
            "negative body radius",
            ch5().add("robot", "r_b = -0.2"),
            "robot.r_b",
            "positive",
        ),
        case(
            "negative obstacle radius",
            ch7().set("obstacles#0", "radius", "-0.4"),
            "obstacles[0].radius",
            "positive",
        ),
        // moving obstacles (issue 18)
        case(
            "non-finite obstacle speed",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"line\", theta = 0.0, v = nan }",
            ),
            "obstacles[0].path.v",
            "finite",
        ),
        case(
            "non-finite obstacle heading",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"line\", theta = inf, v = 1.0 }",
            ),
            "obstacles[0].path.theta",
            "finite",
        ),
        case(
            "non-finite circle rate",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"circle\", around = [13.0, 8.0], omega = inf }",
            ),
            "obstacles[0].path.omega",
            "finite",
        ),
        case(
            "circle about the obstacle's own centre",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"circle\", around = [13.0, 10.0], omega = 0.5 }",
            ),
            "obstacles[0].path.around",
            "radius 0",
        ),
        case(
            "circle centre beyond the bound",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"circle\", around = [1e12, 10.0], omega = 0.5 }",
            ),
            "obstacles[0].path.around",
            "beyond",
        ),
        case(
            "unknown path kind",
            ch7().add("obstacles#0", "path = { kind = \"spiral\", omega = 0.5 }"),
            "obstacles[0].path.kind",
            "spiral",
        ),
        case(
            "a line without its speed",
            ch7().add("obstacles#0", "path = { kind = \"line\", theta = 0.0 }"),
            "obstacles[0].path.v",
            "missing",
        ),
        case(
            "a circle's radius given (it follows from the centre)",
            ch7().add(
                "obstacles#0",
                "path = { kind = \"circle\", around = [13.0, 8.0], radius = 2.0, omega = 0.5 }",
            ),
            "obstacles[0].path",
            "radius",
        ),
        case(
            "zero R_s",
            ch5().set("network", "R_s", "0.0"),
            "network.R_s",
            "positive",
        ),
        case(
            "negative R_s",
            ch7().set("network", "R_s", "-3.0"),
            "network.R_s",
            "positive",
        ),
        case(
            "zero step",
            ch5().set("", "step", "0.0"),
            "step",
            "positive",
        ),
        case(
            "negative step",
            ch7().set("", "step", "-0.01"),
            "step",
            "positive",
        ),
        case(
            "duration not a whole number of steps",
            ch5().set("", "duration", "20.005"),
            "duration",
            "whole number of steps",
        ),
        case(
            "hysteresis = R_s",
            ch5().set("links", "hysteresis", "3.0"),
            "links.hysteresis",
            "Δ",
        ),
        case(
            "hysteresis > R_s",
            ch7().set("links", "hysteresis", "4.5"),
            "links.hysteresis",
            "Δ",
        ),
        case(
            "negative hysteresis",
            ch5().set("links", "hysteresis", "-0.3"),
            "links.hysteresis",
            "Δ",
        ),
        case(
            "r_t ≥ R_s",
            ch5().set("apf", "r_t", "3.5"),
            "apf.r_t",
            "2L + r_t",
        ),
        case(
            "2L + r_t ≥ R_s",
            ch5().set("apf", "r_t", "2.6"),
            "apf.r_t",
            "2L + r_t",
        ),
        case(
            "r_t with APF-2",
            ch7().add("apf", "r_t = 0.05"),
            "apf.r_t",
            "APF-1",
        ),
        case(
            "zero epsilon",
            ch5().set("network", "epsilon", "0.0"),
            "network.epsilon",
            "positive",
        ),
        case(
            "negative epsilon",
            ch7().set("network", "epsilon", "-0.2"),
            "network.epsilon",
            "positive",
        ),
        case(
            "negative gain",
            ch5().set("gains", "gamma_v", "-2.0"),
            "gains.gamma_v",
            "≥ 0",
        ),
        case(
            "zero speed bound",
            ch5().set("guard", "max_speed", "0.0"),
            "guard.max_speed",
            "positive",
        ),
        case(
            "duplicate robot id",
            ch5().set("robots#4", "id", "3"),
            "robots[3].id",
            "appears twice",
        ),
        case(
            "robot id 0",
            ch5().set("robots#1", "id", "0"),
            "robots[id=0].id",
            "start at 1",
        ),
        case(
            "duplicate position",
            ch5().set("robots#7", "p", "[3.5, 3.5]"),
            "robots[id=7].p",
            "same position",
        ),
        case(
            "overlapping robots",
            ch5().set("robots#7", "p", "[3.6, 3.55]"),
            "robots[id=7].p",
            "collision at t = 0",
        ),
        case(
            "overlap named by the higher id",
            ch5().set("robots#2", "p", "[1.2, 0.1]"),
            "robots[id=2].p",
            "collision at t = 0",
        ),
        case(
            "robot inside an obstacle",
            ch7().set("robots#10", "p", "[13.0, 10.1]"),
            "robots[id=10].p",
            "inside obstacle",
        ),
        case(
            "robot touching an obstacle",
            ch7().set("robots#10", "p", "[13.5, 10.0]"),
            "robots[id=10].p",
            "touching obstacle",
        ),
        case(
            "initial speed beyond the guard",
            ch5().add("robots#5", "v = 150.0"),
            "robots[id=5].v",
            "max_speed",
        ),
        case(
            "leader on top of a robot",
            ch7().set("leader", "p", "[3.0, 0.5]"),
            "leader.p",
            "from robot 2, closer than 2 r_b",
        ),
        case(
            "three coordinates",
            ch5().set("robots#7", "p", "[3.5, 3.5, 1.0]"),
            "robots[id=7].p",
            "invalid length 3, expected an array of length 2",
        ),
        case(
            "obstacle centre with three coordinates",
            ch7().set("obstacles#0", "centre", "[13.0, 10.0, 0.0]"),
            "obstacles[0].centre",
            "invalid length 3",
        ),
        case(
            "leader faster than the guard",
            ch7().set("leader", "v", "250.0"),
            "leader.v",
            "max_speed",
        ),
        case(
            "leader for algorithm 1",
            ch5().append(
                &[
                    "[leader]",
                    "p = [0.0, 0.0]",
                    "theta = 0.0",
                    "v = 1.0",
                    "omega = 0.0",
                ],
                0,
            ),
            "leader",
            "has no leader",
        ),
        case(
            "robot far beyond the plane",
            ch5().set("robots#9", "p", "[1e12, 0.0]"),
            "robots[id=9].p",
            "beyond",
        ),
        // non-finite numbers
        case("NaN mass", ch5().set("robot", "m", "nan"), "robot.m", "NaN"),
        case(
            "infinite R_s",
            ch7().set("network", "R_s", "inf"),
            "network.R_s",
            "inf",
        ),
        case(
            "NaN epsilon",
            ch5().set("network", "epsilon", "nan"),
            "network.epsilon",
            "NaN",
        ),
        case(
            "infinite duration",
            ch5().set("", "duration", "inf"),
            "duration",
            "inf",
        ),
        case("NaN step", ch5().set("", "step", "nan"), "step", "NaN"),
        case(
            "NaN hysteresis",
            ch5().set("links", "hysteresis", "nan"),
            "links.hysteresis",
            "NaN",
        ),
        case("NaN Q", ch5().set("apf", "Q", "nan"), "apf.Q", "NaN"),
        case(
            "NaN position",
            ch5().set("robots#3", "p", "[nan, 1.0]"),
            "robots[id=3].p",
            "NaN",
        ),
        case(
            "infinite heading",
            ch5().set("robots#2", "theta", "-inf"),
            "robots[id=2].theta",
            "non-finite",
        ),
        case(
            "NaN initial yaw rate",
            ch5().add("robots#6", "omega = nan"),
            "robots[id=6].omega",
            "NaN",
        ),
        case(
            "infinite leader speed",
            ch7().set("leader", "v", "-inf"),
            "leader.v",
            "inf",
        ),
        case(
            "NaN leader position",
            ch7().set("leader", "p", "[3.5, nan]"),
            "leader.p",
            "NaN",
        ),
        case(
            "infinite obstacle centre",
            ch7().set("obstacles#0", "centre", "[inf, 10.0]"),
            "obstacles[0].centre",
            "inf",
        ),
        case(
            "NaN gain",
            ch7().set("gains", "gamma_rt", "nan"),
            "gains.gamma_rt",
            "NaN",
        ),
        case(
            "infinite yaw-rate bound",
            ch5().set("guard", "max_yaw_rate", "inf"),
            "guard.max_yaw_rate",
            "inf",
        ),
    ]
}

/// The line carrying the mark, 1-based.
fn marked_line(text: &str) -> usize {
    let lines: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.contains(HERE))
        .map(|(i, _)| i + 1)
        .collect();
    assert_eq!(lines.len(), 1, "exactly one marked line:\n{text}");
    lines[0]
}

#[test]
fn broken_scenarios_are_refused_naming_the_key_and_the_line() {
    let cases = cases();
    assert!(cases.len() >= 25);
    let mut failures = Vec::new();
    for c in &cases {
        let line = marked_line(&c.text);
        let path = Path::new("bad.toml");
        let e = match Scenario::from_str(&c.text, path) {
            Ok(_) => {
                failures.push(format!("{}: accepted", c.name));
                continue;
            }
            Err(e) => e,
        };
        let (got_line, got_key) = match &e {
            ScenarioError::Parse { line, key, .. } => (Some(*line), key.clone()),
            ScenarioError::Invalid { line, key, .. } => (*line, Some(key.clone())),
            ScenarioError::Io { .. } => (None, None),
        };
        let msg = e.to_string();
        println!("{}: {msg}", c.name);
        if got_key.as_deref() != Some(c.key) || got_line != Some(line) {
            failures.push(format!(
                "{}: expected `{}` at line {line}, got {got_key:?} at {got_line:?}: {msg}",
                c.name, c.key
            ));
            continue;
        }
        if !msg.starts_with(&format!("bad.toml:{line}:")) || !msg.contains(&format!("`{}`", c.key))
        {
            failures.push(format!(
                "{}: message does not name file, line and key: {msg}",
                c.name
            ));
        }
        if !msg.contains(c.says) {
            failures.push(format!("{}: message lacks {:?}: {msg}", c.name, c.says));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn the_world_binary_refuses_every_broken_scenario_with_exit_2_and_runs_nothing() {
    let tmp = Tmp::new("e2e");
    for (k, c) in cases().iter().enumerate() {
        let line = marked_line(&c.text);
        let file = tmp.0.join(format!("bad-{k}.toml"));
        std::fs::write(&file, &c.text).unwrap();
        let out = tmp.0.join(format!("out-{k}"));
        let o = world()
            .args(["run", "--in-process"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", c.name);
        assert!(
            err.contains(&format!("{}:{line}:", file.display()))
                && err.contains(&format!("`{}`", c.key)),
            "{}: {err}",
            c.name
        );
        assert!(!out.exists(), "{}: an output folder was made", c.name);
    }
    // the same before a multi-process run: refused before any process,
    // shared memory or registry entry
    let c = &cases()[0];
    let file = tmp.0.join("bad-mp.toml");
    std::fs::write(&file, &c.text).unwrap();
    let run = format!("badinput{}", std::process::id());
    let out = tmp.0.join("out-mp");
    let t = Instant::now();
    let o = world()
        .args([
            "run",
            "--mode",
            "lockstep",
            "--run",
            &run,
            "--startup-timeout",
            "30",
        ])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(t.elapsed() < Duration::from_secs(10));
    assert!(!out.exists());
    let r = flock_transport::RunName::new(&run).unwrap();
    assert!(!flock_transport::registry::run_dir(&r)
        .join("world.json")
        .exists());
    assert!(flock_transport::cleanup::leftovers(&r).is_empty());
}

#[test]
fn a_missing_scenario_file_is_bad_input() {
    let tmp = Tmp::new("nofile");
    let o = world()
        .args(["run", "--in-process"])
        .arg(tmp.0.join("nowhere.toml"))
        .arg("--out")
        .arg(tmp.0.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("cannot read scenario file"),
        "{}",
        stderr(&o)
    );
    assert!(!tmp.0.join("out").exists());
}

// ---------------------------------------------------------------------------
// Any accepted scenario runs one step without an unreported non-finite value

mod one_step {
    use super::*;
    use flock::control::torque;
    use flock::model::Torque;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, TestCaseError, TestRunner};
    use world::engine::World;
    use world::observe::Observer;

    /// Values a mutated key may take.
    const POOL: &[&str] = &[
        "0",
        "0.0",
        "-0.0",
        "-1",
        "1",
        "3",
        "100",
        "4294967296",
        "0.5",
        "-2.5",
        "1e-300",
        "1e300",
        "1e9",
        "-1e9",
        "1.7976931348623157e308",
        "5e-324",
        "nan",
        "-nan",
        "inf",
        "-inf",
        "\"x\"",
        "true",
        "[1.0, 2.0]",
        "[0.0, 0.0]",
        "[]",
        "[nan, 0.0]",
        "2.4",
        "0.01",
        "0.001",
        "20000.0",
        "1e-9",
        "6.0",
    ];

    /// A number near the original one.
    fn near(v: f64, f: f64, add: f64) -> String {
        let x = v * f + add;
        if x.is_finite() {
            format!("{x:?}")
        } else {
            "nan".into()
        }
    }

    /// The text of a valid scenario with some values changed: each
    /// `key = value` line picked is given a value from [`POOL`] or a
    /// nearby number (array elements too).
    fn mutated(base: &'static str) -> impl Strategy<Value = String> {
        let lines: Vec<String> = base.lines().map(str::to_string).collect();
        let n = lines.len();
        proptest::collection::vec((0..n, 0..POOL.len() + 3, -3.0f64..3.0, -2.0f64..2.0), 1..6)
            .prop_map(move |edits| {
                let mut lines = lines.clone();
                for (i, pick, f, add) in edits {
                    let Some((k, v)) = lines[i].split_once('=') else {
                        continue;
                    };
                    if lines[i].trim_start().starts_with('#') {
                        continue;
                    }
                    let v = v.split('#').next().unwrap().trim();
                    let new = if pick < POOL.len() {
                        POOL[pick].to_string()
                    } else if let Ok(x) = v.parse::<f64>() {
                        near(x, f, if pick == POOL.len() { 0.0 } else { add })
                    } else if let Some(inner) =
                        v.strip_prefix('[').and_then(|r| r.strip_suffix(']'))
                    {
                        let xs: Vec<String> = inner
                            .split(',')
                            .map(|x| {
                                x.trim()
                                    .parse::<f64>()
                                    .map_or(x.to_string(), |x| near(x, 1.0, add * f))
                            })
                            .collect();
                        format!("[{}]", xs.join(", "))
                    } else {
                        continue;
                    };
                    lines[i] = format!("{k}= {new}");
                }
                lines.join("\n") + "\n"
            })
    }

    /// Runs one step of an accepted scenario; a reported divergence is a
    /// clean stop, an unreported non-finite value a failure. Returns
    /// whether it was accepted.
    fn one_step(text: &str) -> Result<(bool, bool), TestCaseError> {
        let Ok(sc) = Scenario::from_str(text, Path::new("mutant.toml")) else {
            return Ok((false, false));
        };
        let mut w = World::new(sc);
        let mut obs = Observer::new(&w, "test");
        let cd = 2.0 * w.scenario.params.body_radius();
        w.sense(|i, j, d| obs.pair(i, j, d, cd));
        let torques: Vec<Torque> = (0..w.n())
            .map(|i| torque(&w.scenario.law, &w.view(i)))
            .collect();
        if w.check_torques(&torques).is_some() {
            return Ok((true, true)); // reported: a clean stop
        }
        prop_assert!(torques.iter().all(|t| t[0].is_finite() && t[1].is_finite()));
        let _ = obs.observe(&w);
        if let Some(l) = w.leader {
            prop_assert!(
                l.p[0].is_finite() && l.p[1].is_finite() && l.theta.is_finite() && l.v.is_finite(),
                "leader {l:?}"
            );
        }
        match w.integrate(&torques) {
            Err(_) => Ok((true, true)),
            Ok(()) => {
                for (i, s) in w.robots.iter().enumerate() {
                    prop_assert!(s.is_finite(), "robot {i}: {s:?} after one step\n{text}");
                }
                w.sense(|_, _, _| {});
                let _ = obs.observe(&w);
                Ok((true, false))
            }
        }
    }

    fn check(base: &'static str, cases: u32) {
        let mut runner = TestRunner::new(Config {
            cases,
            failure_persistence: None,
            ..Config::default()
        });
        let accepted = std::cell::Cell::new(0u32);
        runner
            .run(&mutated(base), |text| {
                let (ok, _) = one_step(&text)?;
                accepted.set(accepted.get() + ok as u32);
                Ok(())
            })
            .unwrap();
        // the mutations must leave enough scenarios valid to mean something
        assert!(
            accepted.get() >= cases / 10,
            "only {} of {cases} mutants accepted",
            accepted.get()
        );
    }

    fn leak(s: String) -> &'static str {
        Box::leak(s.into_boxed_str())
    }

    #[test]
    fn any_accepted_mutant_of_ch5_runs_one_step_finite() {
        check(leak(scenario_text("thesis-ch5.toml")), 500);
    }

    #[test]
    fn any_accepted_mutant_of_ch7_runs_one_step_finite() {
        check(leak(scenario_text("thesis-ch7.toml")), 500);
    }

    #[test]
    fn any_accepted_mutant_of_a_generated_lattice_runs_one_step_finite() {
        let text = world::generate::lattice_toml(&world::generate::LatticeOptions {
            n: 30,
            spacing: 2.4,
            jitter: 0.1,
            seed: 7,
            algorithm: flock::control::Algorithm::Obstacle,
            obstacles: 2,
            duration: 1.0,
            name: None,
        });
        check(leak(text), 300);
    }

    #[test]
    fn any_accepted_mutant_of_ch6_runs_one_step_finite() {
        check(leak(scenario_text("thesis-ch6.toml")), 300);
    }
}

// ---------------------------------------------------------------------------
// The command line

fn short_ch5(dir: &Path) -> PathBuf {
    let f = dir.join("short.toml");
    std::fs::write(
        &f,
        scenario_text("thesis-ch5.toml").replace("duration = 20.0", "duration = 0.2"),
    )
    .unwrap();
    f
}

#[test]
fn clap_refuses_unknown_flags_and_wrong_values() {
    let tmp = Tmp::new("clap");
    let scen = short_ch5(&tmp.0);
    let out = tmp.0.join("out");
    for (args, says) in [
        (vec!["--bogus"], "unexpected argument '--bogus'"),
        (vec!["--mode", "fast"], "invalid value 'fast' for '--mode"),
        (
            vec!["--log-every", "ten"],
            "invalid value 'ten' for '--log-every",
        ),
        (
            vec!["--log-format", "xml"],
            "invalid value 'xml' for '--log-format",
        ),
        (vec!["--lost", "explode"], "is not a policy"),
        (vec!["--window", "0"], "a window is `all` or a count"),
        (
            vec!["--log-every", "0"],
            "invalid value '0' for '--log-every",
        ),
        (
            vec!["--mode", "lockstep", "--startup-timeout", "nan"],
            "seconds must be a finite number",
        ),
        (
            vec!["--mode", "realtime", "--margin-ms=-1"],
            "milliseconds must be a finite number",
        ),
        (
            vec!["--mode", "lockstep", "--run", "bad/name"],
            "invalid run name",
        ),
        (
            vec!["--window", "many"],
            "invalid value 'many' for '--window",
        ),
        (vec!["--startup-timeout", "soon"], "invalid value 'soon'"),
        (
            vec!["--in-process", "--mode", "lockstep"],
            "cannot be used with",
        ),
    ] {
        let o = world()
            .arg("run")
            .arg(&scen)
            .arg("--out")
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?} ran");
    }
    // a missing --out, an unknown subcommand
    let o = world().arg("run").arg(&scen).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    let o = world().arg("fly").output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unrecognized subcommand 'fly'"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_non_empty_output_folder_is_refused_unless_forced() {
    let tmp = Tmp::new("nonempty");
    let scen = short_ch5(&tmp.0);
    let out = tmp.0.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("precious.txt"), "keep me").unwrap();
    let run = |force: bool| {
        let mut c = world();
        c.args(["run", "--in-process", "-q"])
            .arg(&scen)
            .arg("--out")
            .arg(&out);
        if force {
            c.arg("--force");
        }
        c.output().unwrap()
    };
    let o = run(false);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("is not empty") && stderr(&o).contains("--force"),
        "{}",
        stderr(&o)
    );
    // nothing touched, nothing written
    assert_eq!(
        std::fs::read_to_string(out.join("precious.txt")).unwrap(),
        "keep me"
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
    // an empty folder is fine without --force, a non-empty one with it
    let o = run(true);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("summary.json").exists());
    let empty = tmp.0.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = world()
        .args(["run", "--in-process", "-q"])
        .arg(&scen)
        .arg("--out")
        .arg(&empty)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn unwritable_output_is_reported_before_the_run_starts() {
    let tmp = Tmp::new("unwritable");
    let scen = short_ch5(&tmp.0);
    // a regular file where a folder is needed: even root cannot create
    // anything below it
    let file = tmp.0.join("a-file");
    std::fs::write(&file, "x").unwrap();
    for (out, says) in [
        (file.join("out"), "cannot create output folder"),
        (file.clone(), "exists and is not a folder"),
    ] {
        // in-process …
        let o = world()
            .args(["run", "--in-process"])
            .arg(&scen)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert!(!stderr(&o).contains("completed"));
        // … and multi-process: refused at once, not after waiting for the
        // agents, and nothing is left in shared memory or the registry
        let run = format!("unwritable{}", std::process::id());
        let t = Instant::now();
        let o = world()
            .args([
                "run",
                "--mode",
                "lockstep",
                "--run",
                &run,
                "--startup-timeout",
                "30",
            ])
            .arg(&scen)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "it waited for the agents"
        );
        let r = flock_transport::RunName::new(&run).unwrap();
        assert!(!flock_transport::registry::run_dir(&r)
            .join("world.json")
            .exists());
        assert!(flock_transport::cleanup::leftovers(&r).is_empty());
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

#[test]
fn a_disconnected_initial_graph_is_refused_unless_allowed() {
    let tmp = Tmp::new("g0");
    for (name, text, says) in [
        (
            "far.toml",
            scenario_text("thesis-ch5.toml")
                .replace("p = [5.0, 2.5]", "p = [50.0, 2.5]")
                .replace("duration = 20.0", "duration = 0.1"),
            "2 components",
        ),
        (
            "lonely-leader.toml",
            scenario_text("thesis-ch7.toml")
                .replace("p = [3.5, 2.5]", "p = [-30.0, -30.0]")
                .replace("duration = 20.0", "duration = 0.1"),
            "leader",
        ),
    ] {
        let file = tmp.0.join(name);
        std::fs::write(&file, text).unwrap();
        let out = tmp.0.join(format!("out-{name}"));
        let o = world()
            .args(["run", "--in-process"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains(says) && err.contains("--allow-disconnected") && err.contains(name),
            "{err}"
        );
        assert!(!out.exists());
        let o = world()
            .args(["run", "--in-process", "-q", "--allow-disconnected"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("warning") && stderr(&o).contains(says),
            "{}",
            stderr(&o)
        );
    }
}

// ---------------------------------------------------------------------------
// The divergence guard

/// Every CSV file of a run folder parses, every row as long as the header.
fn all_csv_parse(dir: &Path) -> Vec<(String, Vec<csv::StringRecord>)> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "csv") {
            let mut rd = csv::Reader::from_path(&p).unwrap();
            let h = rd.headers().unwrap().clone();
            let rows: Vec<csv::StringRecord> = rd
                .records()
                .map(|r| r.unwrap_or_else(|e| panic!("{}: {e}", p.display())))
                .collect();
            assert!(rows.iter().all(|r| r.len() == h.len()), "{}", p.display());
            files.push((p.file_name().unwrap().to_string_lossy().into_owned(), rows));
        }
    }
    files
}

#[test]
fn a_bound_set_in_the_scenario_stops_the_run_naming_robot_quantity_and_time() {
    let tmp = Tmp::new("guard");
    for (bound, value, quantity) in [
        ("max_speed", "6.9", "speed |v| [m/s]"),
        ("max_yaw_rate", "15.0", "yaw rate |ω| [rad/s]"),
    ] {
        let text = scenario_text("thesis-ch5.toml")
            .replace(&format!("{bound} = 100.0"), &format!("{bound} = {value}"));
        let file = tmp.0.join(format!("{bound}.toml"));
        std::fs::write(&file, text).unwrap();
        let out = tmp.0.join(format!("out-{bound}"));
        let o = world()
            .args(["run", "--in-process", "-q"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{err}");
        // "diverged at t = 1.23 s (robot 7): speed |v| [m/s] = 0.30… exceeds the bound 0.3"
        let at = err
            .find("diverged at t = ")
            .unwrap_or_else(|| panic!("{err}"));
        let rest = &err[at + "diverged at t = ".len()..];
        let t: f64 = rest.split(' ').next().unwrap().parse().unwrap();
        let robot: u32 = rest
            .split("(robot ")
            .nth(1)
            .and_then(|r| r.split(')').next())
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("{err}"));
        assert!(rest.contains(&format!("{quantity} = ")), "{err}");
        assert!(
            rest.contains(&format!(
                "exceeds the bound {}",
                value.parse::<f64>().unwrap()
            )),
            "{err}"
        );
        assert!(err.contains("is kept in"), "{err}");
        // the summary says the same, and is valid JSON
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["completed"], false);
        assert_eq!(s["diverged"]["robot"], robot);
        assert_eq!(s["diverged"]["quantity"], quantity);
        assert!((s["diverged"]["t"].as_f64().unwrap() - t).abs() < 1e-9);
        let steps = s["steps_logged"].as_u64().unwrap();
        assert!(steps > 1 && t > 0.0 && t < 20.0);
        // every file parses; the log holds every step before the divergence
        let files = all_csv_parse(&out);
        let traj = &files.iter().find(|(n, _)| n == "trajectory.csv").unwrap().1;
        let metrics = &files.iter().find(|(n, _)| n == "metrics.csv").unwrap().1;
        assert_eq!(traj.len() as u64, 10 * steps);
        assert_eq!(metrics.len() as u64, steps);
        for (k, step) in traj.chunks(10).enumerate() {
            for (i, r) in step.iter().enumerate() {
                let tk: f64 = r[0].parse().unwrap();
                assert!((tk - k as f64 * 0.01).abs() < 1e-9);
                assert_eq!(&r[1], (i + 1).to_string().as_str());
                for f in 2..9 {
                    assert!(r[f].parse::<f64>().unwrap().is_finite());
                }
            }
        }
        let last_t: f64 = traj.last().unwrap()[0].parse().unwrap();
        assert!(
            (t - last_t - 0.01).abs() < 1e-9,
            "diverged at {t}, last logged {last_t}"
        );
        assert!((s["t_end"].as_f64().unwrap() - last_t).abs() < 1e-9);
    }
}
