//! Which reference trajectory a scenario flies. The trajectories themselves (positions and their
//! analytic derivatives) are computed by the `controller` crate's `reference` module.

use serde::{Deserialize, Serialize};

use crate::ranges::{
    ANGULAR_RATE_RAD_S, EXTENT_M, PERIOD_S, POSITION_M, SPEED_M_S, STEP_TIME_S, YAW_RAD,
};
use crate::{Check, ConfigError, Validate};

/// A reference trajectory, as data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// `x = r (1 - cos ωt)`, `y = r sin ωt`, `z = v t`, constant yaw. With `r = 1 m`,
    /// `ω = 1 rad/s`, `v = 1 m/s` and yaw 0 it is the paper's helix.
    Helix {
        radius_m: f64,
        angular_rate_rad_s: f64,
        climb_rate_m_s: f64,
        yaw_rad: f64,
    },
    /// Hold a fixed position and yaw.
    Hover { position_m: [f64; 3], yaw_rad: f64 },
    /// Hold `from_m` until `at_s`, then `to_m` (a true step: the controller sees the jump).
    Step {
        from_m: [f64; 3],
        to_m: [f64; 3],
        at_s: f64,
        yaw_rad: f64,
    },
    /// A horizontal figure-eight (Gerono lemniscate) at constant altitude:
    /// `x = a sin ωt`, `y = b sin ωt cos ωt`, `z = h`, with `ω = 2π / period`.
    FigureEight {
        amplitude_m: [f64; 2],
        period_s: f64,
        altitude_m: f64,
        yaw_rad: f64,
    },
}

impl ReferenceSpec {
    /// The paper's helix: `xd = 1 - cos t`, `yd = sin t`, `zd = t`, `ψd = 0`.
    pub const PAPER_HELIX: ReferenceSpec = ReferenceSpec::Helix {
        radius_m: 1.0,
        angular_rate_rad_s: 1.0,
        climb_rate_m_s: 1.0,
        yaw_rad: 0.0,
    };
}

impl Validate for ReferenceSpec {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        match self {
            ReferenceSpec::Helix {
                radius_m,
                angular_rate_rad_s,
                climb_rate_m_s,
                yaw_rad,
            } => {
                c.within("radius_m", *radius_m, EXTENT_M)?;
                c.within(
                    "angular_rate_rad_s",
                    *angular_rate_rad_s,
                    ANGULAR_RATE_RAD_S,
                )?;
                c.within("climb_rate_m_s", *climb_rate_m_s, SPEED_M_S)?;
                c.within("yaw_rad", *yaw_rad, YAW_RAD)
            }
            ReferenceSpec::Hover {
                position_m,
                yaw_rad,
            } => {
                c.each_within("position_m", position_m, POSITION_M)?;
                c.within("yaw_rad", *yaw_rad, YAW_RAD)
            }
            ReferenceSpec::Step {
                from_m,
                to_m,
                at_s,
                yaw_rad,
            } => {
                c.each_within("from_m", from_m, POSITION_M)?;
                c.each_within("to_m", to_m, POSITION_M)?;
                c.within("at_s", *at_s, STEP_TIME_S)?;
                c.within("yaw_rad", *yaw_rad, YAW_RAD)
            }
            ReferenceSpec::FigureEight {
                amplitude_m,
                period_s,
                altitude_m,
                yaw_rad,
            } => {
                c.each_within("amplitude_m", amplitude_m, EXTENT_M)?;
                c.within("period_s", *period_s, PERIOD_S)?;
                c.within("altitude_m", *altitude_m, POSITION_M)?;
                c.within("yaw_rad", *yaw_rad, YAW_RAD)
            }
        }
    }
}
