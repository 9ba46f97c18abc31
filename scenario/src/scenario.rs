//! A complete scenario: timing, vehicle, variation, disturbance, reference, initial state.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ranges::{DT_S, DURATION_S, MASS_KG, POSITION_M, SPEED_M_S, SUBSTEPS, YAW_RAD};
use crate::{
    Check, ConfigError, Disturbance, ReferenceSpec, Validate, VehicleParams, parse_validated,
};

/// Names accepted by [`Scenario::builtin`].
pub const BUILTIN_NAMES: [&str; 3] = ["nominal", "mass", "disturbance"];

const NOMINAL_TOML: &str = include_str!("../../scenarios/nominal.toml");
const MASS_TOML: &str = include_str!("../../scenarios/mass.toml");
const DISTURBANCE_TOML: &str = include_str!("../../scenarios/disturbance.toml");

/// Where the plant departs from the nominal vehicle the controller is designed for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variation {
    /// The plant's true mass; inertia is left unchanged, as in the paper's Sec. IV-A.
    pub mass_kg: f64,
}

/// The vehicle's state at `t = 0` (at rest unless a velocity is given; level, with a yaw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    pub yaw_rad: f64,
}

/// One experiment: what is flown, for how long, on which vehicle, in which world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub duration_s: f64,
    /// The control period and the plant's integration step (the paper's 0.002 s).
    pub dt_s: f64,
    /// RK4 sub-steps per control period, with the command held over all of them.
    pub substeps: u32,
    /// The nominal vehicle: what the controller knows.
    pub vehicle: VehicleParams,
    pub variation: Variation,
    pub disturbance: Disturbance,
    pub reference: ReferenceSpec,
    pub initial: InitialState,
}

impl Scenario {
    /// One of the paper's experiments by name (see [`BUILTIN_NAMES`]).
    pub fn builtin(name: &str) -> Result<Scenario, ConfigError> {
        let text = match name {
            "nominal" => NOMINAL_TOML,
            "mass" => MASS_TOML,
            "disturbance" => DISTURBANCE_TOML,
            _ => {
                return Err(ConfigError::UnknownName {
                    kind: "scenario",
                    name: name.to_string(),
                    expected: BUILTIN_NAMES.join(", "),
                });
            }
        };
        Scenario::from_toml(text, &format!("built-in scenario `{name}`"))
    }

    /// A built-in name, or else a path to a TOML file.
    pub fn load(name_or_path: &str) -> Result<Scenario, ConfigError> {
        if BUILTIN_NAMES.contains(&name_or_path) {
            return Scenario::builtin(name_or_path);
        }
        let path = Path::new(name_or_path);
        if path.extension().is_none_or(|e| e != "toml") && !path.exists() {
            return Scenario::builtin(name_or_path);
        }
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Scenario::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates a scenario; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, ConfigError> {
        parse_validated(text, origin)
    }

    /// The same scenario flown for `duration_s` instead (validated like a file's value: at most
    /// a day, [`crate::ranges::DURATION_S`]).
    pub fn with_duration(mut self, duration_s: f64) -> Result<Scenario, ConfigError> {
        self.duration_s = duration_s;
        self.validate(&mut Check::new("--duration"))?;
        Ok(self)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated scenario always serialises")
    }

    /// Number of control periods in the run.
    pub fn steps(&self) -> u64 {
        (self.duration_s / self.dt_s).round() as u64
    }

    /// The plant's true vehicle: the nominal one with the varied mass.
    pub fn plant_vehicle(&self) -> VehicleParams {
        VehicleParams {
            mass_kg: self.variation.mass_kg,
            ..self.vehicle
        }
    }
}

impl Validate for Scenario {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        if self.name.trim().is_empty() {
            return Err(c.invalid("name", "must not be empty"));
        }
        c.within("duration_s", self.duration_s, DURATION_S)?;
        c.within("dt_s", self.dt_s, DT_S)?;
        let steps = (self.duration_s / self.dt_s).round();
        if (steps * self.dt_s - self.duration_s).abs() > 1e-9 * self.duration_s.max(1.0) {
            return Err(c.invalid(
                "duration_s",
                format!(
                    "must be a whole number of dt_s ({}) periods, got {}",
                    self.dt_s, self.duration_s
                ),
            ));
        }
        let (low, high) = SUBSTEPS;
        if !(low..=high).contains(&self.substeps) {
            return Err(c.invalid(
                "substeps",
                format!("must be within [{low}, {high}], got {}", self.substeps),
            ));
        }
        c.section("vehicle", &self.vehicle)?;
        c.section("variation", &self.variation)?;
        c.section("disturbance", &self.disturbance)?;
        c.section("reference", &self.reference)?;
        c.section("initial", &self.initial)
    }
}

impl Validate for Variation {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.within("mass_kg", self.mass_kg, MASS_KG)
    }
}

impl Validate for InitialState {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.each_within("position_m", &self.position_m, POSITION_M)?;
        c.each_within("velocity_m_s", &self.velocity_m_s, SPEED_M_S)?;
        c.within("yaw_rad", self.yaw_rad, YAW_RAD)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_match_the_paper() {
        let nominal = Scenario::builtin("nominal").unwrap();
        assert_eq!(nominal.vehicle, VehicleParams::PAPER);
        assert_eq!(nominal.reference, ReferenceSpec::PAPER_HELIX);
        assert_eq!(nominal.steps(), 5000);
        assert_eq!(nominal.variation.mass_kg, 1.0);
        assert_eq!(nominal.disturbance, Disturbance::None);

        let mass = Scenario::builtin("mass").unwrap();
        assert_eq!(mass.plant_vehicle().mass_kg, 1.5);
        assert_eq!(mass.vehicle.mass_kg, 1.0);

        let disturbance = Scenario::builtin("disturbance").unwrap();
        assert_eq!(disturbance.disturbance, Disturbance::PAPER);
    }

    #[test]
    fn round_trips_through_toml() {
        let s = Scenario::builtin("disturbance").unwrap();
        let back = Scenario::from_toml(&s.to_toml(), "round trip").unwrap();
        assert_eq!(s, back);
    }

    fn nominal_with(edit: impl Fn(&str) -> String) -> Result<Scenario, ConfigError> {
        Scenario::from_toml(&edit(NOMINAL_TOML), "edited.toml")
    }

    #[test]
    fn unknown_field_is_named() {
        let err = nominal_with(|t| {
            t.replace("mass_kg = 1.0\ngravity", "mass_kg = 1.0\nmas = 2\ngravity")
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("unknown field `mas`"), "{msg}");
    }

    #[test]
    fn missing_field_is_named() {
        let err = nominal_with(|t| t.replace("arm_m = 0.24\n", "")).unwrap_err();
        assert!(err.to_string().contains("missing field `arm_m`"), "{err}");
    }

    #[test]
    fn negative_and_non_finite_values_are_named() {
        let err = nominal_with(|t| t.replace("arm_m = 0.24", "arm_m = -0.24")).unwrap_err();
        assert_eq!(err.field(), Some("vehicle.arm_m"), "{err}");
        let err = nominal_with(|t| t.replace("mass_kg = 1.0\ngravity", "mass_kg = nan\ngravity"))
            .unwrap_err();
        assert_eq!(err.field(), Some("vehicle.mass_kg"), "{err}");
        assert!(err.to_string().contains("finite"), "{err}");
        let err = nominal_with(|t| {
            t.replace(
                "inertia_kg_m2 = [8.1e-3, 8.1e-3, 14.23e-3]",
                "inertia_kg_m2 = [8.1e-3, inf, 14.23e-3]",
            )
        })
        .unwrap_err();
        assert_eq!(err.field(), Some("vehicle.inertia_kg_m2[1]"), "{err}");
    }

    #[test]
    fn duration_must_be_whole_periods() {
        let err =
            nominal_with(|t| t.replace("duration_s = 10.0", "duration_s = 10.001")).unwrap_err();
        assert_eq!(err.field(), Some("duration_s"), "{err}");
    }

    #[test]
    fn duration_override_is_validated() {
        let s = Scenario::builtin("nominal")
            .unwrap()
            .with_duration(2.0)
            .unwrap();
        assert_eq!(s.steps(), 1000);
        let err = Scenario::builtin("nominal")
            .unwrap()
            .with_duration(-1.0)
            .unwrap_err();
        assert_eq!(err.field(), Some("duration_s"));
    }

    #[test]
    fn unknown_builtin_lists_the_choices() {
        let err = Scenario::load("windy").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("`windy`") && msg.contains("nominal, mass, disturbance"),
            "{msg}"
        );
    }
}
