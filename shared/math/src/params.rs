//! DDWMR parameters (SPEC §1, thesis §5-3) and the matrices of the reduced
//! dynamics (4-8)–(4-10) that follow from them.

use serde::{Deserialize, Serialize};

/// Physical parameters of one differential-drive wheeled mobile robot.
///
/// Field names follow the thesis's symbols; the scenario file uses the same
/// names (`m`, `I`, `I_w`, `L`, `R`, `d`, `r_b`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotParams {
    /// Total mass m \[kg\].
    #[serde(default = "defaults::m")]
    pub m: f64,
    /// Moment of inertia I about the vertical axis through C \[kg m²\].
    #[serde(rename = "I", default = "defaults::inertia")]
    pub inertia: f64,
    /// Moment of inertia I_w of one wheel about its axle \[kg m²\].
    #[serde(rename = "I_w", default = "defaults::wheel_inertia")]
    pub wheel_inertia: f64,
    /// Half the distance between the wheels L \[m\].
    #[serde(rename = "L", default = "defaults::half_axle")]
    pub half_axle: f64,
    /// Wheel radius R \[m\].
    #[serde(rename = "R", default = "defaults::wheel_radius")]
    pub wheel_radius: f64,
    /// Distance d from the axle midpoint A to the centre of mass C \[m\].
    #[serde(default = "defaults::d")]
    pub d: f64,
    /// Body radius r_b used by the collision metric (SPEC §7); default L.
    #[serde(default)]
    pub r_b: Option<f64>,
}

mod defaults {
    pub fn m() -> f64 {
        6.64
    }
    pub fn inertia() -> f64 {
        0.06363
    }
    pub fn wheel_inertia() -> f64 {
        0.001
    }
    pub fn half_axle() -> f64 {
        0.2
    }
    pub fn wheel_radius() -> f64 {
        0.08
    }
    pub fn d() -> f64 {
        0.2
    }
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            m: defaults::m(),
            inertia: defaults::inertia(),
            wheel_inertia: defaults::wheel_inertia(),
            half_axle: defaults::half_axle(),
            wheel_radius: defaults::wheel_radius(),
            d: defaults::d(),
            r_b: None,
        }
    }
}

impl RobotParams {
    /// Body radius r_b (SPEC §7): the scenario's value, or L.
    pub fn body_radius(&self) -> f64 {
        self.r_b.unwrap_or(self.half_axle)
    }

    /// Diagonal of M̃ (4-9): `[m + 2 I_w/R², I + m d² + 2 I_w L²/R²]`.
    pub fn mass_matrix(&self) -> [f64; 2] {
        let r2 = self.wheel_radius * self.wheel_radius;
        [
            self.m + 2.0 * self.wheel_inertia / r2,
            self.inertia
                + self.m * self.d * self.d
                + 2.0 * self.wheel_inertia * self.half_axle * self.half_axle / r2,
        ]
    }
}

/// The parameters a robot may have of its own, in the order every seeded
/// draw takes them (`[variation]`, `[mismatch]`): m, I, I_w, L, R, d. The
/// body radius r_b is not among them: it is the collision metric's, one
/// for the whole scenario (docs/model.md §10).
pub const PARAM_KEYS: [&str; 6] = ["m", "I", "I_w", "L", "R", "d"];

impl RobotParams {
    /// m, I, I_w, L, R, d (the order of [`PARAM_KEYS`]).
    pub fn values(&self) -> [f64; 6] {
        [
            self.m,
            self.inertia,
            self.wheel_inertia,
            self.half_axle,
            self.wheel_radius,
            self.d,
        ]
    }

    /// These parameters with m, I, I_w, L, R, d replaced by `v` (r_b kept).
    pub fn with_values(&self, v: [f64; 6]) -> Self {
        Self {
            m: v[0],
            inertia: v[1],
            wheel_inertia: v[2],
            half_axle: v[3],
            wheel_radius: v[4],
            d: v[5],
            r_b: self.r_b,
        }
    }

    /// Every parameter multiplied by its factor (order of [`PARAM_KEYS`]).
    pub fn scaled(&self, factors: [f64; 6]) -> Self {
        let v = self.values();
        self.with_values(std::array::from_fn(|k| v[k] * factors[k]))
    }
}

/// Some of a robot's parameters, each one replacing the scenario's: a
/// `[[robots]]` entry's `params = { m = 7.0 }` (its true parameters) or
/// `nominal = { … }` (what its controller believes).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamsOverride {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub m: Option<f64>,
    #[serde(rename = "I", default, skip_serializing_if = "Option::is_none")]
    pub inertia: Option<f64>,
    #[serde(rename = "I_w", default, skip_serializing_if = "Option::is_none")]
    pub wheel_inertia: Option<f64>,
    #[serde(rename = "L", default, skip_serializing_if = "Option::is_none")]
    pub half_axle: Option<f64>,
    #[serde(rename = "R", default, skip_serializing_if = "Option::is_none")]
    pub wheel_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d: Option<f64>,
}

impl ParamsOverride {
    /// The given values, in the order of [`PARAM_KEYS`].
    pub fn values(&self) -> [Option<f64>; 6] {
        [
            self.m,
            self.inertia,
            self.wheel_inertia,
            self.half_axle,
            self.wheel_radius,
            self.d,
        ]
    }

    /// `base` with the values this override gives.
    pub fn apply(&self, base: &RobotParams) -> RobotParams {
        let (o, b) = (self.values(), base.values());
        base.with_values(std::array::from_fn(|k| o[k].unwrap_or(b[k])))
    }
}
