//! How much a run will write, estimated before it starts, against a limit
//! and the free space of the output disk.

use super::TrajectoryFormat;
use flock::Scenario;
use std::path::Path;

/// Bytes of one `trajectory.csv` row (measured: about 145; full-precision
/// numbers make it longer).
const CSV_ROW: u64 = 160;
/// Bytes of one robot's record in `trajectory.bin` (about 57 measured).
const BIN_ROW: u64 = 60;
/// Bytes of one robot's step in `trajectory.zst`: 32 uncompressed, zstd
/// takes it to about 16 (16.4 measured on a 10,000-robot lattice, 20 s; a
/// flock at rest compresses better).
const COMPACT_ROW: u64 = 24;
/// Bytes of one step's `metrics.csv` row (about 220 measured).
const METRICS_ROW: u64 = 240;
/// `leader.csv` (about 55 measured).
const LEADER_ROW: u64 = 80;
/// `run.mcap`: a robot of a scene and of `/robots` (about 1.1 kB of
/// JSON, zstd-compressed to about a fifth; the measured ch. 7 run writes
/// 175 bytes per robot-step, its metrics included).
const MCAP_ROW: u64 = 250;
/// `latency.csv` of a multi-process run (about 150).
const LATENCY_ROW: u64 = 170;

/// The default `--max-output-gb`.
pub const DEFAULT_MAX_GB: f64 = 100.0;

/// What a run is expected to write.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Steps logged (t_0 … t_K).
    pub steps: u64,
    pub robots: u64,
    /// Trajectory steps logged (every `every`-th).
    pub trajectory_steps: u64,
    pub bytes: u64,
}

/// The expected size of a run's files: steps × robots × bytes per row for
/// the log format and `--log-every`, and the per-step files.
pub fn estimate(sc: &Scenario, format: TrajectoryFormat, every: u64, multi: bool) -> Estimate {
    let steps = sc.steps.saturating_add(1);
    let robots = sc.n() as u64;
    let trajectory_steps = sc.steps / every.max(1) + 1;
    let row = match format {
        TrajectoryFormat::Csv => CSV_ROW,
        TrajectoryFormat::Bincode => BIN_ROW,
        TrajectoryFormat::Compact => COMPACT_ROW,
        TrajectoryFormat::Mcap => MCAP_ROW,
    };
    let mut per_step = METRICS_ROW;
    if sc.leader.is_some() {
        per_step += LEADER_ROW;
    }
    if multi {
        per_step += LATENCY_ROW;
    }
    let bytes = trajectory_steps
        .saturating_mul(robots)
        .saturating_mul(row)
        .saturating_add(steps.saturating_mul(per_step));
    Estimate {
        steps,
        robots,
        trajectory_steps,
        bytes,
    }
}

/// A size for people: 1.4 TB, 20 MB, 512 B (powers of 1000).
pub fn human(bytes: u64) -> String {
    let b = bytes as f64;
    for (unit, f) in [("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)] {
        if b >= f {
            return format!("{:.1} {unit}", b / f);
        }
    }
    format!("{bytes} B")
}

/// Why a run's output was refused before it started.
#[derive(Debug, thiserror::Error)]
pub enum SpaceError {
    #[error("the run would write about {} ({}); that is more than --max-output-gb {limit_gb} allows: shorten it, log less (--log-every, --log-format bincode), or raise the limit", human(est.bytes), describe(est))]
    OverLimit { est: Estimate, limit_gb: f64 },
    #[error("the run would write about {} ({}), but the disk of {} has only {} free: free space, choose another --out, or log less (--log-every, --log-format bincode)", human(est.bytes), describe(est), dir.display(), human(*free))]
    NoRoom {
        est: Estimate,
        dir: std::path::PathBuf,
        free: u64,
    },
}

fn describe(e: &Estimate) -> String {
    format!(
        "{} steps, {} of them logged × {} robots",
        e.steps, e.trajectory_steps, e.robots
    )
}

/// Refuses an estimate beyond `limit_gb` gigabytes.
pub fn check_limit(est: Estimate, limit_gb: f64) -> Result<(), SpaceError> {
    if est.bytes as f64 > limit_gb * 1e9 {
        return Err(SpaceError::OverLimit { est, limit_gb });
    }
    Ok(())
}

/// Bytes free for this user on the file system of `dir` (or of its
/// nearest existing ancestor), if it can be told.
pub fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let mut p = dir;
    while !p.exists() {
        p = p.parent()?;
    }
    let p = if p.as_os_str().is_empty() {
        Path::new(".")
    } else {
        p
    };
    let c = std::ffi::CString::new(p.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs fills the struct we pass; the path is NUL-terminated.
    unsafe {
        let mut s: libc::statvfs = std::mem::zeroed();
        if libc::statvfs(c.as_ptr(), &mut s) != 0 {
            return None;
        }
        // the field types differ between platforms
        #[allow(clippy::unnecessary_cast)]
        Some((s.f_bavail as u64).saturating_mul(s.f_frsize as u64))
    }
}

/// Refuses an estimate that does not fit in the free space of `dir`'s
/// disk plus `reclaimed` (the old files `--force` removes).
pub fn check_free(est: Estimate, dir: &Path, reclaimed: u64) -> Result<(), SpaceError> {
    let Some(free) = free_bytes(dir) else {
        return Ok(());
    };
    let free = free.saturating_add(reclaimed);
    if est.bytes > free {
        return Err(SpaceError::NoRoom {
            est,
            dir: dir.to_owned(),
            free,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_follows_steps_robots_format_and_every() {
        let sc = flock_transport::load_scenario(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/thesis-ch7.toml"),
        )
        .unwrap();
        let e = estimate(&sc, TrajectoryFormat::Csv, 1, false);
        assert_eq!((e.steps, e.robots, e.trajectory_steps), (2001, 10, 2001));
        // the measured files of this run are 3.4 MB: the estimate is a bit above
        assert!(e.bytes > 3_400_000 && e.bytes < 4_200_000, "{}", e.bytes);
        let b = estimate(&sc, TrajectoryFormat::Bincode, 10, true);
        assert_eq!(b.trajectory_steps, 201);
        assert!(b.bytes < e.bytes / 3);
        assert!(check_limit(e, 1.0).is_ok());
        let m = check_limit(e, 0.001).unwrap_err().to_string();
        assert!(
            m.contains("3.") && m.contains("MB") && m.contains("--max-output-gb"),
            "{m}"
        );
        assert_eq!(human(1_400_000_000_000), "1.4 TB");
        assert!(free_bytes(Path::new("/nonexistent/deeper")).is_some());
    }
}
