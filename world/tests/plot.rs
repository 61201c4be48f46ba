//! The figures of a run (`world::plot`): made from a real in-process run of
//! the chapter-7 scenario, checked as files (PNG decodes, SVG parses and
//! carries its labels), and refused with a named file when the run's
//! folder is damaged.

use std::path::{Path, PathBuf};
use world::output::{LogOptions, RunOutput, TrajectoryFormat};
use world::plot::{parse_times, plot_run, PlotError, PlotOptions, SnapshotTime};
use world::{engine::World, run, InProcess};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// A fresh folder for one test, removed when dropped (kept when
/// `FLOCK_KEEP_PLOTS` is set, to look at the figures).
struct TmpDir(PathBuf);

impl TmpDir {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-plot-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TmpDir(d)
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if std::env::var_os("FLOCK_KEEP_PLOTS").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Runs the chapter-7 scenario (for `duration` seconds) into a fresh
/// folder; `with_scenario` also copies the scenario there as
/// `scenario.toml`, as runs do.
fn run_ch7(
    tag: &str,
    duration: Option<f64>,
    format: TrajectoryFormat,
    with_scenario: bool,
) -> TmpDir {
    let path = scenario_path("thesis-ch7.toml");
    let mut text = std::fs::read_to_string(&path).unwrap();
    if let Some(d) = duration {
        text = text.replace("duration = 20.0", &format!("duration = {d}"));
    }
    let sc = flock::Scenario::from_str(&text, &path).unwrap();
    let dir = TmpDir::new(tag);
    if with_scenario {
        std::fs::write(dir.0.join("scenario.toml"), &text).unwrap();
    }
    let w = World::new(sc);
    let opts = LogOptions { format, every: 1 };
    let mut out = RunOutput::create(&dir.0, &w, opts).unwrap();
    let o = run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    assert!(o.summary.completed);
    dir
}

/// Every text node of an SVG file (which must parse as XML).
fn svg_texts(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not XML: {e}", path.display()));
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.is_text())
        .filter_map(|n| n.text())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Decodes a PNG; checks its size, that it is not blank, and that its title
/// band has dark pixels (the text rendered with the embedded font).
fn check_png(path: &Path) -> (u32, u32) {
    let f = std::fs::File::open(path).unwrap();
    let mut r = png::Decoder::new(std::io::BufReader::new(f))
        .read_info()
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()));
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width, info.height);
    assert!(
        (800..=4000).contains(&w) && (400..=4000).contains(&h),
        "{}: {w}×{h}",
        path.display()
    );
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let px = |x: u32, y: u32| {
        let i = ((y * w + x) * 3) as usize;
        [buf[i], buf[i + 1], buf[i + 2]]
    };
    let mut ink = 0usize;
    for y in 0..h {
        for x in 0..w {
            if px(x, y) != [255, 255, 255] {
                ink += 1;
            }
        }
    }
    assert!(
        ink > (w * h) as usize / 100,
        "{} is nearly blank",
        path.display()
    );
    let mut dark_title = 0;
    for y in 0..36 {
        for x in 0..w {
            if px(x, y).iter().all(|&c| c < 100) {
                dark_title += 1;
            }
        }
    }
    assert!(
        dark_title > 200,
        "{}: no title text drawn ({dark_title} dark pixels)",
        path.display()
    );
    (w, h)
}

const FIGURES: [&str; 5] = [
    "consensus",
    "snapshots",
    "trajectories",
    "connectivity",
    "distances",
];

#[test]
fn figures_of_the_chapter_7_run() {
    let dir = run_ch7("ch7", None, TrajectoryFormat::Csv, true);
    let files = plot_run(&dir.0, &PlotOptions::default()).unwrap();
    let figs = dir.0.join("figures");
    let mut want: Vec<PathBuf> = FIGURES
        .iter()
        .flat_map(|f| [figs.join(format!("{f}.svg")), figs.join(format!("{f}.png"))])
        .collect();
    let mut got = files.clone();
    want.sort();
    got.sort();
    assert_eq!(got, want, "no latency.csv: no latency figure");
    for f in &files {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len > 1000, "{} has {len} bytes", f.display());
        if f.extension().unwrap() == "png" {
            check_png(f);
        }
    }

    let consensus = svg_texts(&figs.join("consensus.svg"));
    for label in [
        "t [s]",
        "v [m/s]",
        "ω [rad/s]",
        "θ [rad]",
        "robot 1",
        "robot 10",
        "virtual leader",
        "thesis-ch7",
    ] {
        assert!(consensus.contains(label), "consensus.svg lacks `{label}`");
    }
    // the markers stand at the run's own consensus times (summary.json),
    // reached before the end of the 20 s run
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.0.join("summary.json")).unwrap())
            .unwrap();
    for (key, label) in [
        ("consensus_time", "flock consensus"),
        ("leader_consensus_time", "leader consensus"),
    ] {
        let t = summary[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no {key} in {summary}"));
        assert!(t > 0.0 && t < 20.0, "{key} {t} s: not before the end");
        let want = format!("{label} {t:.2} s");
        assert!(consensus.contains(&want), "no `{want}` in {consensus}");
    }
    let snaps = svg_texts(&figs.join("snapshots.svg"));
    for label in [
        "x [m]",
        "y [m]",
        "t = 0.00 s",
        "t = 1.00 s",
        "t = 5.00 s",
        "t = 20.00 s (end)",
        "sensing disc R_s = 3 m",
        "obstacle",
        "leader",
    ] {
        assert!(snaps.contains(label), "snapshots.svg lacks `{label}`");
    }
    let traj = svg_texts(&figs.join("trajectories.svg"));
    for label in [
        "x [m]",
        "y [m]",
        "start",
        "end, with heading",
        "virtual leader",
        "obstacle",
    ] {
        assert!(traj.contains(label), "trajectories.svg lacks `{label}`");
    }
    let conn = svg_texts(&figs.join("connectivity.svg"));
    for label in ["t [s]", "C(t)", "R(t) [m]", "min 1.000"] {
        assert!(conn.contains(label), "connectivity.svg lacks `{label}`");
    }
    let dist = svg_texts(&figs.join("distances.svg"));
    for label in [
        "t [s]",
        "distance [m]",
        "clearance [m]",
        "collision: 2 r_b = 0.40 m",
        "collision: r_b = 0.20 m",
        "(0 collisions)",
    ] {
        assert!(dist.contains(label), "distances.svg lacks `{label}`");
    }
}

#[test]
fn latency_is_plotted_when_the_run_has_it_and_the_log_may_be_binary() {
    // trajectory.bin only: plot_run exports it first
    let dir = run_ch7("latency", Some(1.0), TrajectoryFormat::Bincode, false);
    assert!(!dir.0.join("trajectory.csv").exists());
    let mut csv = String::from("step,round_trip_us,sense_us,note\n");
    for k in 0..500u32 {
        let rt = 80.0 + f64::from(k % 17) * 3.5 + if k % 97 == 0 { 400.0 } else { 0.0 };
        csv.push_str(&format!("{k},{rt},{},x\n", rt * 0.4));
    }
    csv.push_str("500,,,\n"); // an empty row is left out, not an error
    std::fs::write(dir.0.join("latency.csv"), csv).unwrap();
    let opts = PlotOptions {
        scenario: Some(scenario_path("thesis-ch7.toml")),
        times: parse_times("0,0.5,end").unwrap(),
        ..PlotOptions::default()
    };
    let files = plot_run(&dir.0, &opts).unwrap();
    assert!(dir.0.join("trajectory.csv").exists());
    let figs = dir.0.join("figures");
    assert!(files.contains(&figs.join("latency.png")));
    check_png(&figs.join("latency.png"));
    let lat = svg_texts(&figs.join("latency.svg"));
    for label in ["round trip [µs]", "sense [µs]", "count", "step"] {
        assert!(lat.contains(label), "latency.svg lacks `{label}`:\n{lat}");
    }
    let snaps = svg_texts(&figs.join("snapshots.svg"));
    assert!(
        snaps.contains("t = 0.50 s") && snaps.contains("t = 1.00 s (end)"),
        "{snaps}"
    );
}

#[test]
fn the_step_timing_of_a_multi_process_run_is_plotted_as_latency() {
    let dir = run_ch7("steps", Some(0.2), TrajectoryFormat::Csv, true);
    let mut csv = String::from("step,start_late_us,wait_us,answered,missed,lost\n");
    for k in 0..21u32 {
        csv.push_str(&format!(
            "{k},,{},10,0,0\n",
            150.0 + f64::from(k % 5) * 20.0
        ));
    }
    std::fs::write(dir.0.join("steps.csv"), csv).unwrap();
    let files = plot_run(&dir.0, &PlotOptions::default()).unwrap();
    assert_eq!(files.len(), 2 * FIGURES.len() + 2);
    check_png(&dir.0.join("figures/latency.png"));
    let lat = svg_texts(&dir.0.join("figures/latency.svg"));
    assert!(
        lat.contains("wait [µs]") && lat.contains("wait per step"),
        "{lat}"
    );
    assert!(
        !lat.contains("start late"),
        "an empty column is no histogram:\n{lat}"
    );
}

#[test]
fn a_damaged_latency_file_is_an_error_naming_it_and_an_empty_one_is_skipped() {
    let dir = run_ch7("latency-other", Some(0.2), TrajectoryFormat::Csv, true);
    let lat = dir.0.join("latency.csv");
    // another format
    std::fs::write(&lat, "a,b\n1,2\n").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("latency.csv") && e.contains("_us"), "{e}");
    // not CSV at all
    std::fs::write(&lat, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    assert!(err_of(&dir.0).contains("latency.csv"));
    // rows of nothing that parses
    std::fs::write(&lat, "step,wait_us\n0,x\n1,y\n").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("latency.csv") && e.contains("2 rows"), "{e}");
    // a run that stopped before its first step: a header only, no figure
    std::fs::write(&lat, "step,wait_us,round_trip_p50_us\n").unwrap();
    let files = plot_run(&dir.0, &PlotOptions::default()).unwrap();
    assert_eq!(files.len(), 2 * FIGURES.len());
    assert!(!dir.0.join("figures/latency.svg").exists());
}

#[test]
fn without_a_scenario_the_figures_are_still_made() {
    let dir = run_ch7("noscenario", Some(0.5), TrajectoryFormat::Csv, false);
    let files = plot_run(&dir.0, &PlotOptions::default()).unwrap();
    assert_eq!(files.len(), 2 * FIGURES.len());
    let snaps = svg_texts(&dir.0.join("figures/snapshots.svg"));
    assert!(snaps.contains("no scenario"), "{snaps}");
}

fn err_of(dir: &Path) -> String {
    match plot_run(dir, &PlotOptions::default()) {
        Ok(f) => panic!("plotted {f:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_missing_trajectory_is_an_error_naming_it() {
    let dir = run_ch7("missing", Some(0.2), TrajectoryFormat::Csv, true);
    std::fs::remove_file(dir.0.join("trajectory.csv")).unwrap();
    let e = err_of(&dir.0);
    assert!(
        e.contains("trajectory.csv") && e.contains("no such file"),
        "{e}"
    );
    // and with the binary log but no export allowed
    let opts = PlotOptions {
        export_bin: false,
        ..PlotOptions::default()
    };
    std::fs::write(dir.0.join("trajectory.bin"), b"FLOCKTRJ").unwrap();
    let e = plot_run(&dir.0, &opts).unwrap_err().to_string();
    assert!(e.contains("world export"), "{e}");
    // a damaged binary log
    let e = err_of(&dir.0);
    assert!(e.contains("trajectory.bin"), "{e}");
}

#[test]
fn damaged_files_are_errors_naming_the_file_and_the_line() {
    let dir = run_ch7("damaged", Some(0.2), TrajectoryFormat::Csv, true);
    let metrics = dir.0.join("metrics.csv");
    let good = std::fs::read_to_string(&metrics).unwrap();

    // a non-numeric field
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut fields: Vec<&str> = lines[3].split(',').collect();
    fields[1] = "abc";
    lines[3] = fields.join(",");
    std::fs::write(&metrics, lines.join("\n") + "\n").unwrap();
    let e = err_of(&dir.0);
    assert!(
        e.contains("metrics.csv") && e.contains("line 4") && e.contains("abc"),
        "{e}"
    );
    assert!(matches!(
        plot_run(&dir.0, &PlotOptions::default()),
        Err(PlotError::Damaged { .. })
    ));

    // a short row
    std::fs::write(&metrics, good.clone() + "0.3,1\n").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("metrics.csv"), "{e}");

    // a header without a needed column
    std::fs::write(&metrics, good.replacen("cohesive_radius", "radius", 1)).unwrap();
    let e = err_of(&dir.0);
    assert!(
        e.contains("metrics.csv") && e.contains("cohesive_radius"),
        "{e}"
    );

    // empty
    std::fs::write(&metrics, "").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("metrics.csv") && e.contains("empty"), "{e}");
    std::fs::write(&metrics, &good).unwrap();

    // a robot row with a bad id, and time going backwards
    let traj = dir.0.join("trajectory.csv");
    let good_t = std::fs::read_to_string(&traj).unwrap();
    std::fs::write(&traj, good_t.replacen("\n0.00,1,", "\n0.00,one,", 1)).unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("trajectory.csv") && e.contains("`one`"), "{e}");
    std::fs::write(&traj, good_t.clone() + "0.05,1,0,0,0,0,0,0,0\n").unwrap();
    let e = err_of(&dir.0);
    assert!(
        e.contains("trajectory.csv") && e.contains("comes after"),
        "{e}"
    );
    // NaN is a number: such states are left out of the figures, no panic
    std::fs::write(&traj, good_t.clone() + "0.21,1,NaN,NaN,NaN,inf,-inf,0,0\n").unwrap();
    plot_run(&dir.0, &PlotOptions::default()).unwrap();
    std::fs::write(&traj, &good_t).unwrap();

    // summary.json that is not JSON; a scenario.toml that is not a scenario
    std::fs::write(dir.0.join("summary.json"), "{ not json").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("summary.json"), "{e}");
    std::fs::remove_file(dir.0.join("summary.json")).unwrap();
    std::fs::write(dir.0.join("scenario.toml"), "duration = \"long\"").unwrap();
    let e = err_of(&dir.0);
    assert!(e.contains("scenario.toml"), "{e}");
    std::fs::remove_file(dir.0.join("scenario.toml")).unwrap();

    // and once repaired (summary.json gone is fine) the figures are made
    plot_run(&dir.0, &PlotOptions::default()).unwrap();

    // not a folder at all
    let e = err_of(&dir.0.join("nothing-here"));
    assert!(e.contains("nothing-here"), "{e}");
}

#[test]
fn snapshot_times_parse() {
    assert_eq!(
        parse_times("0,1,5,end").unwrap(),
        vec![
            SnapshotTime::At(0.0),
            SnapshotTime::At(1.0),
            SnapshotTime::At(5.0),
            SnapshotTime::End
        ]
    );
    assert_eq!(
        parse_times("start, 2.5s").unwrap(),
        vec![SnapshotTime::At(0.0), SnapshotTime::At(2.5)]
    );
    assert!(parse_times("soon").unwrap_err().contains("soon"));
    assert!(parse_times("-1").is_err());
    assert!(parse_times("").is_err());
    assert_eq!(PlotOptions::default().times, world::plot::default_times());
}

/// Plots the run folder named by `FLOCK_PLOT_DIR` (and the scenario named
/// by `FLOCK_PLOT_SCENARIO`), to look at the figures of any run:
/// `FLOCK_PLOT_DIR=out/ch7 cargo test -p flock-world --test plot -- --ignored`.
#[test]
#[ignore = "plots the folder named by FLOCK_PLOT_DIR"]
fn plot_the_folder_named_by_the_environment() {
    let Some(dir) = std::env::var_os("FLOCK_PLOT_DIR") else {
        return;
    };
    let opts = PlotOptions {
        scenario: std::env::var_os("FLOCK_PLOT_SCENARIO").map(PathBuf::from),
        ..PlotOptions::default()
    };
    let t = std::time::Instant::now();
    let files = plot_run(Path::new(&dir), &opts).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{} files in {:.2} s",
        files.len(),
        t.elapsed().as_secs_f64()
    );
}

/// `world plot <dir> [--scenario FILE] [--times 0,1,5,end]` as the real
/// `world` command parses it: its snapshot times reach the figure, an
/// explicit scenario is used, and a bad time is refused naming it.
#[test]
fn the_command_line_of_world_plot_parses() {
    let dir = run_ch7("cli", Some(1.0), TrajectoryFormat::Csv, false);
    let world = || std::process::Command::new(env!("CARGO_BIN_EXE_world"));
    let o = world()
        .arg("plot")
        .arg(&dir.0)
        .args(["--scenario"])
        .arg(scenario_path("thesis-ch7.toml"))
        .args(["--times", "0,0.25,end"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let snaps = svg_texts(&dir.0.join("figures/snapshots.svg"));
    for label in ["t = 0.00 s", "t = 0.25 s", "t = 1.00 s (end)"] {
        assert!(
            snaps.contains(label),
            "snapshots.svg lacks `{label}`: {snaps}"
        );
    }
    assert!(!snaps.contains("t = 5.00 s"), "the default times were used");
    // the scenario given is the one drawn (the folder has no scenario.toml)
    assert!(snaps.contains("sensing disc R_s = 3 m"), "{snaps}");
    // --scenario is the file read: a missing one is refused, named
    let o = world()
        .arg("plot")
        .arg(&dir.0)
        .args(["--scenario", "/nonexistent/flock-plot-cli.toml"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("flock-plot-cli.toml"), "{err}");
    // the default times, without a scenario
    let o = world().arg("plot").arg(&dir.0).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let snaps = svg_texts(&dir.0.join("figures/snapshots.svg"));
    assert!(
        snaps.contains("t = 0.00 s") && snaps.contains("(end)"),
        "{snaps}"
    );
    assert!(
        !snaps.contains("sensing disc R_s"),
        "no scenario, no disc: {snaps}"
    );
    assert_eq!(world::plot::default_times().len(), 4);
    // a bad time: refused by the parser, naming it, nothing drawn
    std::fs::remove_dir_all(dir.0.join("figures")).unwrap();
    let o = world()
        .arg("plot")
        .arg(&dir.0)
        .args(["--times", "0,soon"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("soon"), "{err}");
    assert!(!dir.0.join("figures").exists());
}
