//! `world sweep`: rows, equality with single runs, determinism across thread
//! counts, errors; and the continuous-time control step.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// A fresh temporary folder, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-sweep-{}-{tag}", std::process::id()));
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
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn sweep(args: &[&str], out: &Path) -> std::process::Output {
    let o = world()
        .arg("sweep")
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The rows of a CSV as maps column → text.
fn read_csv(p: &Path) -> Vec<HashMap<String, String>> {
    let mut r = csv::Reader::from_path(p).unwrap();
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            head.iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

const SWEEP: &[&str] = &[
    "--seeds",
    "1..3",
    "--set",
    "reading.sampling=zoh,continuous",
    "--set",
    "gains.gamma_theta=10,4",
];

#[test]
fn a_small_sweep_has_a_row_per_run_and_each_row_is_the_run_on_its_own() {
    let tmp = Tmp::new("rows");
    let out = tmp.join("sweep");
    let ch6 = scenario("thesis-ch6.toml");
    let mut args = vec![ch6.to_str().unwrap()];
    args.extend(SWEEP);
    sweep(&args, &out);
    let runs = read_csv(&out.join("runs.csv"));
    assert_eq!(runs.len(), 2 * 2 * 3);
    // combination-major, the last axis fastest, then the seed
    let key = |r: &HashMap<String, String>| {
        (
            r["combination"].clone(),
            r["reading.sampling"].clone(),
            r["gains.gamma_theta"].clone(),
            r["seed"].clone(),
        )
    };
    assert_eq!(
        key(&runs[0]),
        ("0".into(), "zoh".into(), "10".into(), "1".into())
    );
    assert_eq!(
        key(&runs[2]),
        ("0".into(), "zoh".into(), "10".into(), "3".into())
    );
    assert_eq!(
        key(&runs[3]),
        ("1".into(), "zoh".into(), "4".into(), "1".into())
    );
    assert_eq!(
        key(&runs[11]),
        ("3".into(), "continuous".into(), "4".into(), "3".into())
    );
    let rates = read_csv(&out.join("rates.csv"));
    assert_eq!(rates.len(), 4);
    assert!(rates.iter().all(|r| r["runs"] == "3"));
    // the sampling makes a difference
    assert_ne!(
        runs[0]["max_cohesive_radius"],
        runs[6]["max_cohesive_radius"]
    );

    // rows 1 (zoh, γ_θ = 10, seed 2) and 10 (continuous, γ_θ = 4, seed 2),
    // each run on its own from a scenario file with that seed and values
    let base = std::fs::read_to_string(&ch6).unwrap();
    for (row, sampling, gamma) in [(1, "zoh", "10.0"), (10, "continuous", "4.0")] {
        let r = &runs[row];
        assert_eq!(r["reading.sampling"], sampling);
        assert!(base.contains("gamma_theta = 10.0\n"));
        let mut text = base.replace("gamma_theta = 10.0", &format!("gamma_theta = {gamma}"));
        text = text.replace(
            "[reading]\n",
            &format!("[reading]\nsampling = \"{sampling}\"\n"),
        );
        assert!(
            text.contains("sampling ="),
            "the file has a [reading] table"
        );
        text.push_str("\n[random]\nseed = 2\nheadings = true\n");
        let file = tmp.join(&format!("single-{row}.toml"));
        std::fs::write(&file, text).unwrap();
        let dir = tmp.join(&format!("single-{row}"));
        let o = world()
            .args(["run", "--in-process", "--quiet"])
            .arg(&file)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            o.status.code() == Some(0) || o.status.code() == Some(3),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let num = |v: &serde_json::Value| v.as_f64();
        let text_of = |v: &serde_json::Value| match v {
            serde_json::Value::Null => String::new(),
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        let csv_num = |c: &str| -> Option<f64> {
            let t = &r[c];
            (!t.is_empty()).then(|| t.parse().unwrap())
        };
        // every number exactly, every flag and count as written
        for (col, json) in [
            ("t_end", &s["t_end"]),
            ("min_connectivity", &s["min_connectivity"]),
            ("min_pair_distance", &s["min_pair_distance"]),
            ("min_obstacle_clearance", &s["min_obstacle_clearance"]),
            ("min_obstacle_clearance_t", &s["min_obstacle_clearance_t"]),
            ("max_cohesive_radius", &s["max_cohesive_radius"]),
            ("final_err_v", &s["final_consensus"]["v"]),
            ("final_err_omega", &s["final_consensus"]["omega"]),
            ("final_err_theta", &s["final_consensus"]["theta"]),
            ("final_leader_err_v", &s["final_leader_consensus"]["v"]),
            (
                "final_leader_err_omega",
                &s["final_leader_consensus"]["omega"],
            ),
            (
                "final_leader_err_theta",
                &s["final_leader_consensus"]["theta"],
            ),
            ("consensus_time", &s["consensus_time"]),
            ("leader_consensus_time", &s["leader_consensus_time"]),
            ("diverged_t", &s["diverged"]["t"]),
        ] {
            assert_eq!(csv_num(col), num(json), "row {row}: {col}");
        }
        for (col, json) in [
            ("completed", &s["completed"]),
            ("steps_logged", &s["steps_logged"]),
            ("g0_edges", &s["g0_edges"]),
            ("g0_kept", &s["g0_kept"]),
            ("collisions", &s["collisions"]),
            ("collision_steps", &s["collision_steps"]),
            ("non_finite", &s["non_finite"]),
            ("diverged_robot", &s["diverged"]["robot"]),
            ("diverged_quantity", &s["diverged"]["quantity"]),
        ] {
            assert_eq!(r[col], text_of(json), "row {row}: {col}");
        }
        assert_eq!(r["diverged"], (!s["diverged"].is_null()).to_string());
    }
}

#[test]
fn the_same_sweep_gives_the_same_csvs_on_one_thread_and_on_two() {
    let tmp = Tmp::new("threads");
    let ch7 = scenario("thesis-ch7.toml");
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = tmp.join(&format!("t{threads}"));
        let mut args = vec![
            ch7.to_str().unwrap(),
            "--threads",
            threads,
            "--reading",
            "spec,literal",
        ];
        args.extend(&SWEEP[..4]);
        sweep(&args, &out);
        outs.push(out);
    }
    for f in ["runs.csv", "rates.csv", "sweep.json"] {
        let a = std::fs::read(outs[0].join(f)).unwrap();
        let b = std::fs::read(outs[1].join(f)).unwrap();
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    assert_eq!(read_csv(&outs[0].join("runs.csv")).len(), 2 * 2 * 3);
    let rates = read_csv(&outs[0].join("rates.csv"));
    assert_eq!(rates[0]["reading"], "spec");
    assert_eq!(rates[3]["reading"], "literal");
}

#[test]
fn bad_keys_and_values_are_refused_by_name() {
    let tmp = Tmp::new("bad");
    let ch5 = scenario("thesis-ch5.toml");
    for (set, says) in [
        ("gains.gamma_thetaa=1,2", "gamma_thetaa"),
        ("gains.gamma_theta=2,-1", "gains.gamma_theta"),
        ("apf.argument=sigmaa", "sigmaa"),
        ("robots[id=42].theta=0", "robots[id=42]"),
        ("links=1", "links"),
        ("gains.gamma_theta", "KEY=V1"),
    ] {
        let out = tmp.join("out");
        let o = world()
            .arg("sweep")
            .arg(&ch5)
            .args(["--seeds", "1..2", "--set", set, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{set}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(says) && err.starts_with("error:"),
            "{set}: {err}"
        );
        assert!(!out.join("runs.csv").exists(), "{set}: nothing runs");
    }
    let o = world()
        .arg("sweep")
        .arg(&ch5)
        .args(["--seeds", "5..1", "--out"])
        .arg(tmp.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn seeds_and_values_parse() {
    use world::sweep::{parse_seeds, parse_set};
    assert_eq!(parse_seeds("1..3").unwrap(), vec![1, 2, 3]);
    assert_eq!(parse_seeds("7, 2..3,2").unwrap(), vec![2, 3, 7]);
    assert_eq!(parse_seeds("4..=5").unwrap(), vec![4, 5]);
    assert!(parse_seeds("a..b").is_err());
    let a = parse_set("leader.p=[3.5,2.5],[4, 2]").unwrap();
    assert_eq!(a.values.len(), 2);
    assert_eq!(a.values[1].label, "[4, 2]");
    let a = parse_set("apf.argument=sigma,\"euclidean\"").unwrap();
    let labels: Vec<_> = a.values.iter().map(|v| v.label.as_str()).collect();
    assert_eq!(labels, ["sigma", "euclidean"]);
    assert!(parse_set("random.seed=1,2").is_err());
}

/// Two robots inside each other's sensing disc (no link changes), with
/// different headings and speeds, for 1 s.
fn pair(step: f64, sampling: &str) -> flock::model::RobotState {
    let text = format!(
        r#"
algorithm = "flocking"
duration = 1.0
step = {step}
[network]
R_s = 3.0
[apf]
kind = "apf1"
r_t = 0.05
Q = 20000.0
[gains]
gamma_phi = 1.0
gamma_v = 2.0
gamma_omega = 2.0
gamma_theta = 2.0
[reading]
sampling = "{sampling}"
[[robots]]
id = 1
p = [0.0, 0.0]
theta = 0.3
v = 0.5
[[robots]]
id = 2
p = [1.8, 0.4]
theta = -0.6
omega = 0.4
"#
    );
    let sc = flock::Scenario::from_str(&text, Path::new("pair.toml")).unwrap();
    let out = world::sweep::run_summary(world::World::new(sc.clone())).unwrap();
    assert!(out.completed && out.min_connectivity == 1.0);
    // the final state itself: step by hand the same loop
    let mut w = world::World::new(sc);
    let mut tau = vec![[0.0, 0.0]; 2];
    while !w.finished() {
        w.sense(|_, _, _| {});
        for (i, t) in tau.iter_mut().enumerate() {
            *t = flock::control::torque(&w.scenario.law, &w.view(i));
        }
        w.integrate(&tau).unwrap();
    }
    w.robots[1]
}

#[test]
fn continuous_control_is_fourth_order_and_zoh_first_order() {
    let reference = pair(0.01 / 16.0, "continuous");
    let err = |s: flock::model::RobotState| {
        ((s.x - reference.x).powi(2) + (s.y - reference.y).powi(2)).sqrt()
    };
    let c1 = err(pair(0.01, "continuous"));
    let c2 = err(pair(0.005, "continuous"));
    let z1 = err(pair(0.01, "zoh"));
    let z2 = err(pair(0.005, "zoh"));
    // halving h: continuous-time control (RK4 on the closed loop) gains
    // about 2⁴, the held torque about 2¹
    assert!(c1 / c2 > 10.0, "continuous: {c1:e} → {c2:e}");
    assert!(z1 / z2 > 1.6 && z1 / z2 < 2.5, "zoh: {z1:e} → {z2:e}");
    assert!(c1 < z1 / 100.0, "continuous {c1:e}, zoh {z1:e}");
}

/// The chapter 5 scenario cut to `seconds`, in `tmp`.
fn short_ch5(tmp: &Tmp, seconds: f64) -> PathBuf {
    let p = tmp.join("ch5.toml");
    let text = std::fs::read_to_string(scenario("thesis-ch5.toml"))
        .unwrap()
        .replace("duration = 20.0", &format!("duration = {seconds:?}"));
    std::fs::write(&p, text).unwrap();
    p
}

/// A value that needs a seed (jittered positions) can be swept on a
/// scenario without a `[random]` table: the seeds give it one.
#[test]
fn position_jitter_can_be_swept_on_the_shipped_scenarios() {
    let tmp = Tmp::new("jitter");
    let out = tmp.join("out");
    let short = short_ch5(&tmp, 0.5);
    sweep(
        &[
            short.to_str().unwrap(),
            "--seeds",
            "1..3",
            "--set",
            "random.position_jitter=0,0.05",
        ],
        &out,
    );
    let runs = read_csv(&out.join("runs.csv"));
    assert_eq!(runs.len(), 6);
    // the jitter moved the robots: seed 1's two runs differ with it
    let seed1: Vec<&HashMap<String, String>> = runs.iter().filter(|r| r["seed"] == "1").collect();
    assert_eq!(seed1.len(), 2);
    assert_ne!(seed1[0]["min_pair_distance"], seed1[1]["min_pair_distance"]);
}

/// A seed whose start is refused (jittered robots that overlap) stops the
/// sweep, naming the seed, unless `--skip-invalid` leaves it out and lists it.
#[test]
fn refused_starts_stop_the_sweep_or_are_left_out_and_listed() {
    let tmp = Tmp::new("skip");
    let out = tmp.join("out");
    let short = short_ch5(&tmp, 0.2);
    let args = [
        short.to_str().unwrap(),
        "--seeds",
        "1..5",
        "--set",
        "random.position_jitter=0.3",
    ];
    let o = world()
        .arg("sweep")
        .args(args)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("seed 3")
            && err.contains("--skip-invalid")
            && err.contains("collision at t = 0"),
        "{err}"
    );
    let mut with = args.to_vec();
    with.push("--skip-invalid");
    sweep(&with, &out);
    let runs = read_csv(&out.join("runs.csv"));
    let def: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let skipped = def["skipped"].as_array().unwrap();
    assert!(!skipped.is_empty());
    assert_eq!(runs.len() + skipped.len(), 5);
    for s in skipped {
        let seed = s["seed"].as_u64().unwrap().to_string();
        assert!(runs.iter().all(|r| r["seed"] != seed), "seed {seed} ran");
        assert!(s["why"].as_str().unwrap().contains("collision at t = 0"));
    }
}

/// `world sweep merge` with these folders; its exit code and stderr.
fn merge(dirs: &[PathBuf], out: &Path) -> (Option<i32>, String) {
    let o = world()
        .args(["sweep", "merge"])
        .args(dirs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn three_shards_merged_are_the_whole_sweep_byte_for_byte() {
    let t = Tmp::new("shards");
    let sc = scenario("thesis-ch5.toml");
    let sc = sc.to_str().unwrap();
    let args = [sc, "--seeds", "1..4", "--set", "gains.gamma_theta=5,10"];
    sweep(&args, &t.join("whole"));
    let shard = |k: usize| t.join(&format!("s{k}"));
    for k in 1..=3 {
        let part = format!("{k}/3");
        let mut a = args.to_vec();
        a.extend(["--shard", part.as_str()]);
        sweep(&a, &shard(k));
    }
    // every run in exactly one shard
    let key = |r: &HashMap<String, String>| (r["combination"].clone(), r["seed"].clone());
    let whole: Vec<_> = read_csv(&t.join("whole/runs.csv"))
        .iter()
        .map(key)
        .collect();
    let mut parts: Vec<_> = (1..=3)
        .flat_map(|k| read_csv(&shard(k).join("runs.csv")))
        .map(|r| key(&r))
        .collect();
    assert_eq!(whole.len(), 8);
    assert!((1..=3).all(|k| !read_csv(&shard(k).join("runs.csv")).is_empty()));
    parts.sort();
    let mut sorted = whole.clone();
    sorted.sort();
    assert_eq!(parts, sorted);

    let out = t.join("merged");
    let (code, err) = merge(&[shard(3), shard(1), shard(2)], &out);
    assert_eq!(code, Some(0), "{err}");
    for f in ["runs.csv", "rates.csv", "sweep.json", "scenario.toml"] {
        assert_eq!(
            std::fs::read(t.join("whole").join(f)).unwrap(),
            std::fs::read(out.join(f)).unwrap(),
            "{f}"
        );
    }

    // a missing shard, a shard twice, a shard of another sweep, a folder
    // that is no shard: refused, nothing written
    let refused = |dirs: &[PathBuf], says: &str| {
        let out = t.join("refused");
        let (code, err) = merge(dirs, &out);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(says), "{err}");
        assert!(!out.join("rates.csv").exists());
    };
    refused(&[shard(1), shard(2)], "shard(s) 3/3 missing");
    refused(
        &[shard(1), shard(2), shard(2), shard(3)],
        "shard 2/3 is given twice",
    );
    let other = t.join("other");
    sweep(&[sc, "--seeds", "1..5", "--shard", "1/3"], &other);
    refused(&[other, shard(2), shard(3)], "shards of different sweeps");
    refused(&[t.join("whole")], "not a shard");
}

/// Unlike robots (docs/model.md §10) are sweepable: `mismatch.relative` and
/// `disturbance.force` (its kind by default `constant`) are keys like any
/// other; a zero is the plain run, a non-zero value changes every run, and
/// the seeds draw the errors as they draw the headings.
#[test]
fn mismatch_and_disturbance_are_sweepable_and_zero_is_the_plain_run() {
    let tmp = Tmp::new("unlike");
    let text = std::fs::read_to_string(scenario("thesis-ch6.toml"))
        .unwrap()
        .replace("duration = 20.0", "duration = 2.0");
    let base = tmp.join("ch6.toml");
    std::fs::write(&base, text).unwrap();
    let b = base.to_str().unwrap();
    let (plain, unlike) = (tmp.join("plain"), tmp.join("unlike"));
    sweep(&[b, "--seeds", "1..3"], &plain);
    sweep(
        &[
            b,
            "--seeds",
            "1..3",
            "--set",
            "mismatch.relative=0,0.3",
            "--set",
            "disturbance.force=0,20",
        ],
        &unlike,
    );
    let p = read_csv(&plain.join("runs.csv"));
    let u = read_csv(&unlike.join("runs.csv"));
    assert_eq!(u.len(), 12);
    let err = |r: &HashMap<String, String>| r["final_err_v"].clone();
    for (k, row) in u.iter().enumerate() {
        let (e, f) = (&row["mismatch.relative"], &row["disturbance.force"]);
        let seed = &row["seed"];
        let same = p.iter().find(|r| &r["seed"] == seed).unwrap();
        if e == "0" && f == "0" {
            assert_eq!(err(row), err(same), "row {k}: all off is the plain run");
        } else {
            assert_ne!(
                err(row),
                err(same),
                "row {k}: e = {e}, A_F = {f} changes it"
            );
        }
    }
}
