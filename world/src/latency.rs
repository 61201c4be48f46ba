//! Latency of the control loop of a multi-process run, per step and per
//! agent, aggregated in HDR histograms.
//!
//! Segments (CLOCK_MONOTONIC, shared by the processes of one host):
//! - `to_agent`: world publishes the neighbourhood → agent receives it;
//! - `compute`: agent receives → agent publishes its torque;
//! - `to_world`: agent publishes → world receives the torque;
//! - `round_trip`: world publishes → world receives the torque;
//!
//! for an agent on another host, behind the Zenoh bridges, `to_agent` and
//! `to_world` each hold half of the bridges' round trip, and its hops are
//! segments of their own, every one measured on one host's clock:
//! `world_to_bridge`, `bridges_round_trip` (both directions between the
//! bridges), `bridge_to_agent`, `agent_to_bridge`, `bridge_to_world`;
//!
//! and per step: `world_compute` (links, β-agents, metrics, logging, RK4:
//! everything but waiting for the processes), `wait` (neighbourhoods out →
//! last torque in, or the deadline), and in realtime mode `start_late`
//! (how late the step began against its absolute time).
//!
//! Written to `latency.json` (count, mean, p50, p90, p99, p99.9, max of each
//! segment, for the run and per agent) and `latency.csv` (one row per step).

use crate::output::CsvOut;
pub use crate::report::Stats;
use flock_transport::msg::BridgeHops;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::collections::BTreeMap;

/// Histogram of durations in nanoseconds (1 ns … 100 s).
#[derive(Debug, Clone)]
pub struct Hist(Histogram<u64>);

impl Hist {
    pub fn new(sigfig: u8) -> Self {
        Hist(Histogram::new_with_bounds(1, 100_000_000_000, sigfig).expect("valid bounds"))
    }
    pub fn record_ns(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }
    pub fn stats(&self) -> Option<Stats> {
        let h = &self.0;
        if h.is_empty() {
            return None;
        }
        let us = |v: u64| v as f64 / 1e3;
        Some(Stats {
            count: h.len(),
            mean_us: h.mean() / 1e3,
            p50_us: us(h.value_at_quantile(0.5)),
            p90_us: us(h.value_at_quantile(0.9)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        })
    }
}

/// The four per-agent segments, and the bridges' hops of the exchanges
/// that crossed to another host.
#[derive(Debug, Clone)]
struct Segments {
    to_agent: Hist,
    compute: Hist,
    to_world: Hist,
    round_trip: Hist,
    hops: Option<Box<HopSegments>>,
}

/// The hops of an exchange through the Zenoh bridges: world → bridge,
/// bridge ⇄ bridge (both ways: the hosts' clocks are never compared),
/// bridge → agent, agent → bridge, bridge → world.
#[derive(Debug, Clone)]
struct HopSegments {
    world_to_bridge: Hist,
    bridges_round_trip: Hist,
    bridge_to_agent: Hist,
    agent_to_bridge: Hist,
    bridge_to_world: Hist,
}

impl HopSegments {
    fn new(sigfig: u8) -> Self {
        Self {
            world_to_bridge: Hist::new(sigfig),
            bridges_round_trip: Hist::new(sigfig),
            bridge_to_agent: Hist::new(sigfig),
            agent_to_bridge: Hist::new(sigfig),
            bridge_to_world: Hist::new(sigfig),
        }
    }
    fn record(&mut self, h: &BridgeHops, world_receive: u64) {
        self.world_to_bridge.record_ns(h.world_to_bridge);
        self.bridges_round_trip.record_ns(h.bridges_round_trip);
        self.bridge_to_agent.record_ns(h.bridge_to_agent);
        self.agent_to_bridge.record_ns(h.agent_to_bridge);
        self.bridge_to_world
            .record_ns(world_receive.saturating_sub(h.t_bridge_receive_ns));
    }
    fn named(&self) -> [(&'static str, &Hist); 5] {
        [
            ("world_to_bridge", &self.world_to_bridge),
            ("bridges_round_trip", &self.bridges_round_trip),
            ("bridge_to_agent", &self.bridge_to_agent),
            ("agent_to_bridge", &self.agent_to_bridge),
            ("bridge_to_world", &self.bridge_to_world),
        ]
    }
}

impl Segments {
    fn new(sigfig: u8) -> Self {
        Self {
            to_agent: Hist::new(sigfig),
            compute: Hist::new(sigfig),
            to_world: Hist::new(sigfig),
            round_trip: Hist::new(sigfig),
            hops: None,
        }
    }
    fn record(&mut self, t: &Timestamps, hops: Option<&BridgeHops>) {
        if let Some(h) = hops {
            let sigfig = self.round_trip.0.sigfig();
            self.hops
                .get_or_insert_with(|| Box::new(HopSegments::new(sigfig)))
                .record(h, t.world_receive);
        }
        self.to_agent
            .record_ns(t.agent_receive.saturating_sub(t.world_publish));
        self.compute
            .record_ns(t.agent_publish.saturating_sub(t.agent_receive));
        self.to_world
            .record_ns(t.world_receive.saturating_sub(t.agent_publish));
        self.round_trip
            .record_ns(t.world_receive.saturating_sub(t.world_publish));
    }
    fn stats(&self) -> BTreeMap<&'static str, Stats> {
        [
            ("to_agent", &self.to_agent),
            ("compute", &self.compute),
            ("to_world", &self.to_world),
            ("round_trip", &self.round_trip),
        ]
        .into_iter()
        .chain(self.hops.iter().flat_map(|h| h.named()))
        .filter_map(|(k, h)| h.stats().map(|s| (k, s)))
        .collect()
    }
}

/// The four instants of one exchange \[ns, CLOCK_MONOTONIC\].
#[derive(Debug, Clone, Copy)]
pub struct Timestamps {
    pub world_publish: u64,
    pub agent_receive: u64,
    pub agent_publish: u64,
    pub world_receive: u64,
}

/// `latency.json`.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    pub timing: String,
    /// Neighbourhoods out at once: `all` or a count.
    pub dispatch_window: String,
    pub steps: u64,
    /// Steps at which every live agent's torque arrived before the deadline.
    pub steps_meeting_deadline: u64,
    /// Per run: the agent segments and the world's per-step figures.
    pub run: BTreeMap<&'static str, Stats>,
    pub per_agent: BTreeMap<u32, BTreeMap<&'static str, Stats>>,
}

/// `latency.csv`, its header written at once.
pub fn csv_file(path: &std::path::Path) -> anyhow::Result<CsvOut> {
    crate::output::csv_out_headed::<Row>(path)
}

/// One row of `latency.csv`.
#[derive(Debug, Default, Serialize)]
struct Row {
    step: u64,
    start_late_us: Option<f64>,
    world_compute_us: Option<f64>,
    wait_us: f64,
    round_trip_p50_us: Option<f64>,
    round_trip_max_us: Option<f64>,
    to_agent_max_us: Option<f64>,
    compute_max_us: Option<f64>,
    to_world_max_us: Option<f64>,
    answered: usize,
    missed: usize,
    lost: usize,
    met_deadline: bool,
}

/// Collects every exchange of a run.
pub struct LatencyRecorder {
    timing: String,
    window: String,
    run: Segments,
    per_agent: Vec<(u32, Segments)>,
    world_compute: Hist,
    wait: Hist,
    start_late: Hist,
    csv: Option<CsvOut>,
    row: Option<Row>,
    step_rt: Vec<u64>,
    step_max: [u64; 3],
    steps: u64,
    met: u64,
}

impl LatencyRecorder {
    pub fn new(timing: &str, window: &str, ids: &[u32], csv: Option<CsvOut>) -> Self {
        Self {
            timing: timing.into(),
            window: window.into(),
            run: Segments::new(3),
            per_agent: ids.iter().map(|&id| (id, Segments::new(2))).collect(),
            world_compute: Hist::new(3),
            wait: Hist::new(3),
            start_late: Hist::new(3),
            csv,
            row: None,
            step_rt: Vec::new(),
            step_max: [0; 3],
            steps: 0,
            met: 0,
        }
    }

    /// A torque of this step arrived from agent `a` (index).
    /// `hops`: the bridges' hops when it came from another host.
    pub fn exchange(&mut self, a: usize, t: Timestamps, hops: Option<BridgeHops>) {
        self.run.record(&t, hops.as_ref());
        self.per_agent[a].1.record(&t, hops.as_ref());
        self.step_rt
            .push(t.world_receive.saturating_sub(t.world_publish));
        let seg = [
            t.agent_receive.saturating_sub(t.world_publish),
            t.agent_publish.saturating_sub(t.agent_receive),
            t.world_receive.saturating_sub(t.agent_publish),
        ];
        for (m, s) in self.step_max.iter_mut().zip(seg) {
            *m = (*m).max(s);
        }
    }

    /// The exchange part of step k is over.
    pub fn step(
        &mut self,
        k: u64,
        start_late_ns: Option<u64>,
        wait_ns: u64,
        answered: usize,
        missed: usize,
        lost: usize,
    ) {
        if let Some(l) = start_late_ns {
            self.start_late.record_ns(l);
        }
        self.wait.record_ns(wait_ns);
        self.step_rt.sort_unstable();
        let us = |v: u64| v as f64 / 1e3;
        let any = !self.step_rt.is_empty();
        self.row = Some(Row {
            step: k,
            start_late_us: start_late_ns.map(us),
            world_compute_us: None,
            wait_us: us(wait_ns),
            round_trip_p50_us: any.then(|| us(self.step_rt[self.step_rt.len() / 2])),
            round_trip_max_us: self.step_rt.last().map(|&v| us(v)),
            to_agent_max_us: any.then(|| us(self.step_max[0])),
            compute_max_us: any.then(|| us(self.step_max[1])),
            to_world_max_us: any.then(|| us(self.step_max[2])),
            answered,
            missed,
            lost,
            met_deadline: missed == 0,
        });
        self.steps += 1;
        if missed == 0 {
            self.met += 1;
        }
        self.step_rt.clear();
        self.step_max = [0; 3];
    }

    /// The world's own work of the step (called once the step is done);
    /// writes its row.
    pub fn world_time(&mut self, ns: u64) -> anyhow::Result<()> {
        self.world_compute.record_ns(ns);
        if let (Some(mut row), Some(c)) = (self.row.take(), self.csv.as_mut()) {
            row.world_compute_us = Some(ns as f64 / 1e3);
            c.serialize(row)?;
            c.commit(false)?;
        }
        Ok(())
    }

    /// `latency.csv`'s file, to be written with the run's other files (it
    /// then only marks its steps itself).
    pub fn files(&mut self) -> Vec<crate::output::BlockFile> {
        self.csv
            .as_mut()
            .and_then(|c| c.block_file().ok())
            .into_iter()
            .collect()
    }

    pub fn finish(&mut self) -> anyhow::Result<()> {
        if let (Some(row), Some(c)) = (self.row.take(), self.csv.as_mut()) {
            c.serialize(row)?;
        }
        if let Some(c) = self.csv.as_mut() {
            c.commit(true)?;
        }
        Ok(())
    }

    pub fn report(&self) -> LatencyReport {
        let mut run = self.run.stats();
        for (k, h) in [
            ("world_compute", &self.world_compute),
            ("wait", &self.wait),
            ("start_late", &self.start_late),
        ] {
            if let Some(s) = h.stats() {
                run.insert(k, s);
            }
        }
        LatencyReport {
            timing: self.timing.clone(),
            dispatch_window: self.window.clone(),
            steps: self.steps,
            steps_meeting_deadline: self.met,
            run,
            per_agent: self
                .per_agent
                .iter()
                .map(|(id, s)| (*id, s.stats()))
                .filter(|(_, s)| !s.is_empty())
                .collect(),
        }
    }
}

/// The segments of a step in a report's run figures, in the order printed.
pub const SEGMENTS: [&str; 12] = [
    "to_agent",
    "compute",
    "to_world",
    "round_trip",
    "world_to_bridge",
    "bridges_round_trip",
    "bridge_to_agent",
    "agent_to_bridge",
    "bridge_to_world",
    "wait",
    "world_compute",
    "start_late",
];

/// A readable table of a report's run figures.
pub fn table(r: &LatencyReport) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    writeln!(
        o,
        "  latency ({}, window {}, {} steps, {} of them with a deadline miss) [µs]:",
        r.timing,
        r.dispatch_window,
        r.steps,
        r.steps - r.steps_meeting_deadline.min(r.steps)
    )
    .ok();
    writeln!(
        o,
        "    {:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
        "segment", "count", "mean", "p50", "p90", "p99", "p99.9", "max"
    )
    .ok();
    for key in SEGMENTS {
        if let Some(s) = r.run.get(key) {
            writeln!(
                o,
                "    {:<18} {:>9} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1}",
                key, s.count, s.mean_us, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us
            )
            .ok();
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_figures() {
        let mut h = Hist::new(3);
        for us in 1..=1000u64 {
            h.record_ns(us * 1000);
        }
        let s = h.stats().unwrap();
        assert_eq!(s.count, 1000);
        assert!((s.p50_us - 500.0).abs() < 1.0, "{s:?}");
        assert!((s.p99_us - 990.0).abs() < 1.5, "{s:?}");
        assert!((s.max_us - 1000.0).abs() < 1.0);
        assert!((s.mean_us - 500.5).abs() < 1.0);
        assert!(Hist::new(3).stats().is_none());
    }

    #[test]
    fn segments_of_an_exchange() {
        let mut r = LatencyRecorder::new("lockstep", "all", &[1, 2], None);
        r.exchange(
            0,
            Timestamps {
                world_publish: 1_000_000,
                agent_receive: 1_010_000,
                agent_publish: 1_012_000,
                world_receive: 1_030_000,
            },
            None,
        );
        r.step(0, None, 40_000, 1, 1, 0);
        let rep = r.report();
        assert_eq!(rep.steps, 1);
        assert_eq!(rep.steps_meeting_deadline, 0);
        let rt = rep.run["round_trip"];
        assert!((rt.p50_us - 30.0).abs() < 0.1, "{rt:?}");
        assert!((rep.run["to_agent"].p50_us - 10.0).abs() < 0.1);
        assert!((rep.run["compute"].p50_us - 2.0).abs() < 0.1);
        assert!((rep.run["to_world"].p50_us - 18.0).abs() < 0.1);
        assert!(rep.per_agent.contains_key(&1) && !rep.per_agent.contains_key(&2));
        assert!(table(&rep).contains("round_trip"));
        assert!(
            !rep.run.contains_key("bridges_round_trip"),
            "no bridge, no hops"
        );
    }

    #[test]
    fn the_hops_of_a_bridged_exchange_are_segments_of_their_own() {
        let mut r = LatencyRecorder::new("realtime", "all", &[1, 2], None);
        let hops = BridgeHops {
            world_to_bridge: 20_000,
            bridges_round_trip: 300_000,
            bridge_to_agent: 15_000,
            agent_to_bridge: 12_000,
            t_bridge_receive_ns: 1_500_000,
        };
        let t = Timestamps {
            world_publish: 1_000_000,
            agent_receive: 1_185_000,
            agent_publish: 1_190_000,
            world_receive: 1_525_000,
        };
        r.exchange(1, t, Some(hops));
        r.step(0, None, 40_000, 1, 0, 0);
        let rep = r.report();
        let p50 = |k: &str| rep.per_agent[&2][k].p50_us;
        assert!((p50("world_to_bridge") - 20.0).abs() < 0.1);
        // per agent: two significant figures
        assert!((p50("bridges_round_trip") - 300.0).abs() < 3.0);
        assert!((p50("bridge_to_agent") - 15.0).abs() < 0.1);
        assert!((p50("agent_to_bridge") - 12.0).abs() < 0.1);
        assert!((p50("bridge_to_world") - 25.0).abs() < 0.1);
        assert!((rep.run["round_trip"].p50_us - 525.0).abs() < 0.5);
        assert!(table(&rep).contains("bridges_round_trip"));
    }

    #[test]
    fn the_table_counts_the_steps_with_a_miss_as_the_summary_does() {
        let mut r = LatencyRecorder::new("realtime", "4", &[1, 2], None);
        // three steps, one of them with a miss
        r.step(0, None, 1_000, 2, 0, 0);
        r.step(1, None, 1_000, 1, 1, 0);
        r.step(2, None, 1_000, 2, 0, 0);
        let rep = r.report();
        assert_eq!(rep.steps_meeting_deadline, 2);
        let t = table(&rep);
        assert!(t.contains("3 steps, 1 of them with a deadline miss"), "{t}");
    }
}
