//! `world plot` of sweep folders: the figures of a real small sweep written
//! as files, the points drawn equal to the rates of its rates.csv, one
//! figure per combination of the other axes or one line per value of
//! `--series`, comparisons of folders, and every bad input refused with
//! exit 2 and a message naming what to change.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use world::plot::sweep::{self, Selection, SweepPlotError, XScale};

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

/// A fresh temporary folder, removed on drop (kept with `FLOCK_KEEP_PLOTS`).
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-plot-sweep-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }
    fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        if std::env::var_os("FLOCK_KEEP_PLOTS").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn plot(args: &[&str]) -> Output {
    world().arg("plot").args(args).output().unwrap()
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", text(&o));
    text(&o)
}

/// Exit 2 and stderr containing every one of `needles`.
fn refused(o: Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

/// The rows of a CSV as maps column → text.
fn read_csv(p: &Path) -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_path(p).unwrap();
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            head.iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// `stem` + `.ext` (a stem such as `rates-vs-gains.gamma_theta` has a dot
/// of its own, which `Path::with_extension` would replace).
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    PathBuf::from(format!("{}.{ext}", stem.display()))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `world sweep` of the chapter-5 scenario, 2 s, seeds 1..3, γ_θ = 1, 2.
fn small_sweep(tmp: &Tmp) -> PathBuf {
    let out = tmp.join("sweep");
    let scen = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch5.toml");
    let o = world()
        .arg("sweep")
        .arg(&scen)
        .args([
            "--seeds",
            "1..3",
            "--set",
            "gains.gamma_theta=1,2",
            "--set",
            "duration=2.0",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    ok(o);
    out
}

#[test]
fn a_small_sweep_is_plotted_into_its_folder_with_the_rates_of_its_rates_csv() {
    let tmp = Tmp::new("small");
    let dir = small_sweep(&tmp);
    let said = ok(plot(&[s(&dir)]));
    assert!(
        said.contains("wrote 1 figure (2 files, SVG and PNG)"),
        "{said}"
    );
    let stem = dir.join("figures/rates-vs-gains.gamma_theta");
    let svg = std::fs::read_to_string(with_ext(&stem, "svg")).unwrap();
    roxmltree::Document::parse(&svg).expect("the SVG parses");
    for label in [
        "gains.gamma_theta",
        "thesis-ch5",
        "success rate",
        "consensus",
        "3 runs per point",
    ] {
        assert!(svg.contains(label), "`{label}` not in the SVG");
    }
    let png = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(with_ext(&stem, "png")).unwrap(),
    ));
    let info = png.read_info().unwrap();
    assert_eq!((info.info().width, info.info().height), (1200, 720));

    // the points are the rates of rates.csv, one line per criterion
    let rows = read_csv(&dir.join("rates.csv"));
    let figs = sweep::figures(&sweep::read(&dir).unwrap(), &Selection::default()).unwrap();
    assert_eq!(figs.len(), 1);
    let f = &figs[0];
    assert_eq!((f.x_key.as_str(), f.log_x), ("gains.gamma_theta", false));
    assert_eq!(
        f.title,
        "Success rates against gains.gamma_theta — thesis-ch5"
    );
    let cols: Vec<&str> = f
        .lines
        .iter()
        .map(|l| {
            sweep::CRITERIA
                .iter()
                .find(|c| c.label == l.label)
                .unwrap()
                .column
        })
        .collect();
    // no leader in chapter 5, and `diverged` is not a success criterion
    let want = [
        "completed",
        "connectivity_kept",
        "g0_kept",
        "no_collision",
        "consensus",
        "success",
    ];
    assert_eq!(cols, want);
    for (line, col) in f.lines.iter().zip(cols) {
        let expected: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| {
                (
                    r["gains.gamma_theta"].parse().unwrap(),
                    r[col].parse().unwrap(),
                )
            })
            .collect();
        assert_eq!(line.points, expected, "{col}");
    }

    // --criteria, --out: only those lines, into that folder
    let out = tmp.join("figs");
    ok(plot(&[
        s(&dir),
        "--criteria",
        "all,consensus",
        "--out",
        s(&out),
    ]));
    assert!(out.join("rates-vs-gains.gamma_theta.png").is_file());
    let sel = Selection {
        criteria: vec!["all".into(), "consensus".into()],
        ..Default::default()
    };
    let f = &sweep::figures(&sweep::read(&dir).unwrap(), &sel).unwrap()[0];
    let labels: Vec<&str> = f.lines.iter().map(|l| l.label.as_str()).collect();
    assert_eq!(labels, ["all criteria", "consensus"]);
}

/// Writes a sweep folder by hand: axes `k` (numeric), `mode` (words) and
/// `fixed` (one value); rate = k / 10 + (0.5 for mode b) and `runs` 4.
fn synthetic(tmp: &Tmp, name: &str, scenario: &str) -> PathBuf {
    let dir = tmp.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from(
        "combination,k,mode,fixed,runs,completed,connectivity_kept,g0_kept,no_collision,consensus,\
         consensus_time_median,consensus_time_q1,consensus_time_q3,leader_consensus,\
         leader_consensus_time_median,leader_consensus_time_q1,leader_consensus_time_q3,success,diverged\n",
    );
    let mut c = 0;
    for k in ["4", "1", "2"] {
        for (mode, add) in [("a", 0.0), ("b", 0.5)] {
            let r = k.parse::<f64>().unwrap() / 10.0 + add;
            csv += &format!(
                "{c},{k},{mode},yes,4,1.0000,{r:.4},{r:.4},{r:.4},{r:.4},1,1,1,,,,,{r:.4},0.0000\n"
            );
            c += 1;
        }
    }
    std::fs::write(dir.join("rates.csv"), csv).unwrap();
    std::fs::write(
        dir.join("scenario.toml"),
        format!("name = \"{scenario}\"\n"),
    )
    .unwrap();
    dir
}

#[test]
fn other_axes_that_vary_give_a_figure_each_or_a_line_each_with_series() {
    let tmp = Tmp::new("groups");
    let dir = synthetic(&tmp, "syn", "syn-scenario");
    let t = sweep::read(&dir).unwrap();
    let sel = Selection {
        criteria: vec!["success".into()],
        ..Default::default()
    };
    let figs = sweep::figures(&t, &sel).unwrap();
    let stems: Vec<&str> = figs.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(stems, ["rates-vs-k_mode=a", "rates-vs-k_mode=b"]);
    assert_eq!(figs[0].caption, "mode = a, fixed = yes, 4 runs per point");
    // sorted by x, the rates of each mode
    assert_eq!(
        figs[0].lines[0].points,
        [(1.0, 0.1), (2.0, 0.2), (4.0, 0.4)]
    );
    assert_eq!(
        figs[1].lines[0].points,
        [(1.0, 0.6), (2.0, 0.7), (4.0, 0.9)]
    );

    let sel = Selection {
        series: Some("mode".into()),
        criteria: vec!["success".into(), "consensus".into()],
        ..Default::default()
    };
    let figs = sweep::figures(&t, &sel).unwrap();
    let stems: Vec<&str> = figs.iter().map(|f| f.stem.as_str()).collect();
    assert_eq!(stems, ["success-vs-k-by-mode", "consensus-vs-k-by-mode"]);
    let labels: Vec<&str> = figs[0].lines.iter().map(|l| l.label.as_str()).collect();
    assert_eq!(labels, ["mode = a", "mode = b"]);
    assert_eq!(
        figs[1].lines[1].points,
        [(1.0, 0.6), (2.0, 0.7), (4.0, 0.9)]
    );

    // --where keeps one value; the CLI writes the files it names
    let sel = Selection {
        filters: vec![("mode".into(), "b".into())],
        ..Default::default()
    };
    let figs = sweep::figures(&t, &sel).unwrap();
    assert_eq!(figs.len(), 1);
    assert_eq!(figs[0].stem, "rates-vs-k");
    assert!(
        figs[0].caption.starts_with("mode = b, fixed = yes"),
        "{}",
        figs[0].caption
    );
    ok(plot(&[s(&dir), "--series", "mode", "--criterion", "all"]));
    assert!(dir.join("figures/success-vs-k-by-mode.svg").is_file());
    assert!(dir.join("figures/success-vs-k-by-mode.png").is_file());

    // x from 1 to 4 is linear; from 1 to 10 or more, logarithmic
    assert!(!figs[0].log_x);
    let log = Selection {
        x_scale: XScale::Log,
        ..Default::default()
    };
    assert!(sweep::figures(&t, &log).unwrap()[0].log_x);
}

#[test]
fn compare_draws_a_line_per_folder_along_one_axis() {
    let tmp = Tmp::new("compare");
    let a = synthetic(&tmp, "a", "first");
    let b = synthetic(&tmp, "b", "second");
    let tables = vec![sweep::read(&a).unwrap(), sweep::read(&b).unwrap()];
    let sel = Selection {
        x: Some("k".into()),
        filters: vec![("mode".into(), "a".into())],
        ..Default::default()
    };
    let figs = sweep::compare(&tables, &sel).unwrap();
    assert_eq!(figs.len(), 1);
    let f = &figs[0];
    assert_eq!(f.stem, "compare-success-vs-k");
    assert_eq!(f.title, "All criteria against k — first, second");
    let labels: Vec<&str> = f.lines.iter().map(|l| l.label.as_str()).collect();
    assert_eq!(labels, ["first", "second"]);
    assert_eq!(f.lines[1].points, [(1.0, 0.1), (2.0, 0.2), (4.0, 0.4)]);

    let out = tmp.join("out");
    let said = ok(plot(&[
        "--compare",
        s(&a),
        s(&b),
        "--x",
        "k",
        "--where",
        "mode=b",
        "--criterion",
        "all,consensus",
        "--out",
        s(&out),
    ]));
    assert!(said.contains("wrote 2 figures (4 files"), "{said}");
    assert!(out.join("compare-success-vs-k.svg").is_file());
    assert!(out.join("compare-consensus-vs-k.png").is_file());

    // an axis left varying in a folder is named, with the way out
    refused(
        plot(&["--compare", s(&a), s(&b), "--x", "k", "--out", s(&out)]),
        &["axis mode has several values (a, b)", "--where mode=VALUE"],
    );
    // and the x axis must be in every folder
    let c = tmp.join("c");
    std::fs::create_dir_all(&c).unwrap();
    let other = std::fs::read_to_string(a.join("rates.csv"))
        .unwrap()
        .replacen(",k,", ",q,", 1);
    std::fs::write(c.join("rates.csv"), other).unwrap();
    refused(
        plot(&[
            "--compare",
            s(&a),
            s(&c),
            "--where",
            "mode=a",
            "--out",
            s(&out),
        ]),
        &["--x k: not an axis of", "its axes: q, mode, fixed"],
    );
    let o = plot(&["--compare", s(&a), s(&b)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn bad_sweep_folders_and_options_are_refused_with_exit_2() {
    let tmp = Tmp::new("errors");
    let dir = synthetic(&tmp, "syn", "syn");
    refused(
        plot(&[s(&dir), "--x", "nope"]),
        &["--x nope: not an axis of", "its axes: k, mode, fixed"],
    );
    refused(
        plot(&[s(&dir), "--x", "mode"]),
        &[
            "--x mode: its values (a, b) are not all numbers",
            "--series mode",
        ],
    );
    refused(
        plot(&[s(&dir), "--series", "k"]),
        &["--series k is the x axis"],
    );
    refused(
        plot(&[s(&dir), "--criteria", "bogus"]),
        &["unknown criterion `bogus`", "no_collision"],
    );
    refused(
        plot(&[s(&dir), "--criteria", "leader_consensus"]),
        &["criterion leader_consensus: no values", "leader"],
    );
    refused(
        plot(&[s(&dir), "--where", "mode=c"]),
        &["mode has no value `c` (its values: a, b)"],
    );
    refused(plot(&[s(&dir), "--where", "mode"]), &["not KEY=VALUE"]);
    refused(
        plot(&[s(&dir), "--times", "0,end"]),
        &["--times does not apply to", "a sweep folder"],
    );

    // only words, or one number: no axis to plot against
    let words = tmp.join("words");
    std::fs::create_dir_all(&words).unwrap();
    let csv = std::fs::read_to_string(dir.join("rates.csv")).unwrap();
    let only_words: String = csv
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut f: Vec<String> = l.split(',').map(String::from).collect();
            if i > 0 {
                f[1] = format!("x{}", f[1]);
            }
            f.join(",") + "\n"
        })
        .collect();
    std::fs::write(words.join("rates.csv"), only_words).unwrap();
    refused(
        plot(&[s(&words)]),
        &[
            "no numeric axis with more than one value",
            "k (x4, x1, x2)",
            "--set KEY=V1,V2",
        ],
    );

    // a header and no row
    let empty = tmp.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(
        empty.join("rates.csv"),
        csv.lines().next().unwrap().to_string() + "\n",
    )
    .unwrap();
    refused(plot(&[s(&empty)]), &["rates.csv: no combination in it"]);
    assert!(matches!(sweep::read(&empty), Err(SweepPlotError::Empty(_))));

    // a sweep.json without rates.csv; a rates.csv that is not a sweep's
    let no_rates = tmp.join("no-rates");
    std::fs::create_dir_all(&no_rates).unwrap();
    std::fs::write(no_rates.join("sweep.json"), "{}").unwrap();
    refused(plot(&[s(&no_rates)]), &["rates.csv: no such file"]);
    let foreign = tmp.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("rates.csv"), "a,b\n1,2\n").unwrap();
    refused(plot(&[s(&foreign)]), &["does not start with `combination`"]);

    // sweep options on a run's folder (here: an empty folder)
    let run = tmp.join("run");
    std::fs::create_dir_all(&run).unwrap();
    refused(
        plot(&[s(&run), "--x", "k"]),
        &["--x does not apply to", "not a sweep folder"],
    );
}
