//! What a robot's sensors report about another body: a robot, the virtual
//! leader or a β-agent look the same (SPEC §2).

/// Position p, heading θ and pseudo-velocities (v, ω) of a sensed body.
///
/// Plain data: the transport's wire body (`flock_transport::msg::WireBody`)
/// carries these very bits, so that an agent process and the in-process
/// engine feed the control law the same numbers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Body {
    pub p: [f64; 2],
    pub theta: f64,
    pub v: f64,
    pub omega: f64,
}

impl Body {
    pub fn of_robot(s: &crate::model::RobotState) -> Self {
        Self {
            p: [s.x, s.y],
            theta: s.theta,
            v: s.v,
            omega: s.omega,
        }
    }

    /// Velocity ṗ of the sensed point (the centre of mass, `d` ahead of the
    /// axle), from (4-7).
    pub fn com_velocity(&self, d: f64) -> [f64; 2] {
        self.com_velocity_at(d, self.theta.sin_cos())
    }

    /// [`Body::com_velocity`] with (sin θ, cos θ) given.
    pub fn com_velocity_at(&self, d: f64, (sin, cos): (f64, f64)) -> [f64; 2] {
        [
            self.v * cos - d * self.omega * sin,
            self.v * sin + d * self.omega * cos,
        ]
    }
}
