//! Nothing lost, nothing stuck (issue 13), with the `world` binary:
//! - an output folder belongs to one run: a second world, even with
//!   `--force`, is refused before it touches anything, and the first run's
//!   files end complete;
//! - scenario files: a FIFO and `/dev/zero` are refused at once (exit 2);
//!   the expected output size is refused over the limit, with the estimate;
//! - a failed write (RLIMIT_FSIZE) names the file, stops the run with
//!   every file at the same step and `summary.json` saying which (exit 4);
//! - `world export` of a cut-short `trajectory.bin` says how many steps it
//!   got of how many (exit 4); `export` and `clean` exit 2 on bad input;
//! - nonsense values (m = 1e308, θ = 1e300, a leader inside an obstacle,
//!   identical obstacles, `--margin-ms` of a whole period) are bad input.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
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
        let d = std::env::temp_dir().join(format!("flock-limits-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child killed (by pid) and reaped on drop.
struct Kid(Child);

impl Drop for Kid {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait(c: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Ok(Some(st)) = c.try_wait() {
            return Some(st);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

/// Runs a command with a time bound (a hang is a failure, not a stuck test).
fn output_within(c: &mut Command, timeout: Duration) -> Output {
    use std::io::Read;
    let mut kid = Kid(c
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap());
    let pipe = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            if let Some(mut r) = r {
                let _ = r.read_to_end(&mut v);
            }
            v
        })
    };
    let out = pipe(
        kid.0
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = pipe(
        kid.0
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let status = wait(&mut kid.0, timeout);
    assert!(
        status.is_some(),
        "still running after {timeout:?}: it hangs"
    );
    Output {
        status: status.unwrap(),
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ch5_lasting(tmp: &Tmp, seconds: f64) -> PathBuf {
    tmp.file(
        &format!("ch5-{seconds}.toml"),
        &scenario_text("thesis-ch5.toml")
            .replace("duration = 20.0", &format!("duration = {seconds:?}")),
    )
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// Rows of a CSV file, every one whole (parses, as many fields as the header).
fn rows(path: &Path) -> Vec<csv::StringRecord> {
    let mut rd = csv::Reader::from_path(path).unwrap();
    let n = rd.headers().unwrap().len();
    rd.records()
        .map(|r| {
            let r = r.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(r.len(), n, "{}: a torn row", path.display());
            r
        })
        .collect()
}

/// The last step of `metrics.csv` and of `trajectory.csv` (h = 0.01, 10
/// robots), checking that the trajectory holds whole steps.
fn last_steps(out: &Path) -> (i64, i64) {
    let step = |t: &str| (t.parse::<f64>().unwrap() / 0.01).round() as i64;
    let m = rows(&out.join("metrics.csv"));
    let t = rows(&out.join("trajectory.csv"));
    assert_eq!(t.len() % 10, 0, "a partial step in trajectory.csv");
    (
        m.last().map_or(-1, |r| step(&r[0])),
        t.last().map_or(-1, |r| step(&r[0])),
    )
}

#[test]
fn a_second_world_is_refused_before_it_touches_a_live_runs_folder() {
    let tmp = Tmp::new("second");
    let scen = ch5_lasting(&tmp, 600.0);
    let out = tmp.0.join("out");
    let mut first = Kid(world()
        .args(["run", "--in-process", "-q", "--log-every", "10"])
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .spawn()
        .unwrap());
    let going = || std::fs::metadata(out.join("trajectory.csv")).is_ok_and(|m| m.len() > 100_000);
    let end = Instant::now() + Duration::from_secs(60);
    while !going() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(going(), "the first run did not get going");
    // held still while the second worlds try (a stopped world is alive and
    // holds its lock), whatever the speed of the machine
    // SAFETY: signals to a child we started and have not reaped.
    unsafe { libc::kill(first.0.id() as libc::pid_t, libc::SIGSTOP) };
    let lock = std::fs::read_to_string(out.join(".lock")).unwrap();
    assert!(lock.starts_with(&format!("{}\n", first.0.id())), "{lock}");
    // with --force, without, bincode: refused at once, exit 2, naming the pid
    for args in [
        &["--force"][..],
        &[][..],
        &["--force", "--log-format", "bincode"][..],
    ] {
        let o = output_within(
            world()
                .args(["run", "--in-process", "-q"])
                .arg(&scen)
                .arg("--out")
                .arg(&out)
                .args(args),
            Duration::from_secs(30),
        );
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("is in use by the world of pid") && e.contains(&first.0.id().to_string()),
            "{e}"
        );
        assert!(!out.join("trajectory.bin").exists());
    }
    assert!(
        first.0.try_wait().unwrap().is_none(),
        "the first run ended too soon for the test"
    );
    // SAFETY: as above.
    unsafe { libc::kill(first.0.id() as libc::pid_t, libc::SIGCONT) };
    let st = wait(&mut first.0, Duration::from_secs(120)).expect("the first run ends");
    assert_eq!(st.code(), Some(0));
    // the first run's files are complete, parse, and end at the same step
    assert_eq!(last_steps(&out), (60000, 60000));
    assert_eq!(rows(&out.join("trajectory.csv")).len(), 10 * 6001);
    assert_eq!(rows(&out.join("metrics.csv")).len(), 60001);
    let s = summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["last_step"], 60000);
    // the lock and the reserve went with the run
    assert!(!out.join(".lock").exists() && !out.join(".reserve").exists());
    // a folder refused for not being empty is left exactly as it was
    let before: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let o = output_within(
        world()
            .args(["run", "--in-process", "-q"])
            .arg(&scen)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(30),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"));
    let after: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(before, after);
}

#[test]
fn a_fifo_or_dev_zero_as_the_scenario_is_refused_at_once() {
    let tmp = Tmp::new("fifo");
    let fifo = tmp.0.join("scenario.toml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a plain mkfifo on a path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    for (path, says) in [
        (fifo.as_path(), "named pipe"),
        (Path::new("/dev/zero"), "character device"),
    ] {
        for args in [
            vec![
                "run",
                "--in-process",
                "--out",
                tmp.0.join("o").to_str().unwrap(),
            ],
            vec!["info"],
        ] {
            let o = output_within(world().args(&args).arg(path), Duration::from_secs(20));
            assert_eq!(o.status.code(), Some(2), "{args:?} {}", stderr(&o));
            assert!(stderr(&o).contains(says), "{}", stderr(&o));
        }
    }
    assert!(!tmp.0.join("o").exists(), "an output folder was made");
    // a file over the size limit
    let big = tmp.0.join("big.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(flock_transport::textfile::MAX_INPUT_BYTES + 1)
        .unwrap();
    let o = output_within(world().arg("info").arg(&big), Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("larger than the limit of 16 MiB"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_run_too_large_for_the_limit_is_refused_with_the_estimate() {
    let tmp = Tmp::new("huge");
    let scen = ch5_lasting(&tmp, 1e7);
    let out = tmp.0.join("out");
    let o = output_within(
        world()
            .args(["run", "--in-process"])
            .arg(&scen)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("about 1.8 TB")
            && e.contains("1000000001 steps")
            && e.contains("--max-output-gb 100"),
        "{e}"
    );
    assert!(!out.exists(), "the refused run made its folder");
    // the limit is an option: a small one refuses a short run too …
    let short = ch5_lasting(&tmp, 0.5);
    let o = output_within(
        world()
            .args(["run", "--in-process", "--max-output-gb", "0.00001"])
            .arg(&short)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("kB"), "{}", stderr(&o));
    // … and a big one lets it run
    let o = output_within(
        world()
            .args(["run", "--in-process", "-q", "--max-output-gb", "1"])
            .arg(&short)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for bad in ["0", "-1", "nan", "lots"] {
        let o = output_within(
            world()
                .args(["run", "--in-process", "--force", "--max-output-gb", bad])
                .arg(&short)
                .arg("--out")
                .arg(&out),
            Duration::from_secs(20),
        );
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
}

#[test]
fn a_failed_write_names_the_file_and_every_file_ends_at_the_same_step() {
    let tmp = Tmp::new("fsize");
    let scen = ch5_lasting(&tmp, 20.0);
    for (format, file) in [("csv", "trajectory.csv"), ("bincode", "trajectory.bin")] {
        let out = tmp.0.join(format!("out-{format}"));
        let mut c = world();
        c.args(["run", "--in-process", "-q", "--log-format", format])
            .arg(&scen)
            .arg("--out")
            .arg(&out);
        // SAFETY: setrlimit in the child before exec (async-signal-safe).
        unsafe {
            c.pre_exec(|| {
                let rl = libc::rlimit {
                    rlim_cur: 600_000,
                    rlim_max: 600_000,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &rl) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let o = output_within(&mut c, Duration::from_secs(60));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{e}");
        assert!(
            e.contains(&format!("cannot write {}", out.join(file).display())),
            "{e}"
        );
        let s = summary(&out);
        assert_eq!(s["completed"], false);
        assert!(s["write_error"].as_str().unwrap().contains(file), "{s}");
        let last = s["last_step"].as_i64().unwrap();
        assert!(
            e.contains(&format!("every file ends at step {last}")),
            "{e}"
        );
        let m = rows(&out.join("metrics.csv"));
        assert_eq!(m.len() as i64, last + 1, "metrics.csv ends elsewhere");
        assert!(last > 10 && last < 2000, "{last}");
        if format == "csv" {
            assert_eq!(last_steps(&out), (last, last));
            assert!(std::fs::metadata(out.join(file)).unwrap().len() <= 600_000);
        } else {
            // the log holds exactly the steps the summary says
            let x = output_within(world().arg("export").arg(&out), Duration::from_secs(60));
            assert_eq!(x.status.code(), Some(4), "{}", stderr(&x));
            assert!(
                stderr(&x).contains(&format!("holds {} steps of the 2001", last + 1)),
                "{}",
                stderr(&x)
            );
        }
        assert!(!out.join(".reserve").exists());
    }
}

#[test]
fn export_of_a_cut_short_log_says_what_it_got_and_fails() {
    let tmp = Tmp::new("export");
    let scen = ch5_lasting(&tmp, 2.0);
    let out = tmp.0.join("out");
    let o = output_within(
        world()
            .args([
                "run",
                "--in-process",
                "-q",
                "--log-format",
                "bincode",
                "--log-every",
                "2",
            ])
            .arg(&scen)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // whole: exit 0, every logged step (0, 2, …, 200)
    let x = output_within(world().arg("export").arg(&out), Duration::from_secs(60));
    assert_eq!(x.status.code(), Some(0), "{}", stderr(&x));
    assert_eq!(rows(&out.join("trajectory.csv")).len(), 10 * 101);
    // cut in the middle of a record: the whole steps before it, exit 4
    let bin = out.join("trajectory.bin");
    let len = std::fs::metadata(&bin).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&bin).unwrap();
    f.set_len(len / 3).unwrap();
    let x = output_within(world().arg("export").arg(&out), Duration::from_secs(60));
    assert_eq!(x.status.code(), Some(4), "{}", stderr(&x));
    let e = stderr(&x);
    let got = rows(&out.join("trajectory.csv")).len() / 10;
    assert!(got > 10 && got < 50, "{got}");
    assert!(
        e.contains(&format!("holds {got} steps of the 101")) && e.contains("torn"),
        "{e}"
    );
    // bad input: exit 2
    for dir in [tmp.0.join("nowhere"), tmp.0.clone()] {
        let x = output_within(world().arg("export").arg(&dir), Duration::from_secs(20));
        assert_eq!(x.status.code(), Some(2), "{}", stderr(&x));
    }
    std::fs::write(&bin, b"not a log").unwrap();
    let x = output_within(world().arg("export").arg(&out), Duration::from_secs(20));
    assert_eq!(x.status.code(), Some(2), "{}", stderr(&x));
    assert!(stderr(&x).contains("no valid header"), "{}", stderr(&x));
    let x = output_within(
        world().args(["clean", "--run", "not/a name"]),
        Duration::from_secs(20),
    );
    assert_eq!(x.status.code(), Some(2), "{}", stderr(&x));
}

#[test]
fn nonsense_values_are_bad_input_naming_the_range() {
    let tmp = Tmp::new("nonsense");
    let ch7 = scenario_text("thesis-ch7.toml");
    for (from, to, says) in [
        ("m = 6.64", "m = 1e308", "`robot.m`: 1e308 is outside the plausible range 0.001 … 10000 kg"),
        ("R = 0.08", "R = 1e-300", "`robot.R`: 1e-300 is outside the plausible range 0.001 … 100 m"),
        ("d = 0.2 ", "d = 1e300 ", "`robot.d`: 1e300 is outside the plausible range 0 … 100 m"),
        ("R_s = 3.0", "R_s = 1e300", "`network.R_s`: 1e300 is outside the plausible range"),
        ("theta = 1.93", "theta = 1e300", "`robots[id=1].theta`: heading 1e300 rad is outside the plausible range ±1000 rad"),
        ("theta = 0.61", "theta = -1e300", "`leader.theta`"),
        ("centre = [13.0, 10.0]", "centre = [3.6, 2.5]\nradius = 0.3\n[[obstacles]]\ncentre = [13.0, 10.0]", "the leader starts inside obstacle 0"),
        ("radius = 0.4", "radius = 0.4\n[[obstacles]]\ncentre = [13.0, 10.0]\nradius = 0.4\n[[obstacles]]\ncentre = [13.0, 10.0]\nradius = 0.4", "`obstacles[1].centre`: obstacle 1 is the same as obstacle 0"),
        ("radius = 0.4", "radius = 0.4\n[[obstacles]]\ncentre = [13.5, 10.0]\nradius = 0.4", "obstacle 1 overlaps obstacle 0"),
    ] {
        assert!(ch7.contains(from), "{from}");
        let f = tmp.file("x.toml", &ch7.replacen(from, to, 1));
        let o = output_within(
            world().args(["run", "--in-process", "--out"]).arg(tmp.0.join("o")).arg(&f),
            Duration::from_secs(20),
        );
        assert_eq!(o.status.code(), Some(2), "{to}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{to}: {}", stderr(&o));
        assert!(!tmp.0.join("o").exists());
    }
    // a margin of a whole period, or absurd: refused before waiting for anyone
    let ch5 = tmp.file("ch5.toml", &scenario_text("thesis-ch5.toml"));
    for (margin, says) in [
        ("10", "the period is 10 ms"),
        ("9.5", "at most 90 % of it (9 ms)"),
        ("1e9", "not a margin within a control period"),
        ("nan", "from 0"),
    ] {
        let t = Instant::now();
        let o = output_within(
            world()
                .args([
                    "run",
                    "--mode",
                    "realtime",
                    "--run",
                    &format!("margin{}", std::process::id()),
                ])
                .args(["--margin-ms", margin, "--out"])
                .arg(tmp.0.join("o"))
                .arg(&ch5),
            Duration::from_secs(20),
        );
        assert_eq!(o.status.code(), Some(2), "{margin}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{margin}: {}", stderr(&o));
        assert!(t.elapsed() < Duration::from_secs(10));
        assert!(!tmp.0.join("o").exists());
    }
}
