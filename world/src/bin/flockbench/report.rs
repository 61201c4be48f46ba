//! `flockbench report`: a run's `latency.json` (scripts/latency.sh) set
//! against a floor file of `flockbench floor --json`.

use crate::floor::{print_floor, Floor};
use anyhow::{Context, Result};
use std::path::Path;
use world::latency::SEGMENTS;

/// Prints the floor, then each segment's quantiles and its p99 over the
/// floor's (round trip against the ping-pong, late start against the
/// bare timer).
pub fn report(latency: &Path, floor: &Path) -> Result<()> {
    let l: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(latency).with_context(|| latency.display().to_string())?,
    )?;
    let f: Floor = serde_json::from_str(
        &std::fs::read_to_string(floor).with_context(|| floor.display().to_string())?,
    )?;
    print_floor(&f);
    println!(
        "flock ({}, window {}, {} steps, {} met every deadline) against the floor:",
        l["timing"].as_str().unwrap_or("?"),
        l["dispatch_window"].as_str().unwrap_or("?"),
        l["steps"],
        l["steps_meeting_deadline"]
    );
    segments(&l["run"], &f);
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

/// The table of segments the run logged.
fn segments(run: &serde_json::Value, f: &Floor) {
    let get = |seg: &str, q: &str| run[seg][q].as_f64();
    println!(
        "  {:<14} {:>10} {:>10} {:>10} {:>14}",
        "segment", "p50 µs", "p99 µs", "max µs", "p99 / floor p99"
    );
    for seg in SEGMENTS {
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
}
