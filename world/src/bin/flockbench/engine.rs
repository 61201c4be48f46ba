//! `flockbench engine`: the in-process engine's steps per second and cost
//! per robot-step for lattice flocks.

use crate::common::{lattice, machine, median, tmp};
use anyhow::{bail, Result};
use world::output::{LogOptions, RunOutput, TrajectoryFormat};
use world::{engine::World, run, InProcess};

/// Steps per second of one in-process run (metrics on, trajectory logged
/// in bincode every `log_every` steps).
pub fn engine_rate(n: u32, steps: u64, log_every: u64) -> Result<f64> {
    let sc = lattice(n, steps as f64 * 0.01)?;
    let dir = tmp(&format!("engine-{n}"))?;
    let w = World::new(sc);
    let mut out = RunOutput::create(
        &dir,
        &w,
        LogOptions {
            format: TrajectoryFormat::Bincode,
            every: log_every,
        },
    )?;
    let o = run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })?;
    std::fs::remove_dir_all(&dir).ok();
    if o.summary.diverged.is_some() {
        bail!("the N = {n} lattice diverged");
    }
    Ok(o.summary.steps_logged as f64 / o.summary.wall_seconds)
}

/// Prints the table: one row per N, the median of `reps` runs.
pub fn engine(ns: &[u32], steps: u64, reps: usize, log_every: u64) -> Result<()> {
    println!("in-process engine, {steps} steps, metrics on, trajectory logged (bincode) every {log_every} step(s), median of {reps}; {}", machine());
    println!(
        "{:>7} {:>12} {:>18} {:>10}",
        "N", "steps/s", "µs per robot-step", "× real time"
    );
    for &n in ns {
        let r = median(
            (0..reps)
                .map(|_| engine_rate(n, steps, log_every))
                .collect::<Result<Vec<_>>>()?,
        );
        println!(
            "{:>7} {:>12.0} {:>18.3} {:>10.1}",
            n,
            r,
            1e6 / (r * n as f64),
            r * 0.01
        );
    }
    Ok(())
}
