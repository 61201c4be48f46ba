//! `flockbench floor`: the machine's floor, a bare ping-pong at the
//! flock's 10 ms cadence and a bare 10 ms absolute-deadline sleep.

use crate::common::{machine, Agents};
use crate::pingpong::End;
use anyhow::{bail, Context, Result};
use flock_transport::msg::{monotonic_ns, sleep_until_ns};
use flock_transport::{self as fipc, RunName};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use world::latency::{Hist, Stats};

/// The flock's period \[ns\].
const PERIOD_NS: u64 = 10_000_000;

/// The flock's margin \[ns\]: a wake-up later than period − margin misses.
const MARGIN_NS: u64 = 1_000_000;

/// What `floor` measured (also its `--json` file, read by `report`).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Floor {
    /// Round trip of a bare iceoryx2 ping-pong at a 10 ms cadence \[µs\].
    pub pingpong: Stats,
    /// Overshoot of a bare 10 ms absolute-deadline sleep \[µs\].
    pub sleep_overshoot: Stats,
    /// Periods whose wake-up came later than 9 ms (period − the flock's
    /// 1 ms margin): the bare timer's own "deadline-miss rate".
    pub timer_miss_rate: f64,
    pub machine: String,
}

/// Measures the floor for `seconds`: half of it the ping-pong against an
/// echo process, half the bare timer.
pub fn floor(seconds: f64) -> Result<Floor> {
    let run = RunName::new(&format!("floor-{}", std::process::id()))?;
    let mut child = Agents(vec![Command::new(std::env::current_exe()?)
        .args(["echo", run.as_str()])
        .stdin(Stdio::null())
        .spawn()?]);
    let node = fipc::node(&run, "ping")?;
    let end = End::new(&node, &run, true)?;
    // wait for the echo side
    let t = Instant::now();
    while !end.peer_present() {
        if t.elapsed() > Duration::from_secs(10) {
            bail!("the echo process did not come");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(50));
    let n = (seconds * 100.0) as u64;
    let rt = pingpong(&end, n / 2)?;
    let (over, misses) = bare_timer(n / 2);
    end.send(0)?;
    let stop = Instant::now() + Duration::from_secs(5);
    while child.0[0].try_wait()?.is_none() && Instant::now() < stop {
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(child);
    drop((end, node));
    fipc::cleanup::clean_run(&run);
    Ok(Floor {
        pingpong: rt.stats().context("no ping-pong")?,
        sleep_overshoot: over.stats().context("no sleep")?,
        timer_miss_rate: misses as f64 / (n / 2).max(1) as f64,
        machine: machine(),
    })
}

/// `periods` pings at the flock's cadence; the round trip of each that
/// came back within 1 s.
fn pingpong(end: &End, periods: u64) -> Result<Hist> {
    let mut rt = Hist::new(3);
    let t0 = monotonic_ns() + PERIOD_NS;
    for k in 1..=periods {
        sleep_until_ns(t0 + k * PERIOD_NS);
        let start = monotonic_ns();
        end.send(k)?;
        let give_up = Instant::now() + Duration::from_secs(1);
        let mut back = false;
        while !back && Instant::now() < give_up {
            end.receive(Duration::from_millis(10), |v| back |= v == k)?;
        }
        if back {
            rt.record_ns(monotonic_ns() - start);
        }
    }
    Ok(rt)
}

/// `periods` absolute-deadline sleeps: their overshoot, and how many woke
/// too late for the flock's margin.
fn bare_timer(periods: u64) -> (Hist, u64) {
    let mut over = Hist::new(3);
    let mut misses = 0u64;
    let t0 = monotonic_ns() + PERIOD_NS;
    for k in 1..=periods {
        let target = t0 + k * PERIOD_NS;
        sleep_until_ns(target);
        let late = monotonic_ns().saturating_sub(target);
        over.record_ns(late);
        if late > PERIOD_NS - MARGIN_NS {
            misses += 1;
        }
    }
    (over, misses)
}

/// Prints the floor's figures.
pub fn print_floor(f: &Floor) {
    println!("floor ({}):", f.machine);
    for (name, s) in [
        ("ping-pong round trip", &f.pingpong),
        ("10 ms sleep overshoot", &f.sleep_overshoot),
    ] {
        println!(
            "  {:<22} n {:>5}  p50 {:>8.1} µs  p90 {:>8.1}  p99 {:>9.1}  p99.9 {:>9.1}  max {:>9.1}",
            name, s.count, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us
        );
    }
    println!(
        "  bare timer late by more than 9 ms in {:.3}% of periods",
        100.0 * f.timer_miss_rate
    );
}
