//! `--log-format compact` (`trajectory.zst`): the round trip through
//! `world export` gives every value of the CSV log to f32, a cut-short log
//! exports its whole steps and says so, and the file is plain zstd.

use std::path::{Path, PathBuf};
use std::process::Command;

fn world() -> Command {
    Command::new(env!("CARGO_BIN_EXE_world"))
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flock-compact-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

fn run(format: &str, every: u64, out: &Path) {
    let st = world()
        .args(["run", "--in-process", "--quiet", "--log-format", format])
        .args(["--log-every", &every.to_string()])
        .arg(scenario("thesis-ch7.toml"))
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success());
}

fn rows(path: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(path).unwrap();
    assert_eq!(
        r.headers().unwrap(),
        vec!["t", "id", "x", "y", "theta", "v", "omega", "tau_r", "tau_l"]
    );
    r.records().map(|x| x.unwrap()).collect()
}

#[test]
fn compact_log_exports_every_value_of_the_csv_log_to_f32_and_is_smaller() {
    let dir = tmp("roundtrip");
    for every in [1, 7] {
        let (c, z) = (
            dir.join(format!("csv{every}")),
            dir.join(format!("zst{every}")),
        );
        run("csv", every, &c);
        run("compact", every, &z);
        assert!(!z.join("trajectory.csv").exists());
        let o = world().arg("export").arg(&z).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let steps = 2000 / every + 1;
        assert!(
            String::from_utf8_lossy(&o.stdout).contains(&format!("({steps} steps)")),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
        let (a, b) = (
            rows(&c.join("trajectory.csv")),
            rows(&z.join("trajectory.csv")),
        );
        assert_eq!(a.len(), b.len());
        assert_eq!(a.len() as u64, 10 * steps);
        for (ra, rb) in a.iter().zip(&b) {
            assert_eq!(&ra[0], &rb[0], "t");
            assert_eq!(&ra[1], &rb[1], "id");
            for j in 2..9 {
                let full: f64 = ra[j].parse().unwrap();
                let kept: f32 = rb[j].parse().unwrap();
                assert_eq!(full as f32, kept, "column {j} of {ra:?} / {rb:?}");
            }
        }
        let size = |p: PathBuf| std::fs::metadata(p).unwrap().len();
        let (csv_len, zst_len) = (
            size(c.join("trajectory.csv")),
            size(z.join("trajectory.zst")),
        );
        assert!(
            zst_len * 5 < csv_len,
            "{zst_len} B against the CSV's {csv_len} B"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn compact_log_is_zstd_and_a_cut_short_one_exports_its_whole_steps() {
    let dir = tmp("torn");
    let z = dir.join("zst");
    run("compact", 1, &z);
    let log = z.join("trajectory.zst");
    let bytes = std::fs::read(&log).unwrap();
    // a plain multi-frame zstd file: header, then steps
    let raw = zstd::stream::decode_all(&bytes[..]).unwrap();
    assert_eq!(&raw[..8], b"FLOCKZST", "the header comes first");
    // every robot's step: 12 bytes of step header, 4 of id, 7 × 4 of state
    assert!(raw.len() > 2001 * (12 + 10 * 32), "{}", raw.len());
    // cut inside the file: whole steps only, and the exit says it is short
    std::fs::write(&log, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let o = world().arg("export").arg(&z).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("trajectory.zst") && err.contains("of the 2001 the run was to log"),
        "{err}"
    );
    let got = rows(&z.join("trajectory.csv"));
    assert!(
        !got.is_empty() && got.len().is_multiple_of(10) && got.len() < 20010,
        "{}",
        got.len()
    );
    // not a log at all
    std::fs::write(&log, b"not zstd").unwrap();
    let o = world().arg("export").arg(&z).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn plot_reads_a_compact_log() {
    let dir = tmp("plot");
    let z = dir.join("zst");
    run("compact", 5, &z);
    let o = world().arg("plot").arg(&z).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(z.join("figures/snapshots.png").exists());
    std::fs::remove_dir_all(dir).ok();
}
