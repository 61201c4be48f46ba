//! The sampled-data safeguard and the lost-robot-as-obstacle policy
//! (docs/model.md §9), on the in-process engine: the shipped thesis runs
//! keep their trajectories to the bit, what the law demanded is reported,
//! a lost robot is seen by range only, and generated lattices run.

use flock::model::{RobotState, Torque};
use flock::Scenario;
use std::path::Path;
use world::engine::{NeighbourKind, World};
use world::sweep::run_summary;
use world::{Controllers, InProcess};

fn text(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

fn scenario(text: &str) -> Scenario {
    Scenario::from_str(text, Path::new("test.toml")).unwrap()
}

/// Every robot state of an in-process run, step by step (bit-exact copies).
fn trajectory(sc: Scenario) -> Vec<RobotState> {
    let mut w = World::new(sc);
    let mut ctl = InProcess;
    let mut torques: Vec<Torque> = vec![[0.0, 0.0]; w.n()];
    let mut all = Vec::new();
    loop {
        if let Some(l) = ctl.begin_step(&mut w).unwrap() {
            w.set_leader(l);
        }
        w.sense(|_, _, _| {});
        ctl.torques(&mut w, &mut torques).unwrap();
        all.extend_from_slice(&w.robots);
        if w.finished() {
            return all;
        }
        w.integrate(&torques).expect("no divergence");
    }
}

fn bits(s: &RobotState) -> [u64; 7] {
    [s.x, s.y, s.theta, s.phi_r, s.phi_l, s.v, s.omega].map(f64::to_bits)
}

#[test]
fn the_shipped_thesis_runs_are_the_same_to_the_bit_with_and_without_the_safeguard() {
    for name in ["thesis-ch5.toml", "thesis-ch6.toml", "thesis-ch7.toml"] {
        let on = scenario(&text(name));
        assert!(
            on.law.safeguard.max_acceleration.is_finite(),
            "{name}: the safeguard is on by default"
        );
        assert!(
            on.law.safeguard.lookahead_margin > 0.0
                && on.law.safeguard.lookahead_links == flock::control::LookaheadLinks::Lone,
            "{name}: the look-ahead acts on lone links by default"
        );
        let off = scenario(&format!("{}\n[safeguard]\nenabled = false\n", text(name)));
        assert!(off.law.safeguard.max_acceleration.is_infinite());
        let (a, b) = (trajectory(on), trajectory(off));
        assert_eq!(a.len(), b.len(), "{name}");
        let first_diff = a.iter().zip(&b).position(|(x, y)| bits(x) != bits(y));
        assert_eq!(first_diff, None, "{name}: trajectories part");
    }
}

#[test]
fn the_summary_reports_what_the_law_demanded_and_how_often_the_safeguard_acted() {
    // the shipped ch. 6 run demands up to several hundred m/s² at its start,
    // below the default clamp: reported, never clamped
    let s = run_summary(World::new(scenario(&text("thesis-ch6.toml")))).unwrap();
    let peak = s.demand.peak_acceleration.expect("a peak demand");
    assert!(peak.value > 100.0 && peak.value < 3000.0, "{peak:?}");
    assert!(peak.t < 1.0, "the start demands most: {peak:?}");
    assert_eq!(s.demand.safeguard_steps, 0);
    let torque = s.demand.peak_torque.expect("a peak torque");
    assert!(torque.value > 0.0);
    // with a clamp below that peak, the same run is clamped at some steps,
    // and the demand reported is still the law's, unclamped
    let low = format!(
        "{}\n[safeguard]\nmax_acceleration = 100.0\n",
        text("thesis-ch6.toml")
    );
    let c = run_summary(World::new(scenario(&low))).unwrap();
    assert!(c.demand.safeguard_steps > 0);
    assert!(c.demand.safeguard_robot_steps >= c.demand.safeguard_steps);
    assert!(c.demand.peak_acceleration.unwrap().value > 100.0);
    assert!(c.demand.peak_torque.unwrap().value < torque.value);
}

#[test]
fn without_the_safeguard_a_random_start_of_ch6_diverges_and_with_it_completes() {
    // seed 7 is one of the study's diverging starts under the previous law
    // (docs/study/ch6/runs.csv): the leader enters a disc at R_s
    let with_seed = |sg: &str| {
        format!(
            "{}\n[random]\nseed = {}\nheadings = true\n{sg}",
            text("thesis-ch6.toml"),
            diverging_seed()
        )
    };
    let off = run_summary(World::new(scenario(&with_seed(
        "[safeguard]\nenabled = false\n",
    ))))
    .unwrap();
    assert!(off.diverged.is_some(), "the previous law diverges here");
    let on = run_summary(World::new(scenario(&with_seed("")))).unwrap();
    assert!(on.diverged.is_none() && on.completed, "{:?}", on.diverged);
    assert!(on.demand.safeguard_steps > 0, "the safeguard acted");
}

/// The first seed from 1 on whose ch. 6 start diverges without the safeguard.
fn diverging_seed() -> u64 {
    (1..200)
        .find(|seed| {
            let t = format!(
                "{}\n[random]\nseed = {seed}\nheadings = true\n[safeguard]\nenabled = false\n",
                text("thesis-ch6.toml")
            );
            run_summary(World::new(scenario(&t)))
                .unwrap()
                .diverged
                .is_some()
        })
        .expect("23 % of starts diverge without the safeguard")
}

#[test]
fn a_lost_robot_is_seen_by_range_only_as_an_obstacle() {
    let mut w = World::new(scenario(&text("thesis-ch6.toml")));
    w.sense(|_, _, _| {});
    let lost = 2; // robot id 3
    assert!(!w.links.neighbours(lost).is_empty());
    w.as_obstacle[lost] = true;
    let mut pairs_with_lost = 0;
    w.sense(|i, j, _| pairs_with_lost += (i == lost || j == lost) as u32);
    assert!(!w.member(lost));
    assert!(w.links.neighbours(lost).is_empty(), "its links are dropped");
    assert!(w.neighbourhoods().bodies(lost).is_empty(), "no controller");
    assert!(pairs_with_lost > 0, "it still counts for collisions");
    let r_b = w.scenario.params.body_radius();
    let mut seen = 0;
    for i in (0..w.n()).filter(|&i| i != lost) {
        let kinds = w.neighbourhoods().kinds(i);
        assert!(!kinds.contains(&NeighbourKind::Robot(lost as u32)));
        if let Some(k) = kinds
            .iter()
            .position(|k| *k == NeighbourKind::LostRobot(lost as u32))
        {
            seen += 1;
            // the β-agent sits on the lost robot's disc, and only repels
            let b = w.neighbourhoods().bodies(i)[k];
            let d = flock::grid::dist(b.p, w.robots[lost].p());
            assert!((d - r_b).abs() < 1e-9, "on the disc: {d}");
            assert!(w.repulsive(i) >= kinds.len() - k);
            assert_eq!(w.view(i).repulsive, w.repulsive(i));
        }
    }
    assert!(seen > 0, "its neighbours see it as an obstacle");
    // back under control: links form again by the normal rule
    w.as_obstacle[lost] = false;
    w.sense(|_, _, _| {});
    assert!(w.member(lost));
    assert!(!w.links.neighbours(lost).is_empty());
}

#[test]
fn generated_leader_and_obstacle_lattices_run_20_s_without_divergence_or_collision() {
    for (algorithm, obstacles) in [("leader", 0), ("obstacle", 0), ("obstacle", 3)] {
        let o = world::generate::LatticeOptions {
            n: 49,
            spacing: 2.4,
            jitter: 0.1,
            seed: 1,
            algorithm: match algorithm {
                "leader" => flock::Algorithm::Leader,
                _ => flock::Algorithm::Obstacle,
            },
            obstacles,
            duration: 20.0,
            name: None,
        };
        let s = run_summary(World::new(scenario(&world::generate::lattice_toml(&o)))).unwrap();
        assert!(s.completed, "{algorithm}/{obstacles}: {:?}", s.diverged);
        assert_eq!(s.collisions, 0, "{algorithm}/{obstacles}");
    }
    // the generator scales the navigation gains with N
    assert_eq!(world::generate::navigation_gains(2), (15.0, 10.0));
    let (rt, rn) = world::generate::navigation_gains(100);
    assert!(rt <= 0.3 && rn <= 0.3);
}

#[test]
fn bad_safeguard_values_are_refused_with_their_key() {
    for (key, value) in [
        ("max_acceleration", "-1.0"),
        ("max_speed", "nan"),
        ("consensus_step_gain", "inf"),
        ("lookahead_margin", "-0.001"),
    ] {
        let t = format!(
            "{}\n[safeguard]\n{key} = {value}\n",
            text("thesis-ch5.toml")
        );
        let e = Scenario::from_str(&t, Path::new("x.toml")).unwrap_err();
        let m = e.to_string();
        assert!(m.contains(&format!("safeguard.{key}")), "{m}");
        assert!(m.contains("0 turns it off"), "{m}");
    }
    let t = format!(
        "{}\n[safeguard]\nbeta = \"sticky\"\n",
        text("thesis-ch5.toml")
    );
    assert!(Scenario::from_str(&t, Path::new("x.toml")).is_err());
    let t = format!(
        "{}\n[safeguard]\nlookahead_links = \"some\"\n",
        text("thesis-ch5.toml")
    );
    let m = Scenario::from_str(&t, Path::new("x.toml"))
        .unwrap_err()
        .to_string();
    assert!(m.contains("lookahead_links") || m.contains("lone"), "{m}");
}

/// The law's torques, but from step `from` to `to` every robot's torque is
/// held (an agent starved by a busy machine), either as it is or limited as
/// the world holds it (`World::held_torque`).
struct Starved {
    from: u64,
    to: u64,
    limited: bool,
}

impl Controllers for Starved {
    fn begin_step(&mut self, w: &mut World) -> anyhow::Result<Option<flock::Body>> {
        InProcess.begin_step(w)
    }
    fn torques(&mut self, w: &mut World, torques: &mut [Torque]) -> anyhow::Result<()> {
        if w.k < self.from || w.k > self.to {
            return InProcess.torques(w, torques);
        }
        if self.limited {
            for (i, tau) in torques.iter_mut().enumerate() {
                *tau = w.held_torque(i, *tau);
            }
        }
        Ok(())
    }
}

/// The largest |ω| of any robot over the first `steps` steps, or the
/// divergence that stopped the run.
fn top_yaw_rate(sc: Scenario, ctl: &mut Starved, steps: u64) -> Result<f64, String> {
    let mut w = World::new(sc);
    let mut torques: Vec<Torque> = vec![[0.0, 0.0]; w.n()];
    let mut top = 0.0f64;
    for _ in 0..steps {
        if let Some(l) = ctl.begin_step(&mut w).unwrap() {
            w.set_leader(l);
        }
        w.sense(|_, _, _| {});
        ctl.torques(&mut w, &mut torques).unwrap();
        w.integrate(&torques).map_err(|e| format!("{e:?}"))?;
        top = w.robots.iter().fold(top, |m, r| m.max(r.omega.abs()));
    }
    Ok(top)
}

#[test]
fn a_torque_held_over_missed_steps_never_takes_a_robot_past_its_top_yaw_rate() {
    // the start of ch. 5, where the law demands most (over 1000 m/s²), with
    // every agent starved for 8 steps after its first answer: the raw hold
    // spins robots far past the safeguard's 30 rad/s; the world's hold stops
    // them there
    let sc = || scenario(&text("thesis-ch5.toml"));
    let raw = top_yaw_rate(
        sc(),
        &mut Starved {
            from: 1,
            to: 8,
            limited: false,
        },
        40,
    );
    let held = top_yaw_rate(
        sc(),
        &mut Starved {
            from: 1,
            to: 8,
            limited: true,
        },
        40,
    )
    .expect("the world's hold does not diverge");
    eprintln!("top |ω|: raw hold {raw:?}, the world's hold {held}");
    assert!(raw.as_ref().map_or(true, |&w| w > 40.0), "{raw:?}");
    // (within a step the exact model's coupling terms move u a little, as
    // they do for the law's own limits)
    assert!(held <= 31.5, "{held}");
}
