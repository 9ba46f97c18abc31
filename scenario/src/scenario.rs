//! A complete scenario: timing, vehicle, variation, disturbance, reference, initial state.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ranges::{
    DT_S, DURATION_S, INERTIA_KG_M2, MASS_KG, MOTOR_TIME_CONSTANT_S, NAME_CHARS, POSITION_M,
    SPEED_M_S, SUBSTEPS, YAW_RAD,
};
use crate::{
    Check, ConfigError, Disturbance, Range, ReferenceSpec, Validate, VehicleParams, parse_validated,
};

/// Names accepted by [`Scenario::builtin`].
pub const BUILTIN_NAMES: [&str; 4] = ["nominal", "mass", "disturbance", "mass-inertial"];

const NOMINAL_TOML: &str = include_str!("../../scenarios/nominal.toml");
const MASS_TOML: &str = include_str!("../../scenarios/mass.toml");
const DISTURBANCE_TOML: &str = include_str!("../../scenarios/disturbance.toml");
const MASS_INERTIAL_TOML: &str = include_str!("../../scenarios/mass-inertial.toml");

/// Where the plant departs from the nominal vehicle the controller is designed for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variation {
    /// The plant's true mass: its weight and, unless `translational_inertia_kg` says otherwise,
    /// its resistance to linear acceleration. The rotational inertia is left unchanged unless
    /// `inertia_kg_m2` is given, as in the paper's Sec. IV-A.
    pub mass_kg: f64,
    /// The plant's translational inertia when it differs from its weight's mass (the
    /// `mass-inertial` reading of Sec. IV-A: +50 % inertia, weight unchanged), kg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translational_inertia_kg: Option<f64>,
    /// The plant's true body inertia diagonal, when it differs from the nominal one, kg m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<[f64; 3]>,
    /// The plant's true motor time constant, when it differs from the nominal one, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor_time_constant_s: Option<f64>,
}

impl Variation {
    /// The plant is the nominal vehicle with this true mass, nothing else changed.
    pub fn mass(mass_kg: f64) -> Variation {
        Variation {
            mass_kg,
            translational_inertia_kg: None,
            inertia_kg_m2: None,
            motor_time_constant_s: None,
        }
    }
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
            "mass-inertial" => MASS_INERTIAL_TOML,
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
        let text = crate::read_config_file(path)?;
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

    /// The plant's true vehicle: the nominal one with the variation applied.
    ///
    /// The plant's translational dynamics are `m_i v̇ = U1 R e3 - m g e3 - D(v)` with the
    /// inertial mass `m_i` and the weight's mass `m`. [`VehicleParams`] has one mass, so a
    /// translational inertia that differs from the weight is given as `mass_kg = m_i` and
    /// `gravity_m_s2 = g m / m_i`: the same equation, the same weight `m g` (and so the same hover
    /// rotor speed), and every `mass_kg * gravity_m_s2` the plant computes is still the weight.
    pub fn plant_vehicle(&self) -> VehicleParams {
        let v = &self.variation;
        let inertial = v.translational_inertia_kg.unwrap_or(v.mass_kg);
        VehicleParams {
            mass_kg: inertial,
            gravity_m_s2: self.vehicle.gravity_m_s2 * v.mass_kg / inertial,
            inertia_kg_m2: v.inertia_kg_m2.unwrap_or(self.vehicle.inertia_kg_m2),
            motor_time_constant_s: v
                .motor_time_constant_s
                .unwrap_or(self.vehicle.motor_time_constant_s),
            ..self.vehicle
        }
    }
}

impl Validate for Scenario {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        if self.name.trim().is_empty() {
            return Err(c.invalid("name", "must not be empty"));
        }
        let chars = self.name.chars().count();
        if chars > NAME_CHARS {
            return Err(c.invalid(
                "name",
                format!("must be at most {NAME_CHARS} characters, got {chars}"),
            ));
        }
        // The name becomes part of file names (`tuner evaluate`'s `<controller>-<name>-...`):
        // no path separators, no `..`, nothing a terminal or a file system treats specially.
        let allowed = |ch: char| ch.is_ascii_alphanumeric() || matches!(ch, '-' | '_' | '.');
        if !self.name.chars().all(allowed) || self.name.starts_with('.') {
            return Err(c.invalid(
                "name",
                format!(
                    "must be ASCII letters, digits, `-`, `_` and `.`, not starting with `.`, got {:?}",
                    self.name
                ),
            ));
        }
        c.within("duration_s", self.duration_s, DURATION_S)?;
        c.within("dt_s", self.dt_s, DT_S)?;
        let steps = (self.duration_s / self.dt_s).round();
        if steps < 1.0 {
            return Err(c.invalid(
                "duration_s",
                format!(
                    "must be at least one period (dt_s = {} s), got {}",
                    self.dt_s, self.duration_s
                ),
            ));
        }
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
        // The rotors' lag is integrated by the same RK4 step as the rest: a time constant below
        // the step's stability limit (h/τ < 2.785 on the real axis) makes the rotor speeds blow
        // up within a few steps. Require twice the limit's margin, or no lag at all.
        let h_s = self.dt_s / f64::from(self.substeps);
        for (field, tau) in [
            (
                "vehicle.motor_time_constant_s",
                self.vehicle.motor_time_constant_s,
            ),
            (
                "variation.motor_time_constant_s",
                self.plant_vehicle().motor_time_constant_s,
            ),
        ] {
            if tau > 0.0 && tau < 0.5 * h_s {
                return Err(c.invalid(
                    field,
                    format!(
                        "must be 0 (no lag) or at least half the RK4 step dt_s / substeps \
                         ({}), got {tau}: RK4 is unstable on a faster lag",
                        0.5 * h_s
                    ),
                ));
            }
        }
        c.section("disturbance", &self.disturbance)?;
        c.section("reference", &self.reference)?;
        c.section("initial", &self.initial)
    }
}

impl Validate for Variation {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.within("mass_kg", self.mass_kg, MASS_KG)?;
        if let Some(m) = self.translational_inertia_kg {
            c.within("translational_inertia_kg", m, MASS_KG)?;
            // The plant flies it as gravity g m / m_i: keep that within the gravity range too.
            c.within(
                "translational_inertia_kg",
                m,
                Range::closed(self.mass_kg / 10.0, self.mass_kg * 10.0, "kg"),
            )?;
        }
        if let Some(j) = &self.inertia_kg_m2 {
            c.each_within("inertia_kg_m2", j, INERTIA_KG_M2)?;
        }
        if let Some(tau) = self.motor_time_constant_s {
            c.within("motor_time_constant_s", tau, MOTOR_TIME_CONSTANT_S)?;
        }
        Ok(())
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
    fn a_motor_lag_faster_than_rk4_can_follow_is_rejected() {
        let lagged = |tau: &str| {
            nominal_with(|t| {
                t.replace(
                    "motor_time_constant_s = 0.0 ",
                    &format!("motor_time_constant_s = {tau} "),
                )
            })
        };
        assert!(lagged("0.05").is_ok() && lagged("0.001").is_ok());
        let err = lagged("0.0002").unwrap_err();
        assert_eq!(err.field(), Some("vehicle.motor_time_constant_s"), "{err}");
        // With 10 substeps the step is 0.2 ms and 0.2 ms of lag is within reach.
        let fine = nominal_with(|t| {
            t.replace("substeps = 1", "substeps = 10").replace(
                "motor_time_constant_s = 0.0 ",
                "motor_time_constant_s = 0.0002 ",
            )
        });
        assert!(fine.is_ok(), "{fine:?}");
    }

    #[test]
    fn mass_inertial_keeps_the_weight_and_adds_only_inertia() {
        let (mass, inertial) = (
            Scenario::builtin("mass").unwrap(),
            Scenario::builtin("mass-inertial").unwrap(),
        );
        let (heavy, sluggish) = (mass.plant_vehicle(), inertial.plant_vehicle());
        let weight = |v: &VehicleParams| v.mass_kg * v.gravity_m_s2;
        // Both resist linear acceleration like 1.5 kg; only `mass` weighs 1.5 kg.
        assert_eq!(heavy.mass_kg, 1.5);
        assert_eq!(sluggish.mass_kg, 1.5);
        assert!((weight(&heavy) - 1.5 * 9.81).abs() < 1e-12);
        assert!((weight(&sluggish) - weight(&VehicleParams::PAPER)).abs() < 1e-12);
        assert!(
            (sluggish.hover_rotor_speed_rad_s() - VehicleParams::PAPER.hover_rotor_speed_rad_s())
                .abs()
                < 1e-9
        );
        assert_eq!(sluggish.inertia_kg_m2, VehicleParams::PAPER.inertia_kg_m2);
        assert_eq!(inertial.vehicle, VehicleParams::PAPER);
        // Out of range: named.
        let text = MASS_INERTIAL_TOML.replace(
            "translational_inertia_kg = 1.5",
            "translational_inertia_kg = 1e6",
        );
        let err = Scenario::from_toml(&text, "edited.toml").unwrap_err();
        assert_eq!(err.field(), Some("variation.translational_inertia_kg"));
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
