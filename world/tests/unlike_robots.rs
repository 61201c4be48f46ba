//! Unlike robots (issue 18, docs/model.md §10), in-process: the world
//! integrates each robot's true parameters and its bounded disturbance,
//! each controller uses its nominal parameters; all of it off is today's
//! run to the byte.

use flock::control::command_at;
use flock::disturbance::Disturbances;
use flock::model::{rk4_step_at, rk4_step_forced_at, RobotState, Torque};
use flock::Scenario;
use std::path::{Path, PathBuf};
use world::output::{LogOptions, RunOutput};
use world::{engine::World, run, Controllers, InProcess};

fn scenario_text(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name),
    )
    .unwrap()
}

/// thesis-ch`c`.toml shortened to 3 s, with `extra` appended.
fn ch(c: u32, extra: &str) -> String {
    let text = scenario_text(&format!("thesis-ch{c}.toml"));
    let text = text.replacen("duration = 20.0", "duration = 3.0", 1);
    assert!(
        text.contains("duration = 3.0"),
        "thesis-ch{c} has duration 20"
    );
    format!("{text}\n{extra}")
}

fn scenario(text: &str) -> Scenario {
    Scenario::from_str(text, Path::new("unlike.toml")).unwrap()
}

/// A fresh temporary folder, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("flock-unlike-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A whole in-process run: trajectory.csv's bytes and summary.json.
fn run_text(text: &str, tag: &str) -> (Vec<u8>, serde_json::Value) {
    let dir = Tmp::new(tag);
    let w = World::new(scenario(text));
    let mut out = RunOutput::create(&dir.0, &w, LogOptions::default()).unwrap();
    run::run(w, &mut InProcess, &mut out, "in-process", &mut (), &|| {
        false
    })
    .unwrap();
    drop(out);
    let traj = std::fs::read(dir.0.join("trajectory.csv")).unwrap();
    let summary = std::fs::read_to_string(dir.0.join("summary.json")).unwrap();
    (traj, serde_json::from_str(&summary).unwrap())
}

/// Step k = 0 of a world: the in-process torques and the world's states
/// before and after the integration.
fn first_step(sc: Scenario) -> (World, Vec<Torque>, Vec<RobotState>) {
    let mut w = World::new(sc);
    w.sense(|_, _, _| {});
    let mut torques = vec![[0.0, 0.0]; w.n()];
    InProcess.torques(&mut w, &mut torques).unwrap();
    let before = w.robots.clone();
    (w, torques, before)
}

const ALL_OFF: &str = "[variation]\nm = 0.0\nd = 0.0\n\n[mismatch]\nrelative = 0.0\n\n\
    [disturbance]\nkind = \"sinusoid\"\nforce = 0.0\ntorque = 0.0\n";

#[test]
fn zero_variation_mismatch_and_disturbance_are_todays_run_to_the_byte() {
    for c in [5, 6, 7] {
        let (plain, s0) = run_text(&ch(c, ""), &format!("plain{c}"));
        let (off, s1) = run_text(&ch(c, ALL_OFF), &format!("off{c}"));
        assert!(plain == off, "thesis-ch{c}: the trajectory changed");
        assert!(s0.get("robot_model").is_none() && s1.get("robot_model").is_none());
        let sc = scenario(&ch(c, ALL_OFF));
        assert!(sc.true_params.is_empty() && sc.laws.is_empty());
        assert!(sc.disturbance.is_none());
    }
}

#[test]
fn a_mismatched_controller_uses_its_nominal_parameters_and_the_world_the_true_ones() {
    let text = ch(5, "[mismatch]\nrelative = 0.2\nseed = 3\n");
    let sc = scenario(&text);
    assert_eq!(sc.laws.len(), sc.n());
    for i in 0..sc.n() {
        // the world's robot is `[robot]`; its controller believes otherwise,
        // each parameter within ±20 %
        assert_eq!(*sc.params_of(i), sc.params);
        let (nom, tru) = (sc.law_of(i).params.values(), sc.params.values());
        for k in 0..6 {
            let r = nom[k] / tru[k];
            assert!(
                (0.8..1.2).contains(&r) || tru[k] == 0.0,
                "robot {i} param {k}: {r}"
            );
        }
        assert_ne!(nom, tru, "robot {i}");
    }
    let (mut w, torques, before) = first_step(sc.clone());
    for (i, tau) in torques.iter().enumerate() {
        let law = sc.law_of(i);
        let c = command_at(law, &w.view(i), w.heading(i));
        assert_eq!(*tau, c.tau, "robot {i}: the nominal law's torque");
        let c0 = command_at(&sc.law, &w.view(i), w.heading(i));
        assert_ne!(*tau, c0.tau, "robot {i}: the mismatch changes the torque");
    }
    let heading: Vec<_> = (0..w.n()).map(|i| w.heading(i)).collect();
    w.integrate(&torques).unwrap();
    for i in 0..w.n() {
        let want = rk4_step_at(&before[i], torques[i], sc.step, &sc.params, heading[i]);
        assert_eq!(
            w.robots[i], want,
            "robot {i}: integrated with the true parameters"
        );
    }
    let (plain, _) = run_text(&ch(5, ""), "mm-plain");
    let (mm, s) = run_text(&text, "mm");
    assert!(plain != mm, "a 20 % mismatch changes the run");
    let m = &s["robot_model"];
    assert_eq!(m["mismatch"]["relative"], 0.2);
    assert_eq!(m["mismatch"]["seed"], 3);
    // reproducible from the seed, another seed another run
    assert!(run_text(&text, "mm-again").0 == mm);
    let other = text.replace("seed = 3", "seed = 4");
    assert!(run_text(&other, "mm-other").0 != mm);
}

#[test]
fn a_robot_of_its_own_parameters_is_integrated_with_them() {
    // robot id 3 is heavier and has a larger wheel; its controller knows
    // only the mass: it believes R is [robot]'s
    let text = ch(5, "").replacen(
        "id = 3\n",
        "id = 3\nparams = { m = 8.5, R = 0.06 }\nnominal = { R = 0.05 }\n",
        1,
    );
    let sc = scenario(&text);
    let i = sc.ids.iter().position(|&id| id == 3).unwrap();
    let p = *sc.params_of(i);
    assert_eq!((p.m, p.wheel_radius), (8.5, 0.06));
    assert_eq!(sc.law_of(i).params.m, 8.5);
    assert_eq!(sc.law_of(i).params.wheel_radius, 0.05);
    for j in (0..sc.n()).filter(|&j| j != i) {
        assert_eq!(*sc.params_of(j), sc.params);
        assert_eq!(sc.law_of(j).params, sc.params);
    }
    let (mut w, torques, before) = first_step(sc.clone());
    let heading = w.heading(i);
    w.integrate(&torques).unwrap();
    let want = rk4_step_at(&before[i], torques[i], sc.step, &p, heading);
    assert_eq!(w.robots[i], want);
    let nominal = rk4_step_at(&before[i], torques[i], sc.step, &sc.params, heading);
    assert_ne!(w.robots[i], nominal);
    let (_, s) = run_text(&text, "own");
    assert_eq!(s["robot_model"]["own_params"], 1);
    assert_eq!(s["robot_model"]["own_nominal"], 1);
}

#[test]
fn a_seeded_variation_gives_each_robot_its_own_true_parameters_within_the_spread() {
    let text = ch(6, "[variation]\nm = 0.1\nI = 0.2\nseed = 11\n");
    let sc = scenario(&text);
    assert_eq!(sc.true_params.len(), sc.n());
    let mut masses: Vec<f64> = Vec::new();
    for i in 0..sc.n() {
        let (p, b) = (sc.params_of(i), &sc.params);
        assert!((p.m / b.m - 1.0).abs() < 0.1 && (p.inertia / b.inertia - 1.0).abs() < 0.2);
        assert_eq!(
            (p.half_axle, p.wheel_radius, p.d),
            (b.half_axle, b.wheel_radius, b.d)
        );
        // no mismatch: each controller believes its robot's true parameters
        assert_eq!(sc.law_of(i).params, *p);
        masses.push(p.m);
    }
    masses.dedup();
    assert_eq!(masses.len(), sc.n(), "every robot draws its own mass");
    assert_eq!(scenario(&text).true_params, sc.true_params);
    assert_ne!(
        scenario(&text.replace("seed = 11", "seed = 12")).true_params,
        sc.true_params
    );
}

#[test]
fn a_disturbance_is_added_to_the_step_within_its_bound_and_follows_its_seed() {
    for kind in ["constant", "random_walk", "sinusoid"] {
        let extra =
            format!("[disturbance]\nkind = \"{kind}\"\nforce = 2.0\ntorque = 0.3\nseed = 5\n");
        let text = ch(7, &extra);
        let sc = scenario(&text);
        let spec = sc.disturbance.expect("on");
        let (mut w, torques, before) = first_step(sc.clone());
        let d = Disturbances::new(spec, sc.n());
        let heading: Vec<_> = (0..w.n()).map(|i| w.heading(i)).collect();
        w.integrate(&torques).unwrap();
        for i in 0..w.n() {
            let f = d.at(i);
            assert!(f[0].abs() <= 2.0 && f[1].abs() <= 0.3, "{kind} {f:?}");
            let want =
                rk4_step_forced_at(&before[i], torques[i], f, sc.step, &sc.params, heading[i]);
            assert_eq!(w.robots[i], want, "{kind}: robot {i}");
            let calm = rk4_step_at(&before[i], torques[i], sc.step, &sc.params, heading[i]);
            assert_ne!(w.robots[i], calm, "{kind}: robot {i} feels it");
        }
        // the world's disturbances move on as the model's do
        let mut d = d;
        d.advance(sc.time(1), sc.step);
        let wd = w.disturbances.as_ref().unwrap();
        assert!((0..sc.n()).all(|i| wd.at(i) == d.at(i)), "{kind}");
        let (a, s) = run_text(&text, &format!("d-{kind}"));
        assert!(run_text(&text, &format!("d-{kind}-again")).0 == a);
        let other = text.replace("seed = 5", "seed = 6");
        assert!(run_text(&other, &format!("d-{kind}-other")).0 != a);
        let rec = &s["robot_model"]["disturbance"];
        assert_eq!(rec["kind"], kind);
        assert_eq!(
            (rec["force"].as_f64(), rec["seed"].as_u64()),
            (Some(2.0), Some(5))
        );
    }
}

#[test]
fn a_disturbance_without_a_kind_is_constant() {
    let sc = scenario(&ch(5, "[disturbance]\nforce = 1.0\n"));
    let d = sc.disturbance.expect("on");
    assert_eq!(d.kind, flock::disturbance::DisturbanceKind::Constant);
    assert_eq!((d.force, d.torque), (1.0, 0.0));
}

#[test]
fn the_example_scenario_runs_and_its_summary_records_the_settings() {
    let text = scenario_text("unlike-robots.toml");
    let sc = scenario(&text);
    let i = sc.ids.iter().position(|&id| id == 3).unwrap();
    // robot 3's load: its true mass is 8 kg (spread by ±10 %), its
    // controller's 6.64 kg (off by ±10 %)
    assert!((sc.params_of(i).m / 8.0 - 1.0).abs() < 0.1);
    assert!((sc.law_of(i).params.m / 6.64 - 1.0).abs() < 0.1);
    let (_, s) = run_text(&text, "example");
    assert_eq!(s["completed"], true);
    let m = &s["robot_model"];
    assert_eq!(
        (m["own_params"].as_u64(), m["own_nominal"].as_u64()),
        (Some(1), Some(1))
    );
    assert_eq!(m["variation"]["m"], 0.1);
    assert_eq!(m["mismatch"]["relative"], 0.1);
    assert_eq!(m["disturbance"]["kind"], "random_walk");
    assert_eq!(m["disturbance"]["time_constant"], 1.0);
}
