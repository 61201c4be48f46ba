//! The robot model: kinematics (4-7), reduced dynamics (4-8)–(4-10), computed
//! torque (5-2), and one classic RK4 step with the torque held (SPEC §5).

use crate::params::RobotParams;

/// Wheel torques τ = [τ_R, τ_L] \[N m\].
pub type Torque = [f64; 2];

/// Full state of one robot: configuration q = [x, y, θ, φ_R, φ_L] and
/// pseudo-velocities v_p = [v, ω].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotState {
    /// Position of the centre of mass C \[m\].
    pub x: f64,
    pub y: f64,
    /// Heading θ \[rad\], not wrapped (it integrates ω continuously).
    pub theta: f64,
    /// Wheel angles φ_R, φ_L \[rad\].
    pub phi_r: f64,
    pub phi_l: f64,
    /// Linear speed v of A \[m/s\].
    pub v: f64,
    /// Yaw rate ω \[rad/s\].
    pub omega: f64,
}

impl RobotState {
    pub fn p(&self) -> [f64; 2] {
        [self.x, self.y]
    }

    fn to_array(self) -> [f64; 7] {
        [
            self.x, self.y, self.theta, self.phi_r, self.phi_l, self.v, self.omega,
        ]
    }

    fn from_array(a: [f64; 7]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            theta: a[2],
            phi_r: a[3],
            phi_l: a[4],
            v: a[5],
            omega: a[6],
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|c| c.is_finite())
    }

    /// Kinetic energy ½ v_pᵀ M̃ v_p.
    pub fn kinetic_energy(&self, params: &RobotParams) -> f64 {
        let mm = params.mass_matrix();
        0.5 * (mm[0] * self.v * self.v + mm[1] * self.omega * self.omega)
    }
}

/// Time derivative of the state under torque `tau`: kinematics (4-7) and the
/// reduced dynamics `M̃ v̇_p + Ṽ(ω) v_p = B̃ τ` (4-8)–(4-10).
pub fn derivative(s: &RobotState, tau: Torque, p: &RobotParams) -> RobotState {
    derivative_at(s, tau, p, s.theta.sin_cos())
}

/// [`derivative`] with `(sin θ, cos θ)` of the state's heading given (the
/// caller computed them already, for the control law at the same state):
/// the same bits.
pub fn derivative_at(
    s: &RobotState,
    tau: Torque,
    p: &RobotParams,
    (sin, cos): (f64, f64),
) -> RobotState {
    moving(
        s,
        acceleration_of_torque(tau, s.v, s.omega, p),
        p,
        (sin, cos),
    )
}

/// [`derivative_at`] with an external generalised force `f` = [F, T] on
/// the robot (F \[N\] along its heading, T \[N m\] about the vertical axis):
/// `M̃ v̇_p + Ṽ(ω) v_p = B̃ τ + f`, the reduced dynamics (4-8) with a
/// disturbance (docs/model.md §10).
pub fn derivative_forced_at(
    s: &RobotState,
    tau: Torque,
    f: [f64; 2],
    p: &RobotParams,
    heading: (f64, f64),
) -> RobotState {
    moving(s, acceleration_forced(tau, f, s.v, s.omega, p), p, heading)
}

/// The kinematics (4-7) of a robot at `s` with the pseudo-acceleration `acc`.
fn moving(s: &RobotState, acc: [f64; 2], p: &RobotParams, (sin, cos): (f64, f64)) -> RobotState {
    let [v_dot, omega_dot] = acc;
    RobotState {
        x: s.v * cos - p.d * s.omega * sin,
        y: s.v * sin + p.d * s.omega * cos,
        theta: s.omega,
        phi_r: (s.v + p.half_axle * s.omega) / p.wheel_radius,
        phi_l: (s.v - p.half_axle * s.omega) / p.wheel_radius,
        v: v_dot,
        omega: omega_dot,
    }
}

/// Computed-torque feedback (5-2): `τ = B̃⁻¹ (M̃ u + Ṽ(ω) v_p)`, so that with the
/// exact model v̇_p = u.
pub fn computed_torque(u: [f64; 2], v: f64, omega: f64, p: &RobotParams) -> Torque {
    let mm = p.mass_matrix();
    let md = p.m * p.d;
    let w1 = mm[0] * u[0] - md * omega * omega;
    let w2 = mm[1] * u[1] + md * omega * v;
    // B̃⁻¹ = R [[1/2, 1/(2L)], [1/2, −1/(2L)]]
    let r = p.wheel_radius;
    let l2 = 2.0 * p.half_axle;
    [r * (0.5 * w1 + w2 / l2), r * (0.5 * w1 - w2 / l2)]
}

/// The inverse of computed torque (5-2): the pseudo-acceleration
/// u = M̃⁻¹ (B̃ τ − Ṽ(ω) v_p) that the torque `tau` gives a robot moving at
/// (v, ω) under the exact model.
pub fn acceleration_of_torque(tau: Torque, v: f64, omega: f64, p: &RobotParams) -> [f64; 2] {
    acceleration_of_input(input_force(tau, p), v, omega, p)
}

/// B̃ τ = (1/R) [τ_R + τ_L, L (τ_R − τ_L)]   (4-10)
fn input_force(tau: Torque, p: &RobotParams) -> [f64; 2] {
    [
        (tau[0] + tau[1]) / p.wheel_radius,
        p.half_axle * (tau[0] - tau[1]) / p.wheel_radius,
    ]
}

/// u = M̃⁻¹ (b − Ṽ(ω) v_p) for the generalised input force `b` (B̃ τ, plus a
/// disturbance when there is one): the reduced dynamics (4-8), once.
fn acceleration_of_input([b1, b2]: [f64; 2], v: f64, omega: f64, p: &RobotParams) -> [f64; 2] {
    let mm = p.mass_matrix();
    let md = p.m * p.d;
    // Ṽ(ω) v_p = [−m d ω², m d ω v]
    [
        (b1 + md * omega * omega) / mm[0],
        (b2 - md * omega * v) / mm[1],
    ]
}

/// [`acceleration_of_torque`] with the external generalised force `f` =
/// [F, T] added to B̃ τ: u = M̃⁻¹ (B̃ τ + f − Ṽ(ω) v_p).
pub fn acceleration_forced(
    tau: Torque,
    f: [f64; 2],
    v: f64,
    omega: f64,
    p: &RobotParams,
) -> [f64; 2] {
    let [b1, b2] = input_force(tau, p);
    acceleration_of_input([b1 + f[0], b2 + f[1]], v, omega, p)
}

/// The watchdog of a motor controller whose agent is gone: computed torque
/// for `u = −[v, ω]/t_b`, which brings the robot to rest with time constant
/// `t_b` \[s\].
pub fn brake_torque(s: &RobotState, t_b: f64, p: &RobotParams) -> Torque {
    computed_torque([-s.v / t_b, -s.omega / t_b], s.v, s.omega, p)
}

/// The state of an RK4 stage, `y + a k`, component by component.
pub fn rk4_stage(y: &RobotState, k: &RobotState, a: f64) -> RobotState {
    let (y, k) = (y.to_array(), k.to_array());
    RobotState::from_array(std::array::from_fn(|i| y[i] + a * k[i]))
}

/// The classic RK4 combination `y + h/6 (k1 + 2 k2 + 2 k3 + k4)`, component
/// by component: the one place it is written (the held-torque step and the
/// continuous-time step of the world both end here).
pub fn rk4_combine(y: &RobotState, k: [&RobotState; 4], h: f64) -> RobotState {
    let y = y.to_array();
    let [k1, k2, k3, k4] = k.map(|k| k.to_array());
    let w = h / 6.0;
    RobotState::from_array(std::array::from_fn(|i| {
        y[i] + w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    }))
}

/// One classic RK4 step of length `h` with `tau` held constant over the step
/// (zero-order hold, SPEC §5).
pub fn rk4_step(s: &RobotState, tau: Torque, h: f64, p: &RobotParams) -> RobotState {
    rk4_step_with(s, h, |st| derivative(st, tau, p))
}

/// [`rk4_step`] with `(sin θ, cos θ)` of the starting heading given (the
/// control law at t_k computed them): the same bits, one sin/cos fewer.
pub fn rk4_step_at(
    s: &RobotState,
    tau: Torque,
    h: f64,
    p: &RobotParams,
    heading: (f64, f64),
) -> RobotState {
    let mut first = Some(heading);
    rk4_step_with(s, h, |st| match first.take() {
        Some(sc) => derivative_at(st, tau, p, sc),
        None => derivative(st, tau, p),
    })
}

/// [`rk4_step_at`] with the external generalised force `f` held over the
/// step as the torque is (docs/model.md §10).
pub fn rk4_step_forced_at(
    s: &RobotState,
    tau: Torque,
    f: [f64; 2],
    h: f64,
    p: &RobotParams,
    heading: (f64, f64),
) -> RobotState {
    let mut first = Some(heading);
    rk4_step_with(s, h, |st| {
        let sc = first.take().unwrap_or_else(|| st.theta.sin_cos());
        derivative_forced_at(st, tau, f, p, sc)
    })
}

/// One classic RK4 step of a state with an arbitrary right-hand side (used for
/// continuous-time control, where the torque is re-evaluated in every stage).
/// `f` is called for the stages in order, the first at `s` itself.
pub fn rk4_step_with(
    s: &RobotState,
    h: f64,
    mut f: impl FnMut(&RobotState) -> RobotState,
) -> RobotState {
    let k1 = f(s);
    let k2 = f(&rk4_stage(s, &k1, 0.5 * h));
    let k3 = f(&rk4_stage(s, &k2, 0.5 * h));
    let k4 = f(&rk4_stage(s, &k3, h));
    rk4_combine(s, [&k1, &k2, &k3, &k4], h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn computed_torque_gives_commanded_acceleration() {
        let p = RobotParams::default();
        for &(v, w, u) in &[
            (0.0, 0.0, [1.0, -2.0]),
            (1.3, -0.7, [0.4, 0.9]),
            (-2.0, 3.0, [-5.0, 0.1]),
        ] {
            let s = RobotState {
                x: 1.0,
                y: 2.0,
                theta: 0.3,
                v,
                omega: w,
                ..Default::default()
            };
            let tau = computed_torque(u, v, w, &p);
            let ds = derivative(&s, tau, &p);
            assert!((ds.v - u[0]).abs() < 1e-12, "{} vs {}", ds.v, u[0]);
            assert!((ds.omega - u[1]).abs() < 1e-12, "{} vs {}", ds.omega, u[1]);
        }
    }

    #[test]
    fn the_brake_brings_a_robot_to_rest() {
        let p = RobotParams::default();
        let mut s = RobotState {
            v: 2.0,
            omega: -1.5,
            ..Default::default()
        };
        for _ in 0..500 {
            s = rk4_step(&s, brake_torque(&s, 0.5, &p), 0.01, &p);
        }
        assert!(s.v.abs() < 1e-3 && s.omega.abs() < 1e-3, "{s:?}");
    }

    #[test]
    fn kinematics_of_the_centre_of_mass() {
        let p = RobotParams::default();
        let s = RobotState {
            theta: 0.0,
            v: 1.0,
            omega: 2.0,
            ..Default::default()
        };
        let ds = derivative(&s, [0.0, 0.0], &p);
        assert_eq!(ds.x, 1.0);
        assert!((ds.y - p.d * 2.0).abs() < 1e-15);
        assert_eq!(ds.theta, 2.0);
        assert!((ds.phi_r - (1.0 + 0.4) / 0.08).abs() < 1e-12);
        assert!((ds.phi_l - (1.0 - 0.4) / 0.08).abs() < 1e-12);
    }

    #[test]
    fn zero_torque_conserves_kinetic_energy() {
        let p = RobotParams::default();
        let mut s = RobotState {
            v: 1.5,
            omega: 2.5,
            ..Default::default()
        };
        let e0 = s.kinetic_energy(&p);
        let mut max_rel: f64 = 0.0;
        for _ in 0..1000 {
            s = rk4_step(&s, [0.0, 0.0], 0.01, &p);
            max_rel = max_rel.max(((s.kinetic_energy(&p) - e0) / e0).abs());
        }
        // the dynamics exchange energy between v and ω (Ṽ is skew), so the
        // motion is non-trivial, yet the energy must stay put
        assert!(max_rel < 1e-6, "relative energy drift {max_rel}");
        assert!((s.v - 1.5).abs() > 1e-3 || (s.omega - 2.5).abs() > 1e-3);
    }

    #[test]
    fn rk4_is_fourth_order() {
        // ω̇ = 0, v̇ = 0 with constant torque zero: a circle; compare with the
        // exact position after 1 s at two step sizes.
        let p = RobotParams {
            d: 0.0,
            ..Default::default()
        };
        let exact = |t: f64| -> [f64; 2] { [(t).sin(), 1.0 - (t).cos()] };
        let run = |h: f64| {
            let mut s = RobotState {
                v: 1.0,
                omega: 1.0,
                ..Default::default()
            };
            let n = (1.0 / h).round() as usize;
            for _ in 0..n {
                s = rk4_step(&s, [0.0, 0.0], h, &p);
            }
            let e = exact(1.0);
            ((s.x - e[0]).powi(2) + (s.y - e[1]).powi(2)).sqrt()
        };
        let e1 = run(0.1);
        let e2 = run(0.05);
        let order = (e1 / e2).log2();
        assert!(order > 3.5 && order < 4.5, "observed order {order}");
    }
}
