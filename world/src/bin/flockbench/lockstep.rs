//! `flockbench lockstep`: the lockstep multi-process run's steps per
//! second, the world's share of it and its ratio to the in-process engine,
//! for each scheduling class of the agents and each spin given (every
//! combination, alternated repetition by repetition, so that they meet the
//! same machine).

use crate::common::{lattice, machine, median};
use crate::engine::engine_rate;
use crate::multi::multi_process;
use anyhow::{Context, Result};
use world::dispatch::Window;
use world::multiprocess::{AgentSched, Timing};

/// Prints the table: one row per N and scheduling class, the median of
/// `reps` runs each.
pub fn lockstep(
    ns: &[u32],
    steps: u64,
    reps: usize,
    window: Window,
    scheds: &[AgentSched],
    spins_us: &[u32],
) -> Result<()> {
    let variants: Vec<(AgentSched, u32)> = scheds
        .iter()
        .flat_map(|&s| spins_us.iter().map(move |&us| (s, us)))
        .collect();
    println!("lockstep multi-process (world + N agent processes, blocking on iceoryx2 events, window {window}), {steps} steps, median of {reps}; {}", machine());
    println!(
        "{:>5} {:>7} {:>8} {:>12} {:>14} {:>8} {:>13} {:>11} {:>10}",
        "N",
        "agents",
        "spin µs",
        "steps/s",
        "in-process/s",
        "ratio",
        "world share",
        "rt p50 µs",
        "rt p99 µs"
    );
    for &n in ns {
        let mut rates = vec![Vec::new(); variants.len()];
        let mut last = vec![None; variants.len()];
        for r in 0..reps {
            for (c, &(sched, us)) in variants.iter().enumerate() {
                let m = multi_process(
                    lattice(n, steps as f64 * 0.01)?,
                    Timing::Lockstep,
                    window,
                    sched,
                    std::time::Duration::from_micros(us.into()),
                    &format!("ls{n}-{c}-{r}"),
                )?;
                rates[c].push(m.steps_per_s);
                last[c] = Some(m.summary);
            }
        }
        let ip = median(
            (0..reps)
                .map(|_| engine_rate(n, steps, 1))
                .collect::<Result<Vec<_>>>()?,
        );
        for (c, &(sched, us)) in variants.iter().enumerate() {
            let rate = median(std::mem::take(&mut rates[c]));
            let s = last[c].take().context("no repetition ran (--reps 0)")?;
            let p = s
                .processes
                .as_ref()
                .context("the run reported no process statistics")?;
            let world = p.latency.get("world_compute").map_or(0.0, |x| x.mean_us);
            let rt = p.latency.get("round_trip");
            println!(
                "{:>5} {:>7} {:>8} {:>12.0} {:>14.0} {:>8.3} {:>12.1}% {:>11.1} {:>10.1}",
                n,
                format!("{sched:?}").to_lowercase(),
                us,
                rate,
                ip,
                rate / ip,
                100.0 * world * rate / 1e6,
                rt.map_or(0.0, |x| x.p50_us),
                rt.map_or(0.0, |x| x.p99_us)
            );
        }
    }
    Ok(())
}
