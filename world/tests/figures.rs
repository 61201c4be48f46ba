//! What the figures show: latency histograms on log axes with captions
//! that fit their panel, and a snapshot legend that names only what the
//! snapshots show.

use std::path::{Path, PathBuf};
use std::process::Command;

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flock-figures-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_in_process(name: &str, seconds: f64, out: &Path, dir: &Path) {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name),
    )
    .unwrap()
    .replace("duration = 20.0", &format!("duration = {seconds:?}"));
    let scen = dir.join(name);
    std::fs::write(&scen, text).unwrap();
    let st = world()
        .args(["run", "--in-process", "--quiet"])
        .arg(&scen)
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success());
}

fn plot(out: &Path, times: &str) {
    let o = world()
        .arg("plot")
        .arg(out)
        .args(["--times", times])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The texts of an SVG file.
fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text().map(|t| t.trim().to_string()))
        .collect()
}

#[test]
fn latency_histograms_use_log_axes_and_short_captions() {
    let dir = tmp("latency");
    let out = dir.join("out");
    run_in_process("thesis-ch5.toml", 1.0, &out, &dir);
    // round trips spread log-uniformly over 10 µs … 1 ms, and one late
    // sample at 100 ms: on linear bins of (100 ms − 10 µs)/40 nearly all
    // fall into the first bin
    let mut csv = String::from("step,round_trip_us\n");
    for k in 0..1000 {
        let v = 10f64.powf(1.0 + 2.0 * k as f64 / 999.0);
        csv.push_str(&format!("{k},{v}\n"));
    }
    csv.push_str("1000,100000\n");
    std::fs::write(out.join("latency.csv"), csv).unwrap();
    plot(&out, "0,end");
    let svg = std::fs::read_to_string(out.join("figures/latency.svg")).unwrap();
    // the bars of the histogram (the per-step curve is red)
    let bars = svg.matches(r##"fill="#1F77B4""##).count();
    assert!(bars >= 15, "{bars} bars: the samples are lumped together");
    let t = texts(&svg);
    assert!(t.iter().any(|s| s == "round trip [µs], log scale"), "{t:?}");
    assert!(t.iter().any(|s| s == "count (log)"), "{t:?}");
    // x ticks over decades
    for tick in ["100", "1000", "10000"] {
        assert!(t.iter().any(|s| s == tick), "no tick {tick}: {t:?}");
    }
    // a caption fits a 620-pixel panel at 16 px (≈ 8 px a character)
    let stats = t
        .iter()
        .find(|s| s.starts_with("n = 1001"))
        .expect("stats line");
    assert!(stats.chars().count() <= 64, "{stats}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_snapshot_legend_names_an_obstacle_only_when_one_is_in_view() {
    let dir = tmp("legend");
    let out = dir.join("out");
    // thesis-ch7's obstacle (13, 10) is far from the flock at the start
    // and beside it at t = 5 s
    run_in_process("thesis-ch7.toml", 6.0, &out, &dir);
    plot(&out, "0,1");
    let svg = std::fs::read_to_string(out.join("figures/snapshots.svg")).unwrap();
    assert!(
        !texts(&svg).iter().any(|s| s == "obstacle"),
        "legend names an obstacle not drawn"
    );
    plot(&out, "0,5");
    let svg = std::fs::read_to_string(out.join("figures/snapshots.svg")).unwrap();
    assert!(
        texts(&svg).iter().any(|s| s == "obstacle"),
        "the obstacle at t = 5 s is not named"
    );
    std::fs::remove_dir_all(dir).ok();
}
