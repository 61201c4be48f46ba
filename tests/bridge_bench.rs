//! `scripts/bridge-bench.sh` as a user meets it before it measures
//! anything: its help, its refusal of bad options, and its refusal (with
//! the reason) where it cannot emulate a second host. None of these builds
//! or starts a flock; the benchmark itself is run by hand (BENCHMARKS.md).

use flock_tests::workspace;
use std::process::{Command, Output};

fn bench() -> Command {
    Command::new(workspace().join("scripts/bridge-bench.sh"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn its_help_names_every_option() {
    let o = bench().arg("--help").output().expect("running the script");
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    for opt in [
        "--ns",
        "--steps",
        "--seconds",
        "--reps",
        "--search",
        "--search-seconds",
        "--miss-limit",
        "--window",
        "--only",
        "--out",
        "--keep",
    ] {
        assert!(t.contains(opt), "help lacks {opt}: {t}");
    }
    assert!(t.contains("Holds:"), "help does not define holding: {t}");
}

#[test]
fn bad_options_are_refused_with_exit_2_before_anything_runs() {
    for (args, says) in [
        (&["--bogus"][..], "unknown option '--bogus'"),
        (&["--ns", "10,x"][..], "--ns"),
        (&["--ns", "1"][..], "at least 2"),
        (&["--reps", "0"][..], "--reps"),
        (&["--seconds", "-1"][..], "--seconds"),
        (&["--miss-limit", "101"][..], "--miss-limit"),
        (&["--window", "some"][..], "--window"),
        (&["--only", "everything"][..], "--only"),
    ] {
        let o = bench().args(args).output().expect("running the script");
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(says), "{args:?}: {}", text(&o));
    }
}

/// Runs the script as an unprivileged user: directly when the tests are
/// not root, through `setpriv` (uid/gid 65534) when they are.
fn unprivileged() -> Option<Command> {
    // SAFETY: getuid only reads the process's user id.
    if unsafe { libc::getuid() } != 0 {
        return Some(bench());
    }
    let has_setpriv = Command::new("setpriv").arg("--help").output().is_ok();
    if !has_setpriv {
        return None;
    }
    let mut c = Command::new("setpriv");
    c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .arg(workspace().join("scripts/bridge-bench.sh"));
    Some(c)
}

#[test]
fn without_root_it_says_why_it_cannot_run_and_starts_nothing() {
    let Some(mut c) = unprivileged() else {
        eprintln!("skipped: root, and no setpriv to drop it");
        return;
    };
    let o = c.output().expect("running the script");
    let t = text(&o);
    if t.contains("Permission denied") {
        eprintln!("skipped: the unprivileged user cannot read the workspace ({t})");
        return;
    }
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains("cannot run") && t.contains("not root"),
        "no reason given: {t}"
    );
    assert!(!t.contains("building"), "it built before refusing: {t}");
}
