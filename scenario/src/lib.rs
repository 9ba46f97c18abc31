//! The scenario contract that every quadloop process reads.
//!
//! A scenario says what is flown and in which world: the vehicle's parameters (the nominal ones
//! the controller designs with, and the plant's true mass when they differ), the external
//! disturbance, the reference trajectory, the initial state and the timing. It is plain data,
//! loaded from TOML and validated field by field, so that a bad file is rejected with the name
//! of the field before anything flies.
//!
//! The paper's three experiments ship as built-ins ([`Scenario::builtin`]): `nominal`, `mass`
//! (+50 % plant mass) and `disturbance` (`1 - cos t` on x, y, z and yaw). Their TOML sources
//! live in `scenarios/` at the repository root, as templates for new scenarios. `mass-inertial`
//! is another reading of the mass experiment (+50 % translational inertia, weight unchanged), and
//! `MonteCarlo` (cargo feature `monte-carlo`) draws seeded, perturbed scenarios for robust
//! tuning.

mod disturbance;
mod error;
#[cfg(feature = "monte-carlo")]
mod monte_carlo;
pub mod ranges;
mod reference;
mod scenario;
mod validate;
mod vehicle;

pub use disturbance::Disturbance;
pub use error::ConfigError;
#[cfg(feature = "monte-carlo")]
pub use monte_carlo::{Interval, MonteCarlo, Stream};
pub use ranges::Range;
pub use reference::ReferenceSpec;
pub use scenario::{BUILTIN_NAMES, InitialState, Scenario, Variation};
pub use validate::{Check, Validate, parse_validated, read_config_file};
pub use vehicle::{DragModel, TranslationalDrag, VehicleParams};
