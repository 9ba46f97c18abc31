//! External disturbances added to the plant's acceleration equations.

use serde::{Deserialize, Serialize};

use crate::ranges::{
    DISTURBANCE_ANGULAR_RAD_S2, DISTURBANCE_FREQUENCY_RAD_S, DISTURBANCE_LINEAR_M_S2,
};
use crate::{Check, ConfigError, Validate};

/// An external disturbance, added to the acceleration equations of the plant.
///
/// The paper applies `d = 1 - cos t` "to the x, y, z and yaw dynamics" without units. We add it
/// as an acceleration: m/s² on the world-frame `ẍ, ÿ, z̈` and rad/s² on the body-frame
/// `ṗ, q̇, ṙ`, so a unit amplitude is a 2 m/s² peak push and a 0.028 N m peak yaw torque on the
/// paper's vehicle, both within what its rotors can answer (see `docs/model.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Disturbance {
    None,
    /// `A (1 - cos(ω t))` per channel.
    OneMinusCos {
        /// Amplitudes `A` on world `ẍ, ÿ, z̈`, m/s².
        linear_m_s2: [f64; 3],
        /// Amplitudes `A` on body `ṗ, q̇, ṙ`, rad/s².
        angular_rad_s2: [f64; 3],
        /// `ω`, rad/s.
        frequency_rad_s: f64,
    },
}

impl Disturbance {
    /// The paper's disturbance experiment: unit amplitude on x, y, z and yaw, ω = 1 rad/s.
    pub const PAPER: Disturbance = Disturbance::OneMinusCos {
        linear_m_s2: [1.0, 1.0, 1.0],
        angular_rad_s2: [0.0, 0.0, 1.0],
        frequency_rad_s: 1.0,
    };

    /// Linear (m/s², world) and angular (rad/s², body) accelerations at time `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> ([f64; 3], [f64; 3]) {
        match *self {
            Disturbance::None => ([0.0; 3], [0.0; 3]),
            Disturbance::OneMinusCos {
                linear_m_s2,
                angular_rad_s2,
                frequency_rad_s,
            } => {
                let shape = 1.0 - (frequency_rad_s * t_s).cos();
                (
                    linear_m_s2.map(|a| a * shape),
                    angular_rad_s2.map(|a| a * shape),
                )
            }
        }
    }
}

impl Disturbance {
    /// [`Disturbance::at`] at `t_s`, `t_s + h/2` and `t_s + h`, the three stage times of an RK4
    /// step, from one `sin_cos` by the angle-addition formulas.
    #[inline]
    pub fn at_rk4_stages(&self, t_s: f64, h: f64) -> [([f64; 3], [f64; 3]); 3] {
        match *self {
            Disturbance::None => [([0.0; 3], [0.0; 3]); 3],
            Disturbance::OneMinusCos {
                linear_m_s2,
                angular_rad_s2,
                frequency_rad_s: w,
            } => {
                let (s, c) = (w * t_s).sin_cos();
                let (sh, ch) = (0.5 * w * h).sin_cos();
                let (s2, c2) = (2.0 * sh * ch, ch * ch - sh * sh);
                [c, c * ch - s * sh, c * c2 - s * s2].map(|cos| {
                    let shape = 1.0 - cos;
                    (
                        linear_m_s2.map(|a| a * shape),
                        angular_rad_s2.map(|a| a * shape),
                    )
                })
            }
        }
    }
}

impl Validate for Disturbance {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        match self {
            Disturbance::None => Ok(()),
            Disturbance::OneMinusCos {
                linear_m_s2,
                angular_rad_s2,
                frequency_rad_s,
            } => {
                c.each_within("linear_m_s2", linear_m_s2, DISTURBANCE_LINEAR_M_S2)?;
                c.each_within("angular_rad_s2", angular_rad_s2, DISTURBANCE_ANGULAR_RAD_S2)?;
                c.within(
                    "frequency_rad_s",
                    *frequency_rad_s,
                    DISTURBANCE_FREQUENCY_RAD_S,
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_values_match_direct_evaluation() {
        let d = Disturbance::PAPER;
        for t in [0.0, 0.7, 3.3, 9.998] {
            let h = 0.002;
            let stages = d.at_rk4_stages(t, h);
            for (stage, tt) in stages.iter().zip([t, t + 0.5 * h, t + h]) {
                let direct = d.at(tt);
                for i in 0..3 {
                    assert!((stage.0[i] - direct.0[i]).abs() < 1e-14);
                    assert!((stage.1[i] - direct.1[i]).abs() < 1e-14);
                }
            }
        }
    }
}
