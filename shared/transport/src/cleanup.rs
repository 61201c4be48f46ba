//! What dead processes leave behind, and how a run leaves nothing.

use super::config::{run_config, RunName};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// Removes the stale resources of every dead node of run `run` (a killed
/// process leaves its shared memory until someone does this, iceoryx2
/// #601). Failures are ignored: a concurrent clean-up may hold the node
/// (#1578) and the next call retries. Returns the names of the dead nodes
/// cleaned up.
pub fn cleanup_dead_nodes(run: &RunName) -> Vec<String> {
    let cfg = run_config();
    let prefix = format!("{}/", run.as_str());
    let mut cleaned = Vec::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Dead(dead) = state {
            let name = dead
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            if name.starts_with(&prefix) && dead.try_remove_stale_resources().is_ok() {
                cleaned.push(name);
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Names of the live nodes of run `run` (`<run>/world`, `<run>/agent-3`, …).
pub fn live_nodes(run: &RunName) -> Vec<String> {
    let cfg = run_config();
    let prefix = format!("{}/", run.as_str());
    let mut out = Vec::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Alive(v) = state {
            if let Some(d) = v.details().as_ref() {
                let name = d.name().to_string();
                if name.starts_with(&prefix) {
                    out.push(name);
                }
            }
        }
        CallbackProgression::Continue
    });
    out
}

/// Everything of run `run` that still exists: services named
/// `flock/<run>/…` and nodes named `<run>/…`, alive or dead. Empty after a
/// clean run.
pub fn leftovers(run: &RunName) -> Vec<String> {
    let cfg = run_config();
    let mut out = Vec::new();
    let svc_prefix = run.service("");
    let _ = ipc::Service::list(&cfg, |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(&svc_prefix) {
            out.push(format!("service {name}"));
        }
        CallbackProgression::Continue
    });
    let node_prefix = format!("{}/", run.as_str());
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        let (kind, name) = match &state {
            NodeState::Alive(v) => (
                "live node",
                v.details().as_ref().map(|d| d.name().to_string()),
            ),
            NodeState::Dead(v) => (
                "dead node",
                v.details().as_ref().map(|d| d.name().to_string()),
            ),
            _ => ("node", None),
        };
        if let Some(name) = name {
            if name.starts_with(&node_prefix) {
                out.push(format!("{kind} {name}"));
            }
        }
        CallbackProgression::Continue
    });
    out.sort();
    out
}

/// Removes what a run left: dead nodes' resources, then every service of
/// the run that no live node uses any more. For `world clean` and scripts.
pub fn clean_run(run: &RunName) -> Vec<String> {
    let mut done: Vec<String> = cleanup_dead_nodes(run)
        .into_iter()
        .map(|n| format!("cleaned dead node {n}"))
        .collect();
    // a killed world cannot remove its registry entry
    match super::registry::read(run) {
        Ok(Some(rec)) if !rec.is_alive() => {
            super::registry::remove_entry(run);
            done.push(format!(
                "removed the registry entry of dead world pid {}",
                rec.pid
            ));
        }
        // what a world left without its record (its published pids)
        Ok(None) if super::registry::run_dir(run).exists() => {
            super::registry::remove_entry(run);
            done.push("removed a registry folder without a record".into());
        }
        _ => {}
    }
    if !live_nodes(run).is_empty() {
        return done;
    }
    let cfg = run_config();
    let mut names = Vec::new();
    let svc_prefix = run.service("");
    let _ = ipc::Service::list(&cfg, |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(&svc_prefix) {
            names.push(name);
        }
        CallbackProgression::Continue
    });
    if names.is_empty() {
        return done;
    }
    if let Ok(node) = super::config::node(run, "cleaner") {
        for name in names {
            if let Ok(sn) = ServiceName::new(&name) {
                for pattern in [MessagingPattern::PublishSubscribe, MessagingPattern::Event] {
                    // SAFETY: no live node of the run exists (checked above).
                    if let Ok(true) = unsafe { node.force_remove_service(&sn, pattern) } {
                        done.push(format!("removed stale service {name}"));
                    }
                }
            }
        }
    }
    done
}

/// The run names that have anything in shared memory (nodes or services of
/// this project) or in the run registry.
pub fn runs_present() -> Vec<RunName> {
    let cfg = run_config();
    let mut names = std::collections::BTreeSet::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        let details = match &state {
            NodeState::Alive(v) => v.details().as_ref().map(|d| d.name().to_string()),
            NodeState::Dead(v) => v.details().as_ref().map(|d| d.name().to_string()),
            _ => None,
        };
        if let Some((run, _)) = details.as_deref().and_then(|n| n.split_once('/')) {
            names.insert(run.to_string());
        }
        CallbackProgression::Continue
    });
    let _ = ipc::Service::list(&cfg, |s| {
        let name = s.static_details.name().to_string();
        if let Some(rest) = name.strip_prefix("flock/") {
            if let Some((run, _)) = rest.split_once('/') {
                names.insert(run.to_string());
            }
        }
        CallbackProgression::Continue
    });
    if let Ok(rd) = std::fs::read_dir(super::registry::runtime_dir()) {
        for e in rd.flatten() {
            names.insert(e.file_name().to_string_lossy().into_owned());
        }
    }
    names
        .into_iter()
        .filter_map(|n| RunName::new(&n).ok())
        .collect()
}

/// Removes what dead processes left of every run, whatever its name: the
/// dead nodes' resources everywhere, and the services and registry entry of
/// every run whose world is dead and that has no live process any more
/// (the next world to start does this; so does `world clean --all`). A run
/// with a live world keeps everything but its dead nodes' remains.
pub fn clean_dead_runs() -> Vec<String> {
    let mut done = Vec::new();
    for run in runs_present() {
        if super::registry::live_world_pid(&run).is_some() {
            done.extend(
                cleanup_dead_nodes(&run)
                    .into_iter()
                    .map(|n| format!("cleaned dead node {n}")),
            );
        } else {
            done.extend(
                clean_run(&run)
                    .into_iter()
                    .map(|d| format!("run `{run}`: {d}")),
            );
        }
    }
    done
}
