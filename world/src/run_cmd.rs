//! `world run`: the options, the refusals before anything is touched, and
//! the run itself.

use anyhow::{Context, Result};
use flock_transport::registry::{self, WorldRecord};
use flock_transport::{signal, RunName};
use std::path::PathBuf;
use std::time::Duration;
use world::dispatch::{self, Window};
use world::multiprocess::{self, LostPolicy, MultiProcess, Timing};
use world::output::{self, LogOptions, TrajectoryFormat};
use world::{engine::World, exit, run};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Wait each step for every live agent; as fast as the machine allows.
    Lockstep,
    /// A fixed period against absolute deadlines.
    Realtime,
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Run every controller inside this process (no agent processes); the
    /// default when no --mode is given.
    #[arg(long, conflicts_with = "mode")]
    in_process: bool,
    /// Multi-process run: each robot's controller is an `agent` process.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Run name of a multi-process run (default: the scenario's name).
    #[arg(long)]
    run: Option<String>,
    /// Output folder (created; must be empty unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Overwrite a non-empty output folder (never one a live world writes).
    #[arg(long)]
    force: bool,
    /// Refuse a run expected to write more than this many gigabytes.
    #[arg(long, default_value_t = output::space::DEFAULT_MAX_GB, value_parser = max_gb)]
    max_output_gb: f64,
    /// Trajectory log format.
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Csv)]
    log_format: TrajectoryFormat,
    /// Log the trajectory every k-th step only (metrics: every step).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    log_every: u64,
    /// No summary on standard output.
    #[arg(long, short)]
    quiet: bool,
    /// Run even if the initial proximity graph is not connected (or the
    /// leader is out of everyone's reach), which breaks the thesis's assumption.
    #[arg(long)]
    allow_disconnected: bool,
    /// Seconds to wait for every agent and the leader to appear, and then for their first answers.
    #[arg(long, default_value_t = 60.0, value_parser = flock_transport::cli::seconds)]
    startup_timeout: f64,
    /// Draw the figures into <out>/figures/ at the end.
    #[arg(long)]
    plot: bool,
    /// What happens to a robot whose agent is gone: obstacle (brakes to rest
    /// and the others see it by range only, as an obstacle; its links are
    /// dropped), brake (rest, still linked), coast (zero torque) or remove;
    /// default: the scenario's `processes.lost` (itself `obstacle` by default).
    #[arg(long, value_parser = parse_lost)]
    lost: Option<LostPolicy>,
    /// Realtime: milliseconds kept free at the end of each period for the
    /// world's own work (torques must arrive before period − margin); at
    /// most 90 % of the period.
    #[arg(long, default_value_t = 1.0, value_parser = margin_ms)]
    margin_ms: f64,
    /// How many neighbourhoods are out at once: `all`, or a count. Default:
    /// 4 in realtime runs of up to 100 agents (each agent's round trip stays
    /// near a bare ping-pong), `all` otherwise (lockstep: the fastest; big
    /// realtime flocks: fewest missed deadlines). The trajectory does not
    /// depend on it.
    #[arg(long)]
    window: Option<Window>,
    /// An agent (or the leader) that is alive but misses this many steps in
    /// a row (a stopped or hung process) is declared unresponsive: the lost
    /// policy applies until it answers again. Default: 0.2 s of periods in
    /// realtime (20 steps at 10 ms), 1 in lockstep (one 1 s answer timeout).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    unresponsive_after: Option<u64>,
    /// The agents' scheduling class, set by the world on each agent process
    /// it hears from: auto (batch in lockstep, where the world wakes every
    /// agent each step and is otherwise preempted by each one; normal in
    /// realtime), batch (SCHED_BATCH) or normal (left as started). The
    /// trajectory does not depend on it.
    #[arg(long, value_enum, default_value_t = multiprocess::AgentSched::Auto)]
    agent_sched: multiprocess::AgentSched,
    /// Lockstep: how long [µs] the world keeps looking for the agents'
    /// answers, and each agent for its next neighbourhood, before sleeping
    /// until woken (the CPU yielded between looks; a wake-up saved is tens
    /// of µs here). Default: in lockstep 15 per agent, within 300 … 3,000;
    /// 0 in realtime. The trajectory does not depend on it.
    #[arg(long, value_name = "MICROSECONDS", value_parser = clap::value_parser!(u32).range(0..=100_000))]
    spin_us: Option<u32>,
    /// Test hook: SIGKILL the world between the first two files of its
    /// n-th group write (what a kill on a loaded machine can do).
    #[arg(long, hide = true, value_parser = clap::value_parser!(u64).range(1..))]
    test_kill_mid_write: Option<u64>,
    /// Test hook: run without the write guard (to show what it mends).
    #[arg(long, hide = true)]
    test_no_guard: bool,
    /// Serve a live view of the run in the browser at ADDR (default
    /// 127.0.0.1 and a free port; the address is printed at start).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = world::view::DEFAULT_ADDR, value_parser = world::view::parse_addr)]
    view: Option<std::net::SocketAddr>,
}

/// The progress bar, fed with the live agents and misses of a multi-process run.
struct LiveBar {
    bar: world::progress::Bar,
    live: Option<multiprocess::Live>,
    view: Option<world::view::LiveFeed>,
}

impl run::Progress for LiveBar {
    fn observed(
        &mut self,
        w: &World,
        m: &world::observe::StepMetrics,
        events: &[world::observe::Event],
    ) {
        if let Some(v) = &mut self.view {
            v.observed(w, m, events);
        }
    }

    fn step(&mut self, w: &World) {
        if let Some(l) = &self.live {
            use std::sync::atomic::Ordering::Relaxed;
            self.bar.set_agents(l.agents.load(Relaxed), l.total);
            self.bar.set_misses(l.misses.load(Relaxed));
        }
        self.bar.step(w);
    }
}

fn parse_lost(s: &str) -> Result<LostPolicy, String> {
    match s {
        "obstacle" => Ok(LostPolicy::Obstacle),
        "brake" => Ok(LostPolicy::Brake),
        "coast" => Ok(LostPolicy::Coast),
        "remove" => Ok(LostPolicy::Remove),
        _ => Err(format!(
            "`{s}` is not a policy: obstacle, brake, coast or remove"
        )),
    }
}

/// `--margin-ms`: a number of milliseconds, at most a minute (the period
/// it must stay below is checked against the scenario).
fn margin_ms(s: &str) -> Result<f64, String> {
    let v = flock_transport::cli::millis(s)?;
    if v > MAX_MARGIN_MS {
        return Err(format!(
            "{v} ms is not a margin within a control period (at most {MAX_MARGIN_MS} ms)"
        ));
    }
    Ok(v)
}

const MAX_MARGIN_MS: f64 = 60_000.0;

/// `--max-output-gb`: a positive number of gigabytes.
fn max_gb(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of gigabytes")),
    }
}

pub fn run_cmd(a: RunArgs) -> Result<i32> {
    let scenario = flock_transport::load_scenario(&a.scenario)?;
    let run_name = match admit(&a, &scenario) {
        Ok(n) => n,
        Err(code) => return Ok(code),
    };
    // every refusal before anything is touched: the size of the run, the
    // run name, the output folder (locked, then checked), the free space
    let est = output::space::estimate(&scenario, a.log_format, a.log_every, a.mode.is_some());
    output::space::check_limit(est, a.max_output_gb)?;
    let scenario_path = std::fs::canonicalize(&a.scenario)
        .unwrap_or_else(|_| a.scenario.clone())
        .to_string_lossy()
        .into_owned();
    let record = registry_record(&a, &scenario, &run_name, &scenario_path);
    if record.is_some() {
        if let Some(pid) = registry::live_world_pid(&run_name) {
            return Err(flock_transport::IpcError::Refused(format!(
                "a world of run `{run_name}` is already running (pid {pid}); give this run another name with --run"
            ))
            .into());
        }
    }
    // (read only: what --force would give back counts as free)
    let reclaimed = if a.force {
        output::folder::old_run_bytes(&a.out)
    } else {
        0
    };
    output::space::check_free(est, &a.out, reclaimed)?;
    let mut lock = output::folder::claim(&a.out, a.force)?;
    // the run name is ours from here (a world that started meanwhile is
    // refused here, its folder untouched)
    let _claim = match &record {
        Some(rec) => {
            registry::claim(rec)?;
            Some(ReleaseRun(run_name.clone()))
        }
        None => None,
    };
    lock.stamp(Some(run_name.as_str()))
        .with_context(|| format!("cannot write {}", a.out.join(".lock").display()))?;
    prepare_folder(&a)?;
    signal::install();
    let world = World::new(scenario);
    let mut out = open_output(&a, &world, &lock)?;
    let view = start_view(a.view, &world.scenario)?;
    let Some((mut ctl, mode, live)) =
        start_controllers(&a, &world, &mut out, &run_name, scenario_path)?
    else {
        return Ok(0);
    };
    let mut bar = LiveBar {
        bar: world::progress::Bar::new(a.quiet),
        live,
        view,
    };
    let outcome = run::run(
        world,
        ctl.as_mut(),
        &mut out,
        mode,
        &mut bar,
        &signal::requested,
    )?;
    bar.bar.clear();
    drop(ctl);
    report(&a, &outcome);
    Ok(match outcome.exit_code() {
        // an interrupted multi-process run still ends cleanly (SIGINT/SIGTERM)
        130 if a.mode.is_some() => 0,
        c => c,
    })
}

/// The refusals of the scenario and the options: the run's name, or the
/// exit code (the reason printed).
fn admit(a: &RunArgs, scenario: &flock::Scenario) -> Result<RunName, i32> {
    if let Some(problem) = scenario.initial_graph_problem() {
        if a.allow_disconnected {
            eprintln!("warning: {}: {problem}", a.scenario.display());
        } else {
            eprintln!(
                "error: {}: {problem}; pass --allow-disconnected to run it anyway",
                a.scenario.display()
            );
            return Err(exit::BAD_INPUT);
        }
    }
    if let (Some(_), Err(e)) = (a.mode, world::pipeline::multi_process_allowed(scenario)) {
        eprintln!("error: {}: {e}", a.scenario.display());
        return Err(exit::BAD_INPUT);
    }
    let period_ms = scenario.step * 1000.0;
    if a.mode == Some(Mode::Realtime) && a.margin_ms > 0.9 * period_ms {
        eprintln!(
            "error: --margin-ms {} leaves the agents no time: the period is {period_ms} ms and the margin may be at most 90 % of it ({} ms)",
            a.margin_ms,
            0.9 * period_ms
        );
        return Err(exit::BAD_INPUT);
    }
    match &a.run {
        Some(r) => RunName::new(r).map_err(|e| {
            eprintln!("error: --run: {e}");
            exit::BAD_INPUT
        }),
        None => Ok(RunName::from_scenario_name(&scenario.name)),
    }
}

/// The run registry's entry of a multi-process run (none in-process).
fn registry_record(
    a: &RunArgs,
    scenario: &flock::Scenario,
    run_name: &RunName,
    scenario_path: &str,
) -> Option<WorldRecord> {
    a.mode.map(|m| {
        WorldRecord::with_path(
            run_name,
            scenario.ids.clone(),
            scenario.leader.is_some(),
            if m == Mode::Realtime {
                "realtime"
            } else {
                "lockstep"
            },
            &scenario.name,
            scenario_path,
        )
    })
}

/// The locked output folder made ready: an old run removed (--force), the
/// scenario copied in; before a multi-process run, what dead worlds left
/// in shared memory removed.
fn prepare_folder(a: &RunArgs) -> Result<()> {
    if a.force {
        output::folder::remove_old_run(&a.out, Some(&a.scenario))?;
    }
    // keep the scenario beside its results (the plots read it) — unless it
    // is that very file (a run repeated in its own folder)
    let copy = a.out.join("scenario.toml");
    if !output::same_file(&a.scenario, &copy) {
        std::fs::copy(&a.scenario, &copy)
            .with_context(|| format!("cannot copy the scenario into {}", a.out.display()))?;
    }
    if a.mode.is_some() {
        // what dead worlds of any run left in shared memory
        let cleaned = flock_transport::cleanup::clean_dead_runs();
        if !cleaned.is_empty() && !a.quiet {
            eprintln!(
                "world: removed what dead processes of earlier runs left in shared memory ({} items)",
                cleaned.len()
            );
        }
    }
    Ok(())
}

/// The run's files, with their write guard (and the test hooks asked for).
fn open_output(
    a: &RunArgs,
    world: &World,
    lock: &output::folder::FolderLock,
) -> Result<output::RunOutput> {
    let opts = LogOptions {
        format: a.log_format,
        every: a.log_every,
    };
    let mut out = output::RunOutput::create(&a.out, world, opts)?;
    if !a.test_no_guard {
        match output::guard::own_exe() {
            Ok(exe) => out.start_guard(&exe, lock),
            Err(e) => eprintln!("warning: no write guard: cannot find the world binary: {e}"),
        }
    }
    if let Some(n) = a.test_kill_mid_write {
        out.kill_mid_write(n);
    }
    Ok(out)
}

/// Who computes the torques, the mode's name, and a multi-process run's
/// live counters; `None` when Ctrl-C came while waiting for the agents.
type Started = (
    Box<dyn run::Controllers>,
    &'static str,
    Option<multiprocess::Live>,
);

fn start_controllers(
    a: &RunArgs,
    world: &World,
    out: &mut output::RunOutput,
    run_name: &RunName,
    scenario_path: String,
) -> Result<Option<Started>> {
    let Some(m) = a.mode else {
        return Ok(Some((Box::new(run::InProcess), "in-process", None)));
    };
    let mp = process_options(a, world, m, run_name, scenario_path);
    let timing = mp.timing;
    out.open_events()?;
    if !a.quiet {
        eprintln!(
            "world: run `{run_name}` ({}), waiting for {} agents{}",
            timing.name(),
            world.n(),
            if world.scenario.leader.is_some() {
                " and the leader"
            } else {
                ""
            }
        );
    }
    let ctl = match MultiProcess::start(world, mp, &signal::requested) {
        Ok(c) => c,
        Err(_) if signal::requested() => {
            // Ctrl-C before the first step: a clean stop, as later on
            eprintln!(
                "world: stopped while waiting for the agents; nothing was simulated ({} holds the empty files)",
                a.out.display()
            );
            return Ok(None);
        }
        Err(e) => return Err(e),
    };
    let live = Some(ctl.live());
    Ok(Some((Box::new(ctl), timing.name(), live)))
}

/// The multi-process side's options from the command line and the scenario.
fn process_options(
    a: &RunArgs,
    world: &World,
    m: Mode,
    run_name: &RunName,
    scenario_path: String,
) -> multiprocess::Options {
    let timing = match m {
        Mode::Lockstep => Timing::Lockstep,
        Mode::Realtime => Timing::Realtime {
            period: Duration::from_secs_f64(world.scenario.step),
            margin: Duration::from_secs_f64(a.margin_ms / 1000.0),
        },
    };
    multiprocess::Options {
        run: run_name.clone(),
        timing,
        startup_timeout: Duration::from_secs_f64(a.startup_timeout),
        stall_check: Duration::from_millis(50),
        lost: a.lost.unwrap_or(world.scenario.file.processes.lost),
        brake_time: world.scenario.file.processes.brake_time,
        latency_dir: Some(a.out.clone()),
        answer_timeout: Duration::from_secs(1),
        batch_agents: a.agent_sched.batch(timing),
        spin: a.spin_us.map_or_else(
            || multiprocess::Options::default_spin(timing, world.n()),
            |us| Duration::from_micros(us.into()),
        ),
        unresponsive_after: a
            .unresponsive_after
            .unwrap_or_else(|| multiprocess::Options::default_unresponsive_after(timing)),
        window: a
            .window
            .unwrap_or_else(|| dispatch::default_window(m == Mode::Realtime, world.n())),
        scenario_path,
    }
}

/// After the run: its summary, its figures (--plot), what went wrong.
fn report(a: &RunArgs, outcome: &run::Outcome) {
    if !a.quiet {
        print!("{}", run::describe(&outcome.summary));
        println!("  output: {}", a.out.display());
    }
    // after the summary: the figures describe the run just reported
    if a.plot {
        match world::plot::plot_run_report(&a.out, &world::plot::PlotOptions::default()) {
            // (the default snapshot times past a short run's end are
            // drawn at its end without a word: nobody asked for them)
            Ok(p) if !a.quiet => println!(
                "  figures: {} in {}",
                p.count(),
                a.out.join("figures").display()
            ),
            Ok(_) => {}
            Err(e) => eprintln!("warning: the figures could not be drawn: {e}"),
        }
    }
    if let Some(e) = &outcome.write_error {
        eprintln!(
            "error: {e}; the run stopped, every file ends at step {} (see {})",
            last_step(&a.out),
            a.out.join("summary.json").display()
        );
    }
    if let Some(d) = &outcome.summary.diverged {
        eprintln!(
            "error: {d}; the log up to t = {} s is kept in {}",
            outcome.summary.t_end,
            a.out.display()
        );
    }
}

/// `--view`: the live view's server, its address printed (even with
/// --quiet: it was asked for).
fn start_view(
    addr: Option<std::net::SocketAddr>,
    sc: &flock::Scenario,
) -> Result<Option<world::view::LiveFeed>> {
    let Some(addr) = addr else { return Ok(None) };
    let v = world::view::LiveFeed::start(addr, sc)?;
    eprintln!("world: live view at http://{}/", v.addr());
    Ok(Some(v))
}

/// Releases the run name on every way out of `world run`.
struct ReleaseRun(RunName);

impl Drop for ReleaseRun {
    fn drop(&mut self) {
        registry::release(&self.0);
    }
}

/// The step `summary.json` says every file ends at.
fn last_step(dir: &std::path::Path) -> String {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["last_step"].as_u64())
        .map_or("none".into(), |k| k.to_string())
}
