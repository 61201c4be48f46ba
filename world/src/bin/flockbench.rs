//! `flockbench`: the benchmarks of BENCHMARKS.md, printing their figures.
//!
//! ```text
//! flockbench engine   [--n 10,100,1000,10000] [--steps 200] [--reps 3]
//! flockbench lockstep [--n 10,50,100,200] [--steps 1000] [--reps 3] [--window all]
//! flockbench realtime [--n 10,50,100,200] [--seconds 10] [--window all,4]
//! flockbench floor    [--seconds 10] [--json FILE]
//! flockbench report   <latency.json> <floor.json>
//! ```
//! Release builds only make sense (`cargo build --release`); the agent
//! binary must sit next to this one.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use flock_transport::msg::{monotonic_ns, sleep_until_ns};
use flock_transport::{self as fipc, RunName};
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use world::dispatch::Window;
use world::generate::{lattice_toml, LatticeOptions};
use world::latency::{Hist, Stats};
use world::multiprocess::{self, LostPolicy, MultiProcess, Timing};
use world::output::{LogOptions, RunOutput, TrajectoryFormat};
use world::{engine::World, run, InProcess};

#[derive(Parser)]
#[command(
    name = "flockbench",
    about = "Benchmarks of the flocking simulator (print their figures)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// In-process engine: steps/s and cost per robot-step for lattice flocks.
    Engine {
        #[arg(long, value_delimiter = ',', default_value = "10,100,1000,10000")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 200)]
        steps: u64,
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Log the trajectory every k-th step (1 = every step).
        #[arg(long, default_value_t = 1)]
        log_every: u64,
    },
    /// Lockstep multi-process: steps/s, the world's share, ratio to in-process.
    Lockstep {
        #[arg(long, value_delimiter = ',', default_value = "10,50,100,200")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 1000)]
        steps: u64,
        #[arg(long, default_value_t = 3)]
        reps: usize,
        /// Dispatch window (`all`: every neighbourhood at once).
        #[arg(long, default_value = "all")]
        window: Window,
    },
    /// Realtime multi-process: deadline-miss rate and round-trip p99.
    Realtime {
        #[arg(long, value_delimiter = ',', default_value = "10,50,100,200")]
        n: Vec<u32>,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Also measure the floors (ping-pong, bare timer) for this long first.
        #[arg(long, default_value_t = 10.0)]
        floor_seconds: f64,
        /// Dispatch windows to compare at each N (`all`: every neighbourhood
        /// at once), in one invocation.
        #[arg(long, value_delimiter = ',', default_value = "all,4")]
        window: Vec<Window>,
    },
    /// The machine's floor: a bare iceoryx2 ping-pong at a 10 ms cadence
    /// (events, as the flock wakes up) and a bare 10 ms absolute-deadline sleep.
    Floor {
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Compare a run's latency.json with a floor.json (scripts/latency.sh).
    Report { latency: PathBuf, floor: PathBuf },
    /// The echo side of the ping-pong (started by `floor`).
    #[command(hide = true)]
    Echo { run: String },
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Engine {
            n,
            steps,
            reps,
            log_every,
        } => engine(&n, steps, reps, log_every),
        Cmd::Lockstep {
            n,
            steps,
            reps,
            window,
        } => lockstep(&n, steps, reps, window),
        Cmd::Realtime {
            n,
            seconds,
            floor_seconds,
            window,
        } => realtime(&n, seconds, floor_seconds, &window),
        Cmd::Floor { seconds, json } => {
            let f = floor(seconds)?;
            print_floor(&f);
            if let Some(p) = json {
                std::fs::write(&p, serde_json::to_string_pretty(&f)?)?;
            }
            Ok(())
        }
        Cmd::Report { latency, floor } => report(&latency, &floor),
        Cmd::Echo { run } => echo(&run),
    }
}

fn machine() -> String {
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

fn lattice(n: u32, duration: f64) -> Result<flock::Scenario> {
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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flockbench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Steps per second of one in-process run (metrics on, trajectory logged
/// in bincode at every step).
fn engine_rate(n: u32, steps: u64, log_every: u64) -> Result<f64> {
    let sc = lattice(n, steps as f64 * 0.01)?;
    let dir = tmp(&format!("engine-{n}"));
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

fn engine(ns: &[u32], steps: u64, reps: usize, log_every: u64) -> Result<()> {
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

/// Agent processes of a benchmark run, killed on drop.
struct Agents(Vec<Child>);

impl Drop for Agents {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn bin(name: &str) -> Result<PathBuf> {
    let p = std::env::current_exe()?.with_file_name(name);
    if !p.exists() {
        bail!(
            "{} not found: build it (cargo build --release -p flock-agent)",
            p.display()
        );
    }
    Ok(p)
}

struct MpResult {
    steps_per_s: f64,
    summary: world::observe::Summary,
}

fn multi_process(
    sc: flock::Scenario,
    timing: Timing,
    window: Window,
    tag: &str,
) -> Result<MpResult> {
    let run = RunName::new(&format!("bench-{}-{tag}", std::process::id()))?;
    let agent = bin("agent")?;
    // spawn first: processes started after the services exist would inherit their fds
    let mut agents = Agents(Vec::new());
    for id in &sc.ids {
        agents.0.push(
            Command::new(&agent)
                .args([
                    "--run",
                    run.as_str(),
                    "--id",
                    &id.to_string(),
                    "--wait-world",
                    "60",
                ])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .spawn()
                .context("starting an agent")?,
        );
    }
    let dir = tmp(tag);
    let w = World::new(sc);
    let opts = multiprocess::Options {
        run: run.clone(),
        timing,
        startup_timeout: Duration::from_secs(120),
        stall_check: Duration::from_millis(50),
        lost: LostPolicy::Brake,
        brake_time: 0.5,
        scenario_path: String::new(),
        latency_dir: None,
        answer_timeout: Duration::from_secs(1),
        unresponsive_after: 20,
        window,
    };
    let mut ctl = MultiProcess::start(&w, opts, &|| false)?;
    let mut out = RunOutput::create(
        &dir,
        &w,
        LogOptions {
            format: TrajectoryFormat::Bincode,
            every: 1,
        },
    )?;
    let o = run::run(w, &mut ctl, &mut out, timing.name(), &mut (), &|| false)?;
    drop(ctl);
    for c in &mut agents.0 {
        let end = Instant::now() + Duration::from_secs(10);
        while c.try_wait()?.is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    drop(agents);
    fipc::cleanup::clean_run(&run);
    std::fs::remove_dir_all(&dir).ok();
    Ok(MpResult {
        steps_per_s: o.summary.steps_logged as f64 / o.summary.wall_seconds,
        summary: o.summary,
    })
}

fn lockstep(ns: &[u32], steps: u64, reps: usize, window: Window) -> Result<()> {
    println!("lockstep multi-process (world + N agent processes, blocking on iceoryx2 events, window {window}), {steps} steps, median of {reps}; {}", machine());
    println!(
        "{:>5} {:>12} {:>14} {:>8} {:>13} {:>11} {:>10}",
        "N", "steps/s", "in-process/s", "ratio", "world share", "rt p50 µs", "rt p99 µs"
    );
    for &n in ns {
        let mut rates = Vec::new();
        let mut last = None;
        for r in 0..reps {
            let m = multi_process(
                lattice(n, steps as f64 * 0.01)?,
                Timing::Lockstep,
                window,
                &format!("ls{n}-{r}"),
            )?;
            rates.push(m.steps_per_s);
            last = Some(m.summary);
        }
        let ip = median(
            (0..reps)
                .map(|_| engine_rate(n, steps, 1))
                .collect::<Result<Vec<_>>>()?,
        );
        let rate = median(rates);
        let s = last.unwrap();
        let p = s.processes.as_ref().unwrap();
        let world = p.latency.get("world_compute").map_or(0.0, |x| x.mean_us);
        let rt = p.latency.get("round_trip");
        println!(
            "{:>5} {:>12.0} {:>14.0} {:>8.3} {:>12.1}% {:>11.1} {:>10.1}",
            n,
            rate,
            ip,
            rate / ip,
            100.0 * world * rate / 1e6,
            rt.map_or(0.0, |x| x.p50_us),
            rt.map_or(0.0, |x| x.p99_us)
        );
    }
    Ok(())
}

fn realtime(ns: &[u32], seconds: f64, floor_seconds: f64, windows: &[Window]) -> Result<()> {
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
                &format!("rt{n}-{win}"),
            )?;
            let p = m.summary.processes.as_ref().unwrap();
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

#[derive(serde::Serialize, serde::Deserialize)]
struct Floor {
    /// Round trip of a bare iceoryx2 ping-pong at a 10 ms cadence \[µs\].
    pingpong: StatsDe,
    /// Overshoot of a bare 10 ms absolute-deadline sleep \[µs\].
    sleep_overshoot: StatsDe,
    /// Periods whose wake-up came later than 9 ms (period − the flock's
    /// 1 ms margin): the bare timer's own "deadline-miss rate".
    timer_miss_rate: f64,
    machine: String,
}

#[derive(serde::Serialize, serde::Deserialize, Clone, Copy)]
struct StatsDe {
    count: u64,
    mean_us: f64,
    p50_us: f64,
    p90_us: f64,
    p99_us: f64,
    p999_us: f64,
    max_us: f64,
}

impl From<Stats> for StatsDe {
    fn from(s: Stats) -> Self {
        StatsDe {
            count: s.count,
            mean_us: s.mean_us,
            p50_us: s.p50_us,
            p90_us: s.p90_us,
            p99_us: s.p99_us,
            p999_us: s.p999_us,
            max_us: s.max_us,
        }
    }
}

type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
type PingService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>;

fn dbg_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e:?}")
}

/// One end of the ping-pong: it sends on one pair of services (data and
/// wake-up) and receives on the other.
struct End {
    publ: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    sub: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    /// The services, kept alive as long as the ports.
    _services: (PingService, PingService, EventFactory, EventFactory),
}

impl End {
    /// The pinging end creates the services; the echo end opens them.
    fn new(node: &Node<ipc::Service>, run: &RunName, pinger: bool) -> Result<End> {
        let svc = |n: &str| ServiceName::new(&run.service(n)).map_err(dbg_err);
        let pubsub = |n: &str| -> Result<PingService> {
            let b = node.service_builder(&svc(n)?).publish_subscribe::<u64>();
            if pinger {
                b.create().map_err(dbg_err)
            } else {
                b.open().map_err(dbg_err)
            }
        };
        let event = |n: &str| -> Result<EventFactory> {
            let b = node.service_builder(&svc(n)?).event();
            if pinger {
                b.create().map_err(dbg_err)
            } else {
                b.open().map_err(dbg_err)
            }
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        let (ping, pong, wping, wpong) = loop {
            match (|| {
                Ok::<_, anyhow::Error>((
                    pubsub("ping")?,
                    pubsub("pong")?,
                    event("wake-ping")?,
                    event("wake-pong")?,
                ))
            })() {
                Ok(s) => break s,
                Err(e) if Instant::now() > deadline => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        let (out, inp, wout, winp) = if pinger {
            (&ping, &pong, &wping, &wpong)
        } else {
            (&pong, &ping, &wpong, &wping)
        };
        Ok(End {
            publ: out.publisher_builder().create().map_err(dbg_err)?,
            sub: inp.subscriber_builder().create().map_err(dbg_err)?,
            notifier: wout.notifier_builder().create().map_err(dbg_err)?,
            listener: winp.listener_builder().create().map_err(dbg_err)?,
            _services: (ping, pong, wping, wpong),
        })
    }

    fn send(&self, v: u64) -> Result<()> {
        self.publ.send_copy(v).map_err(dbg_err)?;
        self.notifier.notify().map_err(dbg_err)?;
        Ok(())
    }

    /// Waits up to `timeout` and takes what arrived.
    fn receive(&self, timeout: Duration, mut f: impl FnMut(u64)) -> Result<()> {
        fipc::ports::wait_events(&self.listener, timeout, |_| {}, "ping-pong")?;
        while let Some(s) = self.sub.receive().map_err(dbg_err)? {
            f(*s.payload());
        }
        Ok(())
    }

    fn peer_present(&self) -> bool {
        self._services.0.dynamic_config().number_of_subscribers() > 0
            && self._services.1.dynamic_config().number_of_publishers() > 0
    }
}

/// The echo process: answers every ping, until told 0.
fn echo(run: &str) -> Result<()> {
    let run = RunName::new(run)?;
    let node = fipc::node(&run, "echo")?;
    let end = End::new(&node, &run, false)?;
    let mut last = Instant::now();
    loop {
        let mut got = Vec::new();
        end.receive(Duration::from_millis(100), |v| got.push(v))?;
        for v in got {
            if v == 0 {
                return Ok(());
            }
            end.send(v)?;
            last = Instant::now();
        }
        if last.elapsed() > Duration::from_secs(5) {
            return Ok(()); // the measuring side is gone
        }
    }
}

fn floor(seconds: f64) -> Result<Floor> {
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
    let period = 10_000_000u64;
    let n = (seconds * 100.0) as u64;
    let (mut rt, mut over) = (Hist::new(3), Hist::new(3));
    let mut misses = 0u64;
    // ping-pong at the flock's cadence
    let t0 = monotonic_ns() + period;
    for k in 1..=n / 2 {
        sleep_until_ns(t0 + k * period);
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
    // the bare timer
    let t0 = monotonic_ns() + period;
    for k in 1..=n / 2 {
        let target = t0 + k * period;
        sleep_until_ns(target);
        let late = monotonic_ns().saturating_sub(target);
        over.record_ns(late);
        if late > period - 1_000_000 {
            misses += 1;
        }
    }
    end.send(0)?;
    let stop = Instant::now() + Duration::from_secs(5);
    while child.0[0].try_wait()?.is_none() && Instant::now() < stop {
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(child);
    drop((end, node));
    fipc::cleanup::clean_run(&run);
    Ok(Floor {
        pingpong: rt.stats().context("no ping-pong")?.into(),
        sleep_overshoot: over.stats().context("no sleep")?.into(),
        timer_miss_rate: misses as f64 / (n / 2).max(1) as f64,
        machine: machine(),
    })
}

fn print_floor(f: &Floor) {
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

fn report(latency: &Path, floor: &Path) -> Result<()> {
    let l: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(latency).with_context(|| latency.display().to_string())?,
    )?;
    let f: Floor = serde_json::from_str(
        &std::fs::read_to_string(floor).with_context(|| floor.display().to_string())?,
    )?;
    print_floor(&f);
    let run = &l["run"];
    let get = |seg: &str, q: &str| run[seg][q].as_f64();
    println!(
        "flock ({}, window {}, {} steps, {} met every deadline) against the floor:",
        l["timing"].as_str().unwrap_or("?"),
        l["dispatch_window"].as_str().unwrap_or("?"),
        l["steps"],
        l["steps_meeting_deadline"]
    );
    println!(
        "  {:<14} {:>10} {:>10} {:>10} {:>14}",
        "segment", "p50 µs", "p99 µs", "max µs", "p99 / floor p99"
    );
    for seg in [
        "to_agent",
        "compute",
        "to_world",
        "round_trip",
        "wait",
        "world_compute",
        "start_late",
    ] {
        if let (Some(p50), Some(p99), Some(max)) =
            (get(seg, "p50_us"), get(seg, "p99_us"), get(seg, "max_us"))
        {
            let floor_p99 = match seg {
                "start_late" => Some(f.sleep_overshoot.p99_us),
                "round_trip" => Some(f.pingpong.p99_us),
                _ => None,
            };
            println!(
                "  {:<14} {:>10.1} {:>10.1} {:>10.1} {:>14}",
                seg,
                p50,
                p99,
                max,
                floor_p99.map_or("".to_string(), |fp| format!("{:.2}", p99 / fp))
            );
        }
    }
    let steps = l["steps"].as_f64().unwrap_or(0.0);
    let met = l["steps_meeting_deadline"].as_f64().unwrap_or(0.0);
    if steps > 0.0 {
        println!(
            "  steps with a missed torque: {:.3}% (bare timer: {:.3}% of periods late by > 9 ms)",
            100.0 * (1.0 - met / steps),
            100.0 * f.timer_miss_rate
        );
    }
    Ok(())
}
