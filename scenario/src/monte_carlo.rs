//! Seeded distributions of perturbed scenarios, for tuning that must hold beyond one flight.

use serde::{Deserialize, Serialize};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::ranges::{
    DISTURBANCE_ANGULAR_RAD_S2, DISTURBANCE_FREQUENCY_RAD_S, DISTURBANCE_LINEAR_M_S2,
    MOTOR_TIME_CONSTANT_S, POSITION_M, SCALE,
};
use crate::validate::Check;
use crate::{ConfigError, Disturbance, Range, Scenario, Validate, Variation, parse_validated};

const SHIPPED_TOML: &str = include_str!("../../scenarios/monte-carlo.toml");

/// `[low, high]`, drawn uniformly.
pub type Interval = [f64; 2];

/// What a [`MonteCarlo`] distribution perturbs, each uniformly within its interval. The nominal
/// vehicle (what the controller knows) is the base scenario's; the draws change the plant and
/// its world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarlo {
    /// The built-in scenario the draws perturb.
    pub base: String,
    /// The plant's true mass over the nominal one.
    pub mass_scale: Interval,
    /// Each diagonal element of the plant's body inertia over the nominal one (per axis).
    pub inertia_scale: Interval,
    /// Amplitude of `A (1 - cos ωt)` on each world axis (per axis), m/s².
    pub disturbance_linear_m_s2: Interval,
    /// Amplitude on the body yaw acceleration, rad/s².
    pub disturbance_yaw_rad_s2: Interval,
    pub disturbance_frequency_rad_s: Interval,
    /// Added to the base's initial position on each axis, m.
    pub initial_offset_m: Interval,
    /// The plant's first-order motor lag, s.
    pub motor_time_constant_s: Interval,
}

/// Which sequence of draws: the ones tuning flies, or the held-out ones it never sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    Tuning,
    HeldOut,
}

impl Stream {
    /// The ChaCha stream of draw `index`: tuning uses 0..2³², held-out draws 2³²... so that no
    /// held-out draw is a tuning draw for the same seed, whatever the counts.
    fn id(self, index: u32) -> u64 {
        match self {
            Stream::Tuning => u64::from(index),
            Stream::HeldOut => (1 << 32) | u64::from(index),
        }
    }
}

impl MonteCarlo {
    /// `scenarios/monte-carlo.toml`, shipped in the binary.
    pub fn shipped() -> MonteCarlo {
        MonteCarlo::from_toml(SHIPPED_TOML, "built-in `monte-carlo`")
            .expect("the shipped distribution is valid")
    }

    /// `monte-carlo` (the shipped distribution) or a path to a TOML file.
    pub fn load(name_or_path: &str) -> Result<MonteCarlo, ConfigError> {
        if name_or_path == "monte-carlo" {
            return Ok(MonteCarlo::shipped());
        }
        let text = crate::read_config_file(name_or_path.as_ref())?;
        MonteCarlo::from_toml(&text, name_or_path)
    }

    pub fn from_toml(text: &str, origin: &str) -> Result<MonteCarlo, ConfigError> {
        parse_validated(text, origin)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a distribution always serialises")
    }

    /// Draw `index` of `stream` for `seed`: a pure function of the three, so a worker process
    /// given the distribution, the seed and the index flies the very scenario the tuner means.
    pub fn draw(&self, seed: u64, stream: Stream, index: u32) -> Scenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream.id(index));
        let mut uniform = |[low, high]: Interval| low + (high - low) * rng.random::<f64>();
        let mut s = Scenario::builtin(&self.base).expect("validated base");
        let nominal = s.vehicle;
        let mass_kg = s.variation.mass_kg * uniform(self.mass_scale);
        let inertia_kg_m2: [f64; 3] =
            std::array::from_fn(|i| nominal.inertia_kg_m2[i] * uniform(self.inertia_scale));
        let linear_m_s2: [f64; 3] = std::array::from_fn(|_| uniform(self.disturbance_linear_m_s2));
        let yaw = uniform(self.disturbance_yaw_rad_s2);
        let frequency_rad_s = uniform(self.disturbance_frequency_rad_s);
        for p in &mut s.initial.position_m {
            *p += uniform(self.initial_offset_m);
        }
        let motor_time_constant_s = uniform(self.motor_time_constant_s);
        s.variation = Variation {
            mass_kg,
            inertia_kg_m2: Some(inertia_kg_m2),
            motor_time_constant_s: Some(motor_time_constant_s),
            ..Variation::mass(mass_kg)
        };
        s.disturbance = Disturbance::OneMinusCos {
            linear_m_s2,
            angular_rad_s2: [0.0, 0.0, yaw],
            frequency_rad_s,
        };
        let tag = match stream {
            Stream::Tuning => "draw",
            Stream::HeldOut => "held-out",
        };
        s.name = format!("{}-{tag}-{seed}-{index}", self.base);
        s
    }

    /// Draws `0..count` of `stream`.
    pub fn draws(&self, seed: u64, stream: Stream, count: u32) -> Vec<Scenario> {
        (0..count).map(|i| self.draw(seed, stream, i)).collect()
    }
}

impl Validate for MonteCarlo {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        if !crate::BUILTIN_NAMES.contains(&self.base.as_str()) {
            return Err(c.invalid(
                "base",
                format!(
                    "must be a built-in scenario ({}), got `{}`",
                    crate::BUILTIN_NAMES.join(", "),
                    self.base
                ),
            ));
        }
        let interval = |field: &str, [low, high]: Interval, range: Range| {
            c.each_within(field, &[low, high], range)?;
            if low > high {
                return Err(c.invalid(
                    field,
                    format!("must be [low, high] with low <= high, got [{low}, {high}]"),
                ));
            }
            Ok(())
        };
        interval("mass_scale", self.mass_scale, SCALE)?;
        interval("inertia_scale", self.inertia_scale, SCALE)?;
        interval(
            "disturbance_linear_m_s2",
            self.disturbance_linear_m_s2,
            DISTURBANCE_LINEAR_M_S2,
        )?;
        interval(
            "disturbance_yaw_rad_s2",
            self.disturbance_yaw_rad_s2,
            DISTURBANCE_ANGULAR_RAD_S2,
        )?;
        interval(
            "disturbance_frequency_rad_s",
            self.disturbance_frequency_rad_s,
            DISTURBANCE_FREQUENCY_RAD_S,
        )?;
        interval("initial_offset_m", self.initial_offset_m, POSITION_M)?;
        interval(
            "motor_time_constant_s",
            self.motor_time_constant_s,
            MOTOR_TIME_CONSTANT_S,
        )?;
        // Every draw is a valid scenario: check the extremes of the scaled quantities.
        let base = Scenario::builtin(&self.base).expect("checked above");
        let [tau_low, tau_high] = self.motor_time_constant_s;
        let h_s = base.dt_s / f64::from(base.substeps);
        if tau_high > 0.0 && tau_low < 0.5 * h_s {
            return Err(c.invalid(
                "motor_time_constant_s[0]",
                format!(
                    "must be at least half the base's RK4 step ({}) unless the interval is [0, 0]: \
                     RK4 is unstable on a faster lag, got {tau_low}",
                    0.5 * h_s
                ),
            ));
        }
        for (field, [low, high], nominal, range) in [
            (
                "mass_scale",
                self.mass_scale,
                base.variation.mass_kg,
                crate::ranges::MASS_KG,
            ),
            (
                "inertia_scale",
                self.inertia_scale,
                base.vehicle
                    .inertia_kg_m2
                    .iter()
                    .copied()
                    .fold(f64::NAN, f64::min),
                crate::ranges::INERTIA_KG_M2,
            ),
        ] {
            for (i, scale) in [low, high].into_iter().enumerate() {
                if !range.contains(nominal * scale) {
                    return Err(c.invalid(
                        &format!("{field}[{i}]"),
                        format!(
                            "gives {} for the base's {nominal}, outside {range}",
                            nominal * scale
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Validate;

    #[test]
    fn draws_are_reproducible_distinct_and_valid() {
        let mc = MonteCarlo::shipped();
        let a = mc.draws(7, Stream::Tuning, 20);
        assert_eq!(a, mc.draws(7, Stream::Tuning, 20));
        // A draw depends on its index only, not on how many were drawn before it.
        assert_eq!(a[13], mc.draw(7, Stream::Tuning, 13));
        let held = mc.draws(7, Stream::HeldOut, 20);
        let other_seed = mc.draws(8, Stream::Tuning, 20);
        for (i, s) in a.iter().enumerate() {
            s.validate(&mut Check::new("draw")).unwrap();
            held[i].validate(&mut Check::new("held-out")).unwrap();
            for t in held.iter().chain(&other_seed) {
                assert_ne!(s.variation, t.variation);
            }
            let v = s.plant_vehicle();
            assert!((0.8..=1.5).contains(&v.mass_kg));
            assert!((0.02..=0.06).contains(&v.motor_time_constant_s));
            for (j, p) in s.initial.position_m.iter().enumerate() {
                assert!(p.abs() <= 0.3, "{j}: {p}");
            }
            // The controller's vehicle is untouched.
            assert_eq!(s.vehicle, crate::VehicleParams::PAPER);
        }
    }

    #[test]
    fn the_draws_cover_their_intervals() {
        let mc = MonteCarlo::shipped();
        let masses: Vec<f64> = mc
            .draws(1, Stream::Tuning, 400)
            .iter()
            .map(|s| s.variation.mass_kg)
            .collect();
        let (lo, hi) = masses
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &m| (l.min(m), h.max(m)));
        assert!(lo < 0.81 && hi > 1.49, "{lo}..{hi}");
        let mean = masses.iter().sum::<f64>() / masses.len() as f64;
        // Uniform on [0.8, 1.5]: mean 1.15, standard error 0.2 / √400 = 0.01.
        assert!((mean - 1.15).abs() < 0.04, "{mean}");
    }

    #[test]
    fn bad_distributions_are_rejected_with_their_field() {
        let edit = |from: &str, to: &str| {
            let text = SHIPPED_TOML.replace(from, to);
            assert_ne!(text, SHIPPED_TOML, "{from}");
            MonteCarlo::from_toml(&text, "mc.toml").unwrap_err()
        };
        for (from, to, field) in [
            (
                "[0.8, 1.5]                 #",
                "[1.5, 0.8]  #",
                "mass_scale",
            ),
            (
                "mass_scale = [0.8, 1.5]",
                "mass_scale = [0.0, 1.5]",
                "mass_scale[0]",
            ),
            (
                "inertia_scale = [0.8, 1.5]",
                "inertia_scale = [0.8, 1e300]",
                "inertia_scale[1]",
            ),
            (
                "[-1.5, 1.5]   # A of",
                "[-1.5, 1e9]   # A of",
                "disturbance_linear_m_s2[1]",
            ),
            (
                "= [0.5, 2.0]",
                "= [-1.0, 2.0]",
                "disturbance_frequency_rad_s[0]",
            ),
            (
                "= [0.02, 0.06]",
                "= [0.02, 20.0]",
                "motor_time_constant_s[1]",
            ),
            (
                "= [0.02, 0.06]",
                "= [0.0, 0.06]",
                "motor_time_constant_s[0]",
            ),
            ("base = \"nominal\"", "base = \"windy\"", "base"),
        ] {
            let err = edit(from, to);
            assert_eq!(err.field(), Some(field), "{from} -> {to}: {err}");
            assert!(err.to_string().contains("mc.toml"), "{err}");
        }
        let err =
            MonteCarlo::from_toml(&SHIPPED_TOML.replace("mass_scale", "mass_scal"), "mc.toml")
                .unwrap_err();
        assert!(err.to_string().contains("mass_scal"), "{err}");
    }
}
