//! The continuous-time step of the in-process engine
//! (`reading.sampling = "continuous"`): the control law inside RK4.

use super::{lost_robot_beta, NeighbourKind, World};
use flock::body::Body;
use flock::control::{torque_at, Algorithm, View};
use flock::model::{derivative_at, rk4_combine, rk4_stage, RobotState, Torque};

impl World {
    /// One classic RK4 step of the whole flock with the control law
    /// re-evaluated at every stage: continuous-time control, against the
    /// sampled-data (ZOH) control of SPEC §5. Returns the states at t_k+1
    /// (the caller applies the divergence guard).
    ///
    /// - Stage 1 uses `torques`, the law at t_k (what the in-process
    ///   controllers computed from the neighbourhoods of [`World::sense`]).
    /// - Stages 2–4 (at t_k + h/2, t_k + h/2, t_k + h) re-evaluate the law
    ///   of every active robot on the stage's states: the links and the
    ///   neighbour sets (which robots, whether the leader, which β-agents)
    ///   stay those of t_k, but every neighbour's state is the stage's: the
    ///   linked robots' stage states, the leader at the stage's time (from
    ///   its profile), the β-agents induced by the robot's stage state on
    ///   the obstacles at the stage's time (moving ones on their paths), and
    ///   in algorithm 3 the broadcast p_0 at the stage's time.
    /// - Removed robots do not move.
    ///
    /// The stages and the combination are [`flock::model::rk4_stage`] and
    /// [`flock::model::rk4_combine`], as in [`flock::model::rk4_step`], so
    /// a law that did not depend on the state would give the ZOH step bit
    /// for bit.
    pub fn continuous_step(&self, torques: &[Torque]) -> Vec<RobotState> {
        let sc = &self.scenario;
        let h = sc.step;
        let p = &sc.params;
        let t0 = self.t();
        let y = &self.robots;
        let mut buf: Vec<Body> = Vec::with_capacity(self.nb.max_len());
        let k1: Vec<RobotState> = y
            .iter()
            .zip(torques)
            .enumerate()
            .map(|(i, (s, &tau))| {
                if self.active[i] {
                    derivative_at(s, tau, p, self.heading(i))
                } else {
                    RobotState::default()
                }
            })
            .collect();
        let stage = |k: &[RobotState], a: f64| -> Vec<RobotState> {
            y.iter().zip(k).map(|(s, k)| rk4_stage(s, k, a)).collect()
        };
        let y2 = stage(&k1, 0.5 * h);
        let k2 = self.stage_derivatives(&y2, t0 + 0.5 * h, &mut buf);
        let y3 = stage(&k2, 0.5 * h);
        let k3 = self.stage_derivatives(&y3, t0 + 0.5 * h, &mut buf);
        let y4 = stage(&k3, h);
        let k4 = self.stage_derivatives(&y4, t0 + h, &mut buf);
        (0..y.len())
            .map(|i| {
                if !self.active[i] {
                    return y[i];
                }
                rk4_combine(&y[i], [&k1[i], &k2[i], &k3[i], &k4[i]], h)
            })
            .collect()
    }

    /// The state derivative of every robot with the control law evaluated
    /// on `states` at time `t`, over the neighbour sets of t_k.
    fn stage_derivatives(
        &self,
        states: &[RobotState],
        t: f64,
        buf: &mut Vec<Body>,
    ) -> Vec<RobotState> {
        let sc = &self.scenario;
        let d = sc.params.d;
        let leader = sc.leader.as_ref().map(|l| l.state_at(t, d));
        // the obstacles, like the leader, at the stage's time
        let discs = super::obstacles_at(sc, t);
        let broadcast = match sc.algorithm {
            Algorithm::Obstacle => leader.map(|l| l.p),
            _ => None,
        };
        (0..states.len())
            .map(|i| {
                if !self.active[i] {
                    return RobotState::default();
                }
                let me = &states[i];
                buf.clear();
                for k in self.nb.kinds(i) {
                    buf.push(match *k {
                        NeighbourKind::Robot(j) => Body::of_robot(&states[j as usize]),
                        NeighbourKind::Leader => {
                            leader.expect("a leader neighbour needs a leader profile")
                        }
                        NeighbourKind::Beta(k) => {
                            discs[k as usize].beta_agent(me, d, sc.reading.beta_velocity)
                        }
                        NeighbourKind::LostRobot(l) => {
                            lost_robot_beta(sc, states[l as usize].p(), me)
                        }
                    });
                }
                let view = View {
                    own: Body::of_robot(me),
                    neighbours: buf,
                    leader_broadcast: broadcast,
                    repulsive: self.repulsive(i),
                    links: self.nb.links(i),
                };
                // one sin/cos of the stage's heading for the law and the dynamics
                let heading = me.theta.sin_cos();
                derivative_at(me, torque_at(&sc.law, &view, heading), &sc.params, heading)
            })
            .collect()
    }
}
