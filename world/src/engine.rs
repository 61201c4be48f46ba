//! The world: the physical state of every robot, the robot links, the
//! leader and the obstacles, and the pipeline that steps them.
//!
//! One step k, in order (the same for the in-process engine and the world
//! process, which differ only in who computes the torques):
//! 1. [`World::sense`]: update the links at t_k and build every robot's
//!    neighbourhood (what it sees);
//! 2. the controllers turn each neighbourhood into a torque;
//! 3. [`World::integrate`]: one RK4 step with the torques held (ZOH), or,
//!    with `reading.sampling = "continuous"` (in-process engine only), with
//!    the control law re-evaluated at every RK4 stage
//!    ([`World::continuous_step`]).

use flock::beta::{Disc, Obstacle};
use flock::body::Body;
use flock::channel::Channel;
use flock::control::{Algorithm, View};
use flock::disturbance::Disturbances;
use flock::grid::dist;
use flock::leader::LeaderProfile;
use flock::links::Links;
use flock::model::{
    derivative_at, derivative_forced_at, rk4_step_at, rk4_step_forced_at, RobotState, Torque,
};
use flock::scenario::{Sampling, Scenario};

mod continuous;
mod neighbourhood;

pub use neighbourhood::Neighbourhoods;

/// Flocks at least this large have their control laws (and their
/// neighbourhoods) evaluated on all cores.
pub const PARALLEL_FROM: usize = 512;

/// What a neighbour is (the agent cannot tell; the world and the metrics can).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NeighbourKind {
    /// A linked robot, by index.
    Robot(u32),
    /// The virtual leader.
    Leader,
    /// The β-agent of obstacle k.
    Beta(u32),
    /// The β-agent of robot j's body, a robot whose controller is lost and
    /// that the others see by range only, as an obstacle disc of radius r_b.
    LostRobot(u32),
}

/// What robot i's control law demanded at the current step, as its
/// controller reported it (for the run's report: peaks, safeguard steps).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Demand {
    /// u_i before the safeguard's clamp.
    pub u: [f64; 2],
    /// Whether the safeguard changed the torque.
    pub safeguarded: bool,
    /// Whether a controller reported it at this step (not a held torque).
    pub fresh: bool,
}

impl Demand {
    pub fn of(c: &flock::control::Command) -> Self {
        Demand {
            u: c.u_demanded,
            safeguarded: c.safeguarded,
            fresh: true,
        }
    }
}

/// Why the world stopped a run early.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Divergence {
    /// Time at which the offending value appeared \[s\].
    pub t: f64,
    pub step: u64,
    /// Robot id (from 1).
    pub robot: u32,
    pub quantity: String,
    pub value: f64,
    pub bound: Option<f64>,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.bound {
            Some(b) => write!(
                f,
                "diverged at t = {} s (robot {}): {} = {} exceeds the bound {}",
                self.t, self.robot, self.quantity, self.value, b
            ),
            None => write!(
                f,
                "diverged at t = {} s (robot {}): {} is not finite",
                self.t, self.robot, self.quantity
            ),
        }
    }
}

/// The physical world of one run.
pub struct World {
    pub scenario: Scenario,
    /// Step index k of the current state.
    pub k: u64,
    /// Robot states at t_k, in scenario order (index i ↔ id `scenario.ids[i]`).
    pub robots: Vec<RobotState>,
    /// Whether robot i is still part of the world.
    pub active: Vec<bool>,
    /// Whether robot i, still in the world, has lost its controller and is
    /// seen by the others as an obstacle (lost-agent policy `obstacle`): it
    /// keeps no link, has no neighbourhood, and leaves the flock's metrics
    /// (it still counts in collisions and the minimum distance).
    pub as_obstacle: Vec<bool>,
    pub links: Links,
    /// The leader's state at t_k, when the scenario has one.
    pub leader: Option<Body>,
    /// Edges of G(0), for the "every initial edge kept" metric.
    pub initial_edges: Vec<(usize, usize)>,
    /// What each controller's law demanded at t_k (reset by [`World::sense`]).
    pub demand: Vec<Demand>,
    /// The disturbances over the step from t_k (`[disturbance]`), when on.
    pub disturbances: Option<Disturbances>,
    nb: Neighbourhoods,
    points: Vec<[f64; 2]>,
    /// (θ, sin θ, cos θ) of every robot when it was last sensed: the control
    /// law and the first RK4 stage at t_k share them.
    headings: Vec<(f64, f64, f64)>,
    sensed: bool,
    /// Dropout, delay and noise of what robots receive (`[communication]`;
    /// `None` without it: every neighbour as it is).
    channel: Option<Channel>,
}

impl World {
    pub fn new(scenario: Scenario) -> Self {
        let robots = scenario.initial.clone();
        let n = robots.len();
        let channel = scenario
            .communication
            .map(|c| Channel::new(c, scenario.step, scenario.params.d));
        let leader = scenario
            .leader
            .as_ref()
            .map(|l| l.state_at(0.0, scenario.params.d));
        World {
            k: 0,
            active: vec![true; n],
            as_obstacle: vec![false; n],
            links: Links::default(),
            leader,
            initial_edges: Vec::new(),
            demand: vec![Demand::default(); n],
            disturbances: scenario.disturbance.map(|d| Disturbances::new(d, n)),
            nb: Neighbourhoods::default(),
            points: robots.iter().map(|r| r.p()).collect(),
            headings: Vec::new(),
            robots,
            sensed: false,
            channel,
            scenario,
        }
    }

    /// The torque held for robot i, whose last applied torque is `tau`,
    /// when its fresh command missed the step: `tau`, limited by the
    /// safeguard at the robot's present state ([`flock::hold`]).
    pub fn held_torque(&self, i: usize, tau: Torque) -> Torque {
        flock::hold::held_torque(
            tau,
            &self.robots[i],
            &self.scenario.law_of(i).params,
            &self.scenario.law.safeguard,
        )
    }

    pub fn n(&self) -> usize {
        self.robots.len()
    }

    /// Whether robot i is a member of the flock: in the world and
    /// controlled (or, once lost, not turned into an obstacle).
    pub fn member(&self, i: usize) -> bool {
        self.active[i] && !self.as_obstacle[i]
    }

    /// Simulated time t_k.
    pub fn t(&self) -> f64 {
        self.scenario.time(self.k)
    }

    /// Whether the last step has been reached (t_k = duration).
    pub fn finished(&self) -> bool {
        self.k >= self.scenario.steps
    }

    /// The leader's profile, for whoever computes the leader in-process.
    pub fn leader_profile(&self) -> Option<&LeaderProfile> {
        self.scenario.leader.as_ref()
    }

    /// Sets the leader's state at t_k (from the leader process, or from the
    /// profile in the in-process engine).
    pub fn set_leader(&mut self, b: Body) {
        self.leader = Some(b);
    }

    /// Step 1: update the links at t_k and build every neighbourhood.
    /// `pair` sees every robot pair closer than R_s (for the metrics).
    ///
    /// The headings' sin/cos and the links (then the neighbourhoods) are
    /// independent: a big flock computes them side by side (each as in one
    /// thread: the same bits, `pair` called in the same order).
    pub fn sense(&mut self, pair: impl FnMut(usize, usize, f64) + Send) {
        for (p, r) in self.points.iter_mut().zip(&self.robots) {
            *p = r.p();
        }
        for d in &mut self.demand {
            d.fresh = false;
        }
        let big = self.robots.len() >= PARALLEL_FROM;
        let World {
            robots,
            headings,
            points,
            active,
            as_obstacle,
            scenario,
            links,
            sensed,
            initial_edges,
            nb,
            channel,
            k,
            leader,
            ..
        } = self;
        let robots = &*robots;
        // the first sensing (t = 0) also finds G(0)
        let initial = (!std::mem::replace(sensed, true)).then_some(initial_edges);
        let links_and_neighbourhoods = || {
            sense_links(scenario, points, active, as_obstacle, links, initial, pair);
            let sensed = neighbourhood::Sensed {
                sc: scenario,
                k: *k,
                robots,
                active,
                as_obstacle,
                links,
                leader: *leader,
            };
            sensed.build(nb, channel.as_mut());
        };
        // one parallel region of the step (a wake-up of the pool, not two)
        if big {
            rayon::join(
                || sense_headings(robots, headings, true),
                links_and_neighbourhoods,
            );
        } else {
            sense_headings(robots, headings, false);
            links_and_neighbourhoods();
        }
    }

    /// (sin θ_i, cos θ_i) of robot i's present heading: the one computed
    /// when it was sensed while θ_i is still that one (the same bits as
    /// computing it again).
    pub fn heading(&self, i: usize) -> (f64, f64) {
        let theta = self.robots[i].theta;
        match self.headings.get(i) {
            Some(&(t, s, c)) if t.to_bits() == theta.to_bits() => (s, c),
            _ => theta.sin_cos(),
        }
    }

    pub fn neighbourhoods(&self) -> &Neighbourhoods {
        &self.nb
    }

    /// How many of robot i's last neighbours act by repulsion only.
    pub fn repulsive(&self, i: usize) -> usize {
        self.nb
            .repulsive(i, self.scenario.law.safeguard.repulsive_beta)
    }

    /// What robot i sees at t_k (valid after [`World::sense`]).
    pub fn view(&self, i: usize) -> View<'_> {
        View {
            own: Body::of_robot(&self.robots[i]),
            neighbours: self.nb.bodies(i),
            leader_broadcast: self.leader_broadcast(),
            repulsive: self.repulsive(i),
            links: self.nb.links(i),
        }
    }

    /// The leader's position as broadcast to every robot (algorithm 3).
    pub fn leader_broadcast(&self) -> Option<[f64; 2]> {
        match self.scenario.algorithm {
            Algorithm::Obstacle => self.leader.map(|l| l.p),
            _ => None,
        }
    }

    pub fn obstacles(&self) -> &[Obstacle] {
        &self.scenario.obstacles
    }

    /// Every obstacle where it is at t_k (moving ones on their paths).
    pub fn obstacles_now(&self) -> Vec<Disc> {
        obstacles_at(&self.scenario, self.t())
    }

    /// Checks torques before they are logged or applied.
    pub fn check_torques(&self, torques: &[Torque]) -> Option<Divergence> {
        for (i, tau) in torques.iter().enumerate() {
            if self.active[i] && !(tau[0].is_finite() && tau[1].is_finite()) {
                return Some(Divergence {
                    t: self.t(),
                    step: self.k,
                    robot: self.scenario.ids[i],
                    quantity: "torque".into(),
                    value: f64::NAN,
                    bound: None,
                });
            }
        }
        None
    }

    /// Step 3: one RK4 step of every robot with its torque held (ZOH), then
    /// the divergence guard. On divergence the state is left at t_k.
    ///
    /// With `reading.sampling = "continuous"` the step is
    /// [`World::continuous_step`] instead: `torques` are then only the
    /// first stage's (they must be the control law's at t_k, as the
    /// in-process controllers compute them; a multi-process world must
    /// refuse that sampling).
    pub fn integrate(&mut self, torques: &[Torque]) -> Result<(), Divergence> {
        let sc = &self.scenario;
        let h = sc.step;
        let next: Vec<RobotState> = match sc.reading.sampling {
            Sampling::Zoh => {
                let one = |(i, (s, &tau)): (usize, (&RobotState, &Torque))| {
                    if !self.active[i] {
                        *s
                    } else {
                        self.rk4_of(i, s, tau)
                    }
                };
                // each robot's step is independent: big flocks use every core
                // (the same bits either way)
                if self.robots.len() >= PARALLEL_FROM {
                    use rayon::prelude::*;
                    self.robots
                        .par_iter()
                        .zip(torques)
                        .enumerate()
                        .map(one)
                        .collect()
                } else {
                    self.robots
                        .iter()
                        .zip(torques)
                        .enumerate()
                        .map(one)
                        .collect()
                }
            }
            Sampling::Continuous => self.continuous_step(torques),
        };
        let t = sc.time(self.k + 1);
        for (i, s) in next.iter().enumerate() {
            if !self.active[i] {
                continue;
            }
            let id = sc.ids[i];
            let div = |quantity: &str, value: f64, bound: Option<f64>| Divergence {
                t,
                step: self.k + 1,
                robot: id,
                quantity: quantity.into(),
                value,
                bound,
            };
            if !s.is_finite() {
                return Err(div("state", f64::NAN, None));
            }
            if s.v.abs() > sc.guard.max_speed {
                return Err(div("speed |v| [m/s]", s.v.abs(), Some(sc.guard.max_speed)));
            }
            if s.omega.abs() > sc.guard.max_yaw_rate {
                return Err(div(
                    "yaw rate |ω| [rad/s]",
                    s.omega.abs(),
                    Some(sc.guard.max_yaw_rate),
                ));
            }
        }
        self.robots = next;
        self.k += 1;
        if let Some(d) = &mut self.disturbances {
            d.advance(sc.time(self.k), h);
        }
        Ok(())
    }

    /// One RK4 step of robot i from `s` with `tau` held: its true
    /// parameters, and its disturbance over the step when there is one.
    fn rk4_of(&self, i: usize, s: &RobotState, tau: Torque) -> RobotState {
        let (h, p) = (self.scenario.step, self.scenario.params_of(i));
        match &self.disturbances {
            None => rk4_step_at(s, tau, h, p, self.heading(i)),
            Some(d) => rk4_step_forced_at(s, tau, d.at(i), h, p, self.heading(i)),
        }
    }

    /// The state derivative of robot i at `s` under `tau` (its true
    /// parameters and disturbance), `heading` = (sin θ, cos θ) of `s`.
    pub(crate) fn derivative_of(
        &self,
        i: usize,
        s: &RobotState,
        tau: Torque,
        heading: (f64, f64),
    ) -> RobotState {
        let p = self.scenario.params_of(i);
        match &self.disturbances {
            None => derivative_at(s, tau, p, heading),
            Some(d) => derivative_forced_at(s, tau, d.at(i), p, heading),
        }
    }
}

/// (θ, sin θ, cos θ) of every robot at t_k into `out`, once per step
/// (on every core when `parallel`).
fn sense_headings(robots: &[RobotState], out: &mut Vec<(f64, f64, f64)>, parallel: bool) {
    let one = |r: &RobotState| {
        let (s, c) = r.theta.sin_cos();
        (r.theta, s, c)
    };
    out.clear();
    if parallel {
        use rayon::prelude::*;
        robots.par_iter().map(one).collect_into_vec(out);
    } else {
        out.extend(robots.iter().map(one));
    }
}

/// The links at t_k (at t = 0, the first sensing, every pair closer than
/// R_s; then the hysteresis rule), and the pairs of robots seen as
/// obstacles, every pair closer than R_s given to `pair`. At the first
/// sensing, `initial` gets G(0)'s edges.
fn sense_links(
    sc: &Scenario,
    points: &[[f64; 2]],
    active: &[bool],
    as_obstacle: &[bool],
    links: &mut Links,
    initial: Option<&mut Vec<(usize, usize)>>,
    mut pair: impl FnMut(usize, usize, f64),
) {
    let act = |i: usize| active[i] && !as_obstacle[i];
    match initial {
        Some(edges) => {
            // t = 0: every pair closer than R_s is linked
            *links = Links::initial_with_pairs(points, sc.r_s, sc.hysteresis, act, &mut pair);
            *edges = links.edges().collect();
        }
        None => links.update(points, act, &mut pair),
    }
    // robots seen as obstacles are still bodies: their pairs too
    let n = points.len();
    for l in (0..n).filter(|&l| active[l] && as_obstacle[l]) {
        for i in (0..n).filter(|&i| i != l && active[i]) {
            // each pair of two lost robots once
            if as_obstacle[i] && i < l {
                continue;
            }
            let d = dist(points[i], points[l]);
            if d < sc.r_s {
                pair(i.min(l), i.max(l), d);
            }
        }
    }
}

/// The β-agent that robot `me` sees of a lost robot at `centre`: the robot
/// seen by range only, an obstacle disc of radius r_b (`me` is robot i).
fn lost_robot_beta(sc: &Scenario, centre: [f64; 2], me: &RobotState, i: usize) -> Body {
    let disc = Disc::fixed(centre, sc.params.body_radius());
    disc.beta_agent(me, sc.params_of(i).d, sc.reading.beta_velocity)
}

/// The leader as robot `me` sees it: in algorithms with a leader, when it
/// is within R_s (the neighbourhoods' rule, and V(t)'s leader term).
pub(crate) fn leader_in_range(
    sc: &Scenario,
    me: &RobotState,
    leader: Option<Body>,
) -> Option<Body> {
    leader.filter(|l| sc.algorithm.has_leader() && dist(me.p(), l.p) < sc.r_s)
}

/// The scenario's obstacles at time t, in their order.
pub fn obstacles_at(sc: &Scenario, t: f64) -> Vec<Disc> {
    sc.obstacles.iter().map(|o| o.at(t)).collect()
}
