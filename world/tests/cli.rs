//! The `world` command line: exit codes, messages, output folders, logs.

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

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flock-cli-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn in_process_run_writes_every_file_and_a_summary() {
    let out = tmp("ch5");
    let o = world()
        .args(["run", "--in-process"])
        .arg(scenario("thesis-ch5.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("completed") && stdout.contains("min C(t) = 1.000"),
        "{stdout}"
    );
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = traj.lines();
    assert_eq!(lines.next().unwrap(), "t,id,x,y,theta,v,omega,tau_r,tau_l");
    assert!(lines
        .next()
        .unwrap()
        .starts_with("0.00,1,1.0,0.0,2.8653,0.0,0.0,"));
    assert_eq!(traj.lines().count(), 1 + 10 * 2001);
    assert!(traj.lines().last().unwrap().starts_with("20.00,10,"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "min_connectivity",
        "g0_kept",
        "min_pair_distance",
        "min_obstacle_clearance",
        "collisions",
        "final_consensus",
        "consensus_time",
        "leader_consensus_time",
        "max_cohesive_radius",
        "non_finite",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["completed"], true);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + 2001);

    // an existing, non-empty output folder is refused without --force
    let again = world()
        .args(["run", "--in-process"])
        .arg(scenario("thesis-ch5.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    std::fs::remove_dir_all(out).ok();
}

#[test]
fn divergence_is_reported_with_time_and_robot_and_a_nonzero_exit() {
    let text = std::fs::read_to_string(scenario("thesis-ch6.toml"))
        .unwrap()
        .replace("argument = \"euclidean\"", "argument = \"sigma\"")
        .replace("hysteresis = 0.3", "hysteresis = 0.0")
        + "\n[safeguard]\nenabled = false\n";
    let dir = tmp("lit6");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("literal-ch6.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let o = world()
        .args(["run", "--in-process"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["completed"], false);
    let d = &s["diverged"];
    let (t, step, robot) = (
        d["t"].as_f64().unwrap(),
        d["step"].as_u64().unwrap(),
        d["robot"].as_u64().unwrap(),
    );
    // the message names the time and robot the summary holds, t = k h
    assert!(
        err.contains(&format!("diverged at t = {t} s (robot {robot})")),
        "{err}\n{s}"
    );
    assert!((t - step as f64 * 0.01).abs() < 1e-9, "{s}");
    assert!((1..=10).contains(&robot));
    // the literal reading blows up within the first 0.1 s: on the σ-norm
    // argument robots 6 and 7 (0.566 m apart) feel about 3000 m/s²
    // (docs/model.md, the APF-1 argument), which passes the scenario's
    // 100 m/s speed guard within a few 10 ms steps (or turns non-finite)
    assert!(step >= 1 && t < 0.1, "{s}");
    match d["bound"].as_f64() {
        Some(b) => {
            assert_eq!(b, 100.0, "{s}");
            assert!(d["value"].as_f64().unwrap().abs() > b, "{s}");
        }
        None => assert!(err.contains("is not finite"), "{err}"),
    }
    // the log is kept and parses: the steps before the divergent one, for
    // all 10 robots, every speed still within the bound
    let mut rd = csv::Reader::from_path(out.join("trajectory.csv")).unwrap();
    let hdr = rd.headers().unwrap().clone();
    let vcol = hdr.iter().position(|h| h == "v").unwrap();
    let rows = rd.records().collect::<Result<Vec<_>, _>>().unwrap();
    assert_eq!(rows.len() as u64, 10 * step);
    for r in &rows {
        let v: f64 = r[vcol].parse().unwrap();
        assert!(v.is_finite() && v.abs() <= 100.0, "{r:?}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_broken_scenario_exits_2_naming_the_key() {
    let dir = tmp("broken");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    let text = std::fs::read_to_string(scenario("thesis-ch5.toml"))
        .unwrap()
        .replace("R_s = 3.0", "R_s = -3.0");
    std::fs::write(&file, text).unwrap();
    let o = world()
        .args(["run", "--in-process"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("network.R_s") && err.contains("bad.toml"),
        "{err}"
    );
    assert!(
        !dir.join("out").exists(),
        "nothing may run on a bad scenario"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn binary_log_exports_to_the_same_csv() {
    let a = tmp("csv");
    let b = tmp("bin");
    for (dir, fmt) in [(&a, "csv"), (&b, "bincode")] {
        let o = world()
            .args(["run", "--in-process", "-q", "--log-format", fmt])
            .arg(scenario("thesis-ch7.toml"))
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(!b.join("trajectory.csv").exists());
    let bin_len = std::fs::metadata(b.join("trajectory.bin")).unwrap().len();
    let o = world().arg("export").arg(&b).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ca = std::fs::read(a.join("trajectory.csv")).unwrap();
    let cb = std::fs::read(b.join("trajectory.csv")).unwrap();
    assert!(ca == cb, "export differs from the CSV log");
    assert!(
        bin_len < ca.len() as u64,
        "binary log {bin_len} B vs CSV {} B",
        ca.len()
    );
    std::fs::remove_dir_all(a).ok();
    std::fs::remove_dir_all(b).ok();
}

#[test]
fn generated_lattice_scenario_runs() {
    let dir = tmp("gen");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("lat.toml");
    let o = world()
        .args([
            "generate",
            "--n",
            "50",
            "--seed",
            "3",
            "--algorithm",
            "obstacle",
            "--obstacles",
            "2",
            "--duration",
            "1",
            "--out",
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sc = flock_transport::load_scenario(&file).unwrap();
    assert_eq!(sc.n(), 50);
    assert_eq!(sc.obstacles.len(), 2);
    // the same seed gives the same file, another seed other headings
    let generate = |seed: &str, name: &str| {
        let f = dir.join(name);
        let o = world()
            .args([
                "generate",
                "--n",
                "50",
                "--seed",
                seed,
                "--algorithm",
                "obstacle",
                "--obstacles",
                "2",
                "--duration",
                "1",
                "--out",
            ])
            .arg(&f)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        f
    };
    let again = generate("3", "lat-again.toml");
    assert_eq!(
        std::fs::read(&file).unwrap(),
        std::fs::read(&again).unwrap(),
        "seed 3 twice: two different files"
    );
    let sc_again = flock_transport::load_scenario(&again).unwrap();
    assert_eq!(sc.initial, sc_again.initial);
    let other = flock_transport::load_scenario(&generate("4", "lat-seed4.toml")).unwrap();
    assert_eq!(other.n(), 50);
    let differ = sc
        .initial
        .iter()
        .zip(&other.initial)
        .filter(|(a, b)| a.theta != b.theta)
        .count();
    assert!(
        differ >= 45,
        "seeds 3 and 4 give the same heading for {} of 50 robots",
        50 - differ
    );
    // headings are drawn, not all alike
    assert!(sc.initial.iter().any(|r| r.theta != sc.initial[0].theta));
    let out = dir.join("out");
    let o = world()
        .args(["run", "--in-process", "-q", "--log-every", "10"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    // 101 steps, every 10th logged: k = 0, 10, …, 100
    assert_eq!(traj.lines().count(), 1 + 50 * 11);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn continuous_sampling_is_refused_for_multi_process_runs() {
    let dir = tmp("continuous");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("ch5-continuous.toml");
    let text = std::fs::read_to_string(scenario("thesis-ch5.toml"))
        .unwrap()
        .replace("[reading]\n", "[reading]\nsampling = \"continuous\"\n");
    assert!(text.contains("sampling = \"continuous\""));
    std::fs::write(&file, text).unwrap();
    let o = world()
        .args(["run", "--mode", "lockstep", "--run", "cont-refused"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("continuous"));
    assert!(!dir.join("out").exists());
    // in-process it runs
    let o = world()
        .args(["run", "--in-process", "-q"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("ip"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(dir).ok();
}

/// A scenario file cut to `seconds`, written into `dir`.
fn short(name: &str, seconds: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name))
        .unwrap()
        .replace("duration = 20.0", &format!("duration = {seconds:?}"));
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn force_removes_an_earlier_runs_files_and_keeps_a_scenario_run_in_place() {
    let d = tmp("force");
    let out = d.join("out");
    let run = |scen: &Path, extra: &[&str]| {
        let o = world()
            .args(["run", "--in-process", "--quiet", "--force"])
            .arg(scen)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    // a leader run with figures and a binary log…
    run(
        &short("thesis-ch7.toml", 0.5, &d),
        &["--log-format", "bincode", "--plot"],
    );
    assert!(out.join("leader.csv").exists() && out.join("trajectory.bin").exists());
    assert!(out.join("figures").is_dir());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    // …then a flock without a leader in the same folder
    run(&short("thesis-ch5.toml", 0.5, &d), &[]);
    for gone in ["leader.csv", "trajectory.bin", "figures"] {
        assert!(
            !out.join(gone).exists(),
            "{gone} of the earlier run is left"
        );
    }
    assert!(out.join("trajectory.csv").exists());
    // the tool removes only its own files
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    // the run's own scenario.toml, run again in place, survives
    let own = out.join("scenario.toml");
    let before = std::fs::read(&own).unwrap();
    assert!(!before.is_empty());
    run(&own, &[]);
    assert_eq!(std::fs::read(&own).unwrap(), before);
    let _ = std::fs::remove_dir_all(&d);
}
