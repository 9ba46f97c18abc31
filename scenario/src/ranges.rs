//! The accepted range of every scenario field, in one table (documented in `docs/model.md`,
//! "Accepted ranges"). The ranges admit every real quadrotor, from a 27 g Crazyflie 2.1
//! (`J ≈ 1.4e-5 kg m²`, `kf ≈ 2.9e-8 N s²`, `d ≈ 7e-10 N m s²`, 3.3 cm moment arm, ~2 500 rad/s
//! rotors) to a 100 kg multirotor (`J` of tens of kg m², `kf` up to ~0.1 N s² on slow 1.5 m
//! rotors), with margin on both sides, and reject values that are typos or overflows (gravity
//! `1e300`, a radius of `1e308`, an inertia of `1e-300`, a flight of `1e12` s).

use std::f64::consts::TAU;
use std::fmt;

/// An interval a field must lie within, with its unit for the error message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: f64,
    pub max: f64,
    /// `(min, max]` instead of `[min, max]`: for a quantity that must be positive but has no
    /// meaningful smallest value (gravity, duration).
    pub min_exclusive: bool,
    pub unit: &'static str,
}

impl Range {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_exclusive: false,
            unit,
        }
    }

    /// `(min, max]`.
    pub const fn above(min: f64, max: f64, unit: &'static str) -> Range {
        Range {
            min,
            max,
            min_exclusive: true,
            unit,
        }
    }

    /// Whether `value` lies within (never for NaN).
    pub fn contains(&self, value: f64) -> bool {
        let above_min = if self.min_exclusive {
            value > self.min
        } else {
            value >= self.min
        };
        above_min && value <= self.max
    }
}

/// A number as people write it, `0.002`, `86400`, `1e-10`, `1e300`, rather than
/// `0.0000000001` or 301 digits; exact either way (the shortest form that reads back the same).
#[derive(Debug, Clone, Copy)]
pub struct Number(pub f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() || (1e-3..1e5).contains(&v.abs()) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.min_exclusive { "(" } else { "[" };
        write!(f, "{open}{}, {}]", Number(self.min), Number(self.max))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// One day: the longest run.
pub const DURATION_S: Range = Range::above(0.0, 86_400.0, "s");
/// The control period: 10 µs (100 kHz) to 100 ms (10 Hz).
pub const DT_S: Range = Range::closed(1e-5, 0.1, "s");
/// A scenario's `name`, in characters: it names output files, plots and log records.
pub const NAME_CHARS: usize = 64;
/// The largest configuration file read (scenario, distribution, gains): the shipped ones are
/// about 2 KiB.
pub const CONFIG_FILE_BYTES: u64 = 1 << 20;
/// RK4 sub-steps per control period.
pub const SUBSTEPS: (u32, u32) = (1, 1000);

/// Vehicle mass (nominal and the plant's true one): 1 g to 1 t.
pub const MASS_KG: Range = Range::closed(1e-3, 1e3, "kg");
/// Gravity: any positive value up to 10 g (Earth 9.81, Moon 1.62, Mars 3.71).
pub const GRAVITY_M_S2: Range = Range::above(0.0, 100.0, "m/s²");
/// Each diagonal element of the body inertia.
pub const INERTIA_KG_M2: Range = Range::closed(1e-6, 1e3, "kg m²");
/// The moment arm `l`: 1 mm to 10 m.
pub const ARM_M: Range = Range::closed(1e-3, 10.0, "m");
/// Rotor thrust coefficient `kf`.
pub const THRUST_COEFF_N_S2: Range = Range::closed(1e-10, 1.0, "N s²");
/// Rotor drag torque coefficient `d`.
pub const DRAG_TORQUE_COEFF_N_M_S2: Range = Range::closed(1e-13, 1.0, "N m s²");
/// Inertia of one rotor about its spin axis (0: no gyroscopic terms).
pub const ROTOR_INERTIA_KG_M2: Range = Range::closed(0.0, 1.0, "kg m²");
/// Each translational drag coefficient, linear (N s/m) or quadratic (N s²/m²).
pub const TRANSLATIONAL_DRAG: Range = Range::closed(0.0, 1e3, "N s/m or N s²/m²");
/// Each aerodynamic friction moment coefficient `C_a`.
pub const ROTATIONAL_DRAG_N_M_S: Range = Range::closed(0.0, 100.0, "N m s");
/// Rotor speed limits (minimum and maximum): up to ~95 000 rpm.
pub const ROTOR_SPEED_RAD_S: Range = Range::closed(0.0, 1e4, "rad/s");
/// First-order motor lag (0: none).
pub const MOTOR_TIME_CONSTANT_S: Range = Range::closed(0.0, 10.0, "s");

/// Each disturbance amplitude on the world accelerations: up to 10 g.
pub const DISTURBANCE_LINEAR_M_S2: Range = Range::closed(-100.0, 100.0, "m/s²");
/// Each disturbance amplitude on the body angular accelerations.
pub const DISTURBANCE_ANGULAR_RAD_S2: Range = Range::closed(-1e3, 1e3, "rad/s²");
/// The disturbance's angular frequency.
pub const DISTURBANCE_FREQUENCY_RAD_S: Range = Range::closed(0.0, 1e3, "rad/s");

/// A Monte-Carlo multiplier of a nominal quantity (mass, inertia): a tenth to ten times.
pub const SCALE: Range = Range::closed(0.1, 10.0, "");

/// Every position (references, the initial state) and the figure-eight's altitude: within 10 km
/// of the origin per axis.
pub const POSITION_M: Range = Range::closed(-1e4, 1e4, "m");
/// The helix's radius and the figure-eight's amplitudes: up to 1 km.
pub const EXTENT_M: Range = Range::closed(0.0, 1e3, "m");
/// The helix's angular rate.
pub const ANGULAR_RATE_RAD_S: Range = Range::closed(-100.0, 100.0, "rad/s");
/// Speeds: the helix's climb rate and each initial velocity component (360 km/h).
pub const SPEED_M_S: Range = Range::closed(-100.0, 100.0, "m/s");
/// Every yaw: one turn either way.
pub const YAW_RAD: Range = Range::closed(-TAU, TAU, "rad");
/// When the step reference steps: within the longest run.
pub const STEP_TIME_S: Range = Range::closed(0.0, 86_400.0, "s");
/// The figure-eight's period: 0.1 s to a day.
pub const PERIOD_S: Range = Range::closed(0.1, 86_400.0, "s");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_print_as_written() {
        assert_eq!(GRAVITY_M_S2.to_string(), "(0, 100] m/s²");
        assert_eq!(THRUST_COEFF_N_S2.to_string(), "[1e-10, 1] N s²");
        assert_eq!(DURATION_S.to_string(), "(0, 86400] s");
        assert_eq!(MASS_KG.to_string(), "[0.001, 1000] kg");
        assert_eq!(DT_S.to_string(), "[1e-5, 0.1] s");
        assert_eq!(Number(1e300).to_string(), "1e300");
        assert_eq!(Number(-2.5e-7).to_string(), "-2.5e-7");
        assert_eq!(Number(9.81).to_string(), "9.81");
    }

    #[test]
    fn bounds_are_inclusive_unless_marked() {
        assert!(GRAVITY_M_S2.contains(100.0) && !GRAVITY_M_S2.contains(0.0));
        assert!(GRAVITY_M_S2.contains(f64::MIN_POSITIVE));
        assert!(MASS_KG.contains(1e-3) && MASS_KG.contains(1e3));
        assert!(!MASS_KG.contains(f64::NAN) && !MASS_KG.contains(f64::INFINITY));
    }
}
