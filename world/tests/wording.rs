//! What `world run` and `world plot` print: no "from never", no clearance
//! without an obstacle, the figures after the summary and counted as
//! figures, a snapshot time outside the log said so.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flock-wording-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A shipped scenario cut to `seconds`, written into `dir`.
fn short(name: &str, seconds: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name),
    )
    .unwrap()
    .replace("duration = 20.0", &format!("duration = {seconds:?}"));
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run_plotted(scen: &Path, out: &Path) -> Output {
    let o = world()
        .args(["run", "--in-process", "--plot"])
        .arg(scen)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// `N figures (M files` → (N, M)
fn figure_count(text: &str) -> Option<(usize, usize)> {
    let i = text.find(" figures (")?;
    let n = text[..i].rsplit(' ').next()?.parse().ok()?;
    let rest = &text[i + " figures (".len()..];
    let m = rest.split(' ').next()?.parse().ok()?;
    Some((n, m))
}

#[test]
fn a_run_without_obstacles_or_consensus_says_so_plainly() {
    let dir = tmp("ch5");
    // 2 s: far from consensus (the flock agrees after about 14 s)
    let scen = short("thesis-ch5.toml", 2.0, &dir);
    let o = run_plotted(&scen, &dir.join("out"));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("all below 0.01: not reached"), "{out}");
    assert!(!out.contains("never"), "{out}");
    // no obstacle: no clearance, and no dash for a missing figure
    assert!(!out.contains("obstacle clearance"), "{out}");
    assert!(!out.contains('—'), "{out}");
    assert!(out.contains("min pair distance"), "{out}");
    // the figures come after the run's summary
    let summary_at = out.find("collisions:").expect("a summary");
    let figures_at = out.find("figures:").expect("a figures line");
    assert!(figures_at > summary_at, "{out}");
    let (n, m) = figure_count(&out[figures_at..]).expect("N figures (M files");
    assert!(n >= 4 && m == 2 * n, "{out}");
    // the default snapshot at 5 s, past this run's end, is no warning
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("warning"), "{err}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_run_with_an_obstacle_reports_its_clearance() {
    let dir = tmp("ch7");
    let scen = short("thesis-ch7.toml", 1.0, &dir);
    let o = world()
        .args(["run", "--in-process"])
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("min obstacle clearance "), "{out}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn world_plot_counts_figures_and_says_when_a_time_is_outside_the_log() {
    let dir = tmp("plot");
    let scen = short("thesis-ch5.toml", 1.0, &dir);
    let out = dir.join("out");
    let st = world()
        .args(["run", "--in-process", "--quiet"])
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let o = world()
        .arg("plot")
        .arg(&out)
        .args(["--times", "0,99"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    let (n, m) = figure_count(&said).expect("N figures (M files");
    let pngs = std::fs::read_dir(out.join("figures"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(n, pngs, "{said}");
    assert_eq!(m, 2 * pngs, "{said}");
    assert!(
        err.contains("snapshot time 99 s is outside the log (0 to 1 s): drew t = 1 s instead"),
        "{err}"
    );
    // a time inside the log: no warning
    let o = world()
        .arg("plot")
        .arg(&out)
        .args(["--times", "0,0.5,end"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(dir).ok();
}
