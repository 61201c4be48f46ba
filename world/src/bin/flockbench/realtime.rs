//! `flockbench realtime`: the realtime multi-process run's deadline-miss
//! rate and round trip against the machine's floor.

use crate::common::{lattice, machine};
use crate::floor::{floor, print_floor};
use crate::multi::multi_process;
use anyhow::{Context, Result};
use std::time::Duration;
use world::dispatch::Window;
use world::multiprocess::{AgentSched, Timing};

/// Prints the floor, then one row per N and dispatch window.
pub fn realtime(ns: &[u32], seconds: f64, floor_seconds: f64, windows: &[Window]) -> Result<()> {
    println!(
        "realtime multi-process, 10 ms period, {seconds} s each; {}",
        machine()
    );
    let f = floor(floor_seconds)?;
    print_floor(&f);
    println!(
        "{:>5} {:>7} {:>11} {:>11} {:>11} {:>12} {:>12} {:>12}",
        "N",
        "window",
        "miss rate",
        "rt p50 µs",
        "rt p99 µs",
        "p99 / floor",
        "wait p99 µs",
        "late starts"
    );
    for &n in ns {
        for &win in windows {
            let m = multi_process(
                lattice(n, seconds)?,
                Timing::Realtime {
                    period: Duration::from_millis(10),
                    margin: Duration::from_millis(1),
                },
                win,
                AgentSched::Auto,
                Duration::ZERO,
                &format!("rt{n}-{win}"),
            )?;
            let p = m
                .summary
                .processes
                .as_ref()
                .context("the run reported no process statistics")?;
            let rt = p.latency.get("round_trip").copied();
            let wait = p.latency.get("wait").copied();
            println!(
                "{:>5} {:>7} {:>10.3}% {:>11.1} {:>11.1} {:>12.2} {:>12.1} {:>12}",
                n,
                win.to_string(),
                100.0 * p.deadline_miss_rate,
                rt.map_or(0.0, |x| x.p50_us),
                rt.map_or(0.0, |x| x.p99_us),
                rt.map_or(0.0, |x| x.p99_us) / f.pingpong.p99_us,
                wait.map_or(0.0, |x| x.p99_us),
                p.late_step_starts
            );
        }
    }
    Ok(())
}
