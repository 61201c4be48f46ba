//! `flockbench losses`: what the loss of one agent costs the others in a
//! realtime run (issue 13, item 6).
//!
//! A real flock (`world run --mode realtime`, the leader and one `agent`
//! per robot, the binaries next to this one) runs a scenario while one
//! agent after another is SIGKILLed on a fixed schedule and restarted a
//! little later. From the run's own `events.csv` and `latency.csv` it then
//! counts, for each loss the world logged (`agent_lost` at step L), how many
//! of the *other* live agents missed the deadline of step L (the step whose
//! wait noticed the loss) and of step L + 1 (the step right after it), and
//! how late those steps started. A loss handled off the step's critical
//! path costs the others nothing: their misses there are those of any step.

use crate::common::{bin, machine, tmp, Agents};
use anyhow::{bail, Context, Result};
use flock_transport::{self as fipc, RunName};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What to run and how often to kill.
#[derive(clap::Args)]
pub struct LossArgs {
    /// The scenario (realtime; its duration grows to fit the kills).
    #[arg(long, default_value = "scenarios/thesis-ch7.toml")]
    scenario: PathBuf,
    /// How many agents to kill, one at a time.
    #[arg(long, default_value_t = 24)]
    kills: usize,
    /// Seconds between two kills.
    #[arg(long, default_value_t = 0.75)]
    every: f64,
    /// Seconds after a kill until that agent is started again.
    #[arg(long, default_value_t = 0.3)]
    restart_after: f64,
    /// Seconds of run before the first kill.
    #[arg(long, default_value_t = 1.0)]
    first_at: f64,
    /// Keep the run's folder (printed) instead of removing it.
    #[arg(long)]
    keep: bool,
}

/// One loss the world logged and what the other agents did around it.
#[derive(Debug, Clone, PartialEq)]
pub struct Loss {
    pub step: u64,
    pub robot: u32,
    /// Other agents live at the step after the loss.
    pub others: usize,
    /// How many of them missed step L, and step L + 1.
    pub missed_at: usize,
    pub missed_after: usize,
    /// Start lateness of step L + 1 \[ms\].
    pub late_after_ms: f64,
}

/// A run's events as (step, kind, robot) rows.
type Events = Vec<(u64, String, Option<u32>)>;

pub fn losses(a: &LossArgs) -> Result<()> {
    if !(a.restart_after > 0.0 && a.restart_after < a.every) {
        bail!("--restart-after must lie between 0 and --every");
    }
    let dir = tmp("losses")?;
    let scen = longer_scenario(a, &dir)?;
    let sc = flock_transport::load_scenario(&scen)?;
    let out = dir.join("out");
    let run = RunName::new(&format!("bench-{}-losses", std::process::id()))?;
    let wall = Instant::now();
    let killed = run_with_kills(a, &sc, &scen, &run, &out)?;
    fipc::cleanup::clean_run(&run);
    let ev = read_events(&out.join("events.csv"))?;
    let late = start_lateness(&out.join("latency.csv"))?;
    let found = analyse(&ev, &late, &sc.ids);
    print_report(a, &sc, killed, &found, &ev, &late, wall.elapsed());
    if a.keep {
        println!("run folder: {}", out.display());
    } else {
        std::fs::remove_dir_all(&dir).ok();
    }
    Ok(())
}

/// The scenario, lasting long enough for every kill and one more second.
fn longer_scenario(a: &LossArgs, dir: &Path) -> Result<PathBuf> {
    let text = std::fs::read_to_string(&a.scenario)
        .with_context(|| format!("cannot read {}", a.scenario.display()))?;
    let mut doc: toml_edit::DocumentMut = text.parse()?;
    let need = a.first_at + a.kills as f64 * a.every + 1.0;
    let has = doc
        .get("duration")
        .and_then(|d| d.as_float())
        .unwrap_or(0.0);
    if has < need {
        doc["duration"] = toml_edit::value(need.ceil());
    }
    let p = dir.join("scenario.toml");
    std::fs::write(&p, doc.to_string())?;
    Ok(p)
}

fn quiet(c: &mut Command) -> &mut Command {
    c.stdin(Stdio::null()).stdout(Stdio::null())
}

fn agent(agent: &Path, run: &RunName, id: u32) -> Result<Child> {
    quiet(Command::new(agent).args([
        "--run",
        run.as_str(),
        "--id",
        &id.to_string(),
        "--wait-world",
        "60",
    ]))
    .spawn()
    .context("starting an agent")
}

/// The world process of the run, in realtime mode.
fn start_world(scen: &Path, run: &RunName, out: &Path) -> Result<Child> {
    quiet(Command::new(bin("world")?).arg("run").arg(scen).args([
        "--mode",
        "realtime",
        "--run",
        run.as_str(),
        "--quiet",
        "--force",
    ]))
    .arg("--out")
    .arg(out)
    .spawn()
    .context("starting the world")
}

/// Waits until the run has started: its first rows are out.
fn wait_started(world: &mut Child, out: &Path) -> Result<()> {
    let started = Instant::now();
    while std::fs::metadata(out.join("metrics.csv")).map_or(0, |m| m.len()) < 200 {
        if world.try_wait()?.is_some() || started.elapsed() > Duration::from_secs(120) {
            bail!("the world did not start its run");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// Kills and restarts agents on the schedule of `a` while the world runs;
/// returns the number of kills made.
fn kill_on_schedule(
    a: &LossArgs,
    ids: &[u32],
    world: &mut Child,
    agents: &mut BTreeMap<u32, Child>,
    agent_bin: &Path,
    run: &RunName,
) -> Result<usize> {
    let t0 = Instant::now();
    let at = |s: f64| t0 + Duration::from_secs_f64(s);
    let mut kills = 0;
    for i in 0..a.kills {
        // a fixed stride through the ids: every robot is hit in turn
        let id = ids[(i * 3) % ids.len()];
        let kill_at = at(a.first_at + i as f64 * a.every);
        sleep_until(kill_at);
        if world.try_wait()?.is_some() {
            break;
        }
        if let Some(mut c) = agents.remove(&id) {
            let _ = c.kill();
            let _ = c.wait();
            kills += 1;
        }
        sleep_until(kill_at + Duration::from_secs_f64(a.restart_after));
        agents.insert(id, agent(agent_bin, run, id)?);
    }
    Ok(kills)
}

/// Runs the flock, kills and restarts agents on schedule; returns the
/// number of kills made.
fn run_with_kills(
    a: &LossArgs,
    sc: &flock::Scenario,
    scen: &Path,
    run: &RunName,
    out: &Path,
) -> Result<usize> {
    let agent_bin = bin("agent")?;
    let mut world = Agents(vec![start_world(scen, run, out)?]);
    let mut others = Agents(Vec::new());
    if sc.leader.is_some() {
        others.0.push(
            quiet(Command::new(bin("leader")?).args(["--run", run.as_str(), "--wait-world", "60"]))
                .arg("--scenario")
                .arg(scen)
                .spawn()
                .context("starting the leader")?,
        );
    }
    let mut agents = BTreeMap::new();
    for &id in &sc.ids {
        agents.insert(id, agent(&agent_bin, run, id)?);
    }
    wait_started(&mut world.0[0], out)?;
    let kills = kill_on_schedule(a, &sc.ids, &mut world.0[0], &mut agents, &agent_bin, run)?;
    let end = Instant::now() + Duration::from_secs(120);
    while world.0[0].try_wait()?.is_none() {
        if Instant::now() > end {
            bail!("the world did not finish");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = world.0.remove(0).wait()?;
    // the world told its processes to stop; give them a moment, then kill
    others.0.extend(agents.into_values());
    let end = Instant::now() + Duration::from_secs(10);
    for c in &mut others.0 {
        while c.try_wait()?.is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    drop(others);
    if !st.success() {
        bail!("the world ended with {st}");
    }
    Ok(kills)
}

fn sleep_until(t: Instant) {
    let now = Instant::now();
    if t > now {
        std::thread::sleep(t - now);
    }
}

fn read_events(p: &Path) -> Result<Events> {
    let mut rd = csv::Reader::from_path(p).with_context(|| format!("{}", p.display()))?;
    let mut ev = Vec::new();
    for r in rd.records() {
        let r = r?;
        ev.push((r[0].parse()?, r[2].to_string(), r[3].parse().ok()));
    }
    Ok(ev)
}

/// Step → how late it started \[ms\], from `latency.csv`.
fn start_lateness(p: &Path) -> Result<BTreeMap<u64, f64>> {
    let mut rd = csv::Reader::from_path(p).with_context(|| format!("{}", p.display()))?;
    let hdr = rd.headers()?.clone();
    let col = hdr
        .iter()
        .position(|h| h == "start_late_us")
        .context("latency.csv has no start_late_us")?;
    let mut m = BTreeMap::new();
    for r in rd.records() {
        let r = r?;
        m.insert(r[0].parse()?, r[col].parse::<f64>().unwrap_or(0.0) / 1e3);
    }
    Ok(m)
}

/// For each `agent_lost` event: the other agents live at the step after it
/// and how many of them missed that step and the loss step.
pub fn analyse(ev: &Events, late: &BTreeMap<u64, f64>, ids: &[u32]) -> Vec<Loss> {
    let misses: BTreeSet<(u64, u32)> = ev
        .iter()
        .filter(|e| e.1 == "deadline_miss")
        .filter_map(|e| e.2.map(|r| (e.0, r)))
        .collect();
    let mut out = Vec::new();
    for (i, e) in ev.iter().enumerate() {
        let (Some(robot), "agent_lost") = (e.2, e.1.as_str()) else {
            continue;
        };
        let step = e.0;
        let gone = lost_at(&ev[..=i], step + 1);
        let others: Vec<u32> = ids
            .iter()
            .copied()
            .filter(|&r| r != robot && !gone.contains(&r))
            .collect();
        let count = |k: u64| others.iter().filter(|&&r| misses.contains(&(k, r))).count();
        out.push(Loss {
            step,
            robot,
            others: others.len(),
            missed_at: count(step),
            missed_after: count(step + 1),
            late_after_ms: late.get(&(step + 1)).copied().unwrap_or(0.0),
        });
    }
    out
}

/// Robots without a live agent at step `k`, from the events up to the one at hand.
fn lost_at(ev: &[(u64, String, Option<u32>)], k: u64) -> BTreeSet<u32> {
    let mut gone = BTreeSet::new();
    for (s, kind, r) in ev {
        let Some(r) = *r else { continue };
        if *s > k {
            break;
        }
        match kind.as_str() {
            "agent_lost" | "agent_unresponsive" => {
                gone.insert(r);
            }
            "agent_rejoined" => {
                gone.remove(&r);
            }
            _ => {}
        }
    }
    gone
}

fn print_report(
    a: &LossArgs,
    sc: &flock::Scenario,
    kills: usize,
    found: &[Loss],
    ev: &Events,
    late: &BTreeMap<u64, f64>,
    wall: Duration,
) {
    println!(
        "losses in realtime {} ({} agents): {kills} kills, one every {} s, restart after {} s; {}",
        sc.name,
        sc.ids.len(),
        a.every,
        a.restart_after,
        machine()
    );
    println!(
        "{:>6} {:>6} {:>7} {:>12} {:>14} {:>16}",
        "step", "robot", "others", "missed at L", "missed at L+1", "L+1 late (ms)"
    );
    for l in found {
        println!(
            "{:>6} {:>6} {:>7} {:>12} {:>14} {:>16.2}",
            l.step, l.robot, l.others, l.missed_at, l.missed_after, l.late_after_ms
        );
    }
    let all_missed = |f: fn(&Loss) -> usize| {
        found
            .iter()
            .filter(|l| l.others > 0 && f(l) == l.others)
            .count()
    };
    let sum = |f: fn(&Loss) -> usize| found.iter().map(f).sum::<usize>();
    let misses = ev.iter().filter(|e| e.1 == "deadline_miss").count();
    println!(
        "{} losses logged; every other agent missed step L+1 after {} of them, step L after {}; \
         other agents' misses: {} at L, {} at L+1 (of {} each); run: {misses} misses in {} steps, {:.1} s",
        found.len(),
        all_missed(|l| l.missed_after),
        all_missed(|l| l.missed_at),
        sum(|l| l.missed_at),
        sum(|l| l.missed_after),
        sum(|l| l.others),
        late.len(),
        wall.as_secs_f64()
    );
    // the machine's own lateness, for comparison: steps that started more
    // than 1 ms late, after a loss and elsewhere
    let after: BTreeSet<u64> = found.iter().map(|l| l.step + 1).collect();
    let over = |ks: &mut dyn Iterator<Item = &f64>| {
        let v: Vec<_> = ks.collect();
        let n = v.iter().filter(|&&&ms| ms > 1.0).count();
        format!(
            "{n} of {} ({:.1} %)",
            v.len(),
            100.0 * n as f64 / v.len().max(1) as f64
        )
    };
    println!(
        "steps starting > 1 ms late: {} after a loss, {} elsewhere",
        over(&mut late.iter().filter(|e| after.contains(e.0)).map(|e| e.1)),
        over(&mut late.iter().filter(|e| !after.contains(e.0)).map(|e| e.1)),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(k: u64, kind: &str, r: u32) -> (u64, String, Option<u32>) {
        (k, kind.to_string(), Some(r))
    }

    #[test]
    fn counts_the_other_live_agents_misses_at_and_after_a_loss() {
        let ev = vec![
            e(10, "agent_lost", 2),
            e(10, "deadline_miss", 2),
            e(10, "deadline_miss", 1),
            e(11, "deadline_miss", 1),
            e(11, "deadline_miss", 3),
            e(20, "agent_rejoined", 2),
            e(30, "agent_lost", 1),
            e(31, "deadline_miss", 3),
        ];
        let late = BTreeMap::from([(11, 4.0), (31, 0.5)]);
        let found = analyse(&ev, &late, &[1, 2, 3]);
        assert_eq!(
            found,
            vec![
                Loss {
                    step: 10,
                    robot: 2,
                    others: 2,
                    missed_at: 1,
                    missed_after: 2,
                    late_after_ms: 4.0
                },
                Loss {
                    step: 30,
                    robot: 1,
                    others: 2,
                    missed_at: 0,
                    missed_after: 1,
                    late_after_ms: 0.5
                },
            ]
        );
    }
}
