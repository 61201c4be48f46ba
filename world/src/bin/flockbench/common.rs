//! What every bench needs: the machine's description, lattice scenarios,
//! medians, scratch folders and the sibling binaries.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Child;
use world::generate::{lattice_toml, LatticeOptions};

/// `<cores> cores, <CPU model>`, printed with every table.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    format!("{cores} cores, {cpu}")
}

/// The lattice flock of `n` robots (as `world generate` writes it), for
/// `duration` simulated seconds.
pub fn lattice(n: u32, duration: f64) -> Result<flock::Scenario> {
    let opts = LatticeOptions {
        n,
        spacing: 2.4,
        jitter: 0.1,
        seed: 1,
        algorithm: flock::Algorithm::Flocking,
        obstacles: 0,
        duration,
        name: None,
    };
    let text = lattice_toml(&opts);
    Ok(flock::Scenario::from_str(
        &text,
        Path::new(&format!("lattice-{n}.toml")),
    )?)
}

/// The median of the repetitions of a measurement.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// An empty scratch folder for a run's output, unique to this process.
pub fn tmp(tag: &str) -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("flockbench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    Ok(d)
}

/// A binary next to this one (the agent).
pub fn bin(name: &str) -> Result<PathBuf> {
    let p = std::env::current_exe()?.with_file_name(name);
    if !p.exists() {
        bail!(
            "{} not found: build it (cargo build --release -p flock-agent)",
            p.display()
        );
    }
    Ok(p)
}

/// Child processes of a benchmark (agents, the echo), killed on drop.
pub struct Agents(pub Vec<Child>);

impl Drop for Agents {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
