//! Quadrotor controllers behind one [`Controller`] trait.
//!
//! - [`Astsmc`]: the paper's adaptive super-twisting sliding mode controller (Sec. III) for
//!   position and attitude, with the equivalent control derived from `σ̇ = 0`.
//! - [`Pid`]: cascaded position PID and quaternion attitude PD, the classical baseline.
//! - [`Bsmc`]: backstepping sliding mode after Bouabdallah & Siegwart (2005).
//!
//! Around them: [`reference`] trajectories with analytic derivatives, the [`AdaptiveSuperTwisting`]
//! law of Shtessel, Taleb and Plestan (2012), the shared force-to-attitude step
//! ([`thrust_and_attitude`]), and [`gains`] loaded from TOML and validated. Controllers are plain
//! state machines: no clock, no I/O, and no heap allocation in [`Controller::update`].

mod astsmc;
mod bsmc;
pub mod gains;
mod kind;
mod model;
mod pid;
pub mod reference;
mod super_twisting;

pub use astsmc::Astsmc;
pub use bsmc::Bsmc;
pub use gains::{AstsmcGains, BsmcGains, Gains, PidGains};
pub use kind::{AnyController, ControllerKind};
pub use pid::Pid;
pub use plant::setpoint::thrust_and_attitude;
pub use reference::{ReferencePoint, Trajectory};
pub use super_twisting::{AdaptationLaw, AdaptiveSuperTwisting};

use nalgebra::Quaternion;
use plant::{State, Wrench};

/// Everything a controller sees at one control period.
#[derive(Debug, Clone, Copy)]
pub struct ControlInput<'a> {
    pub t_s: f64,
    /// Time since the previous update (the control period, or more after missed periods).
    pub dt_s: f64,
    pub state: &'a State,
    pub reference: &'a ReferencePoint,
}

/// What a controller commands, and what it aimed at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// `U1..U4`.
    pub wrench: Wrench,
    /// The attitude the position loop asked for (body to world); the attitude error of eq. 36 is
    /// measured against it.
    pub attitude_setpoint: Quaternion<f64>,
    /// Sliding variables and adaptive gains, for controllers that have them.
    pub telemetry: Option<Telemetry>,
}

/// Internal signals worth logging: per channel `x, y, z, q1, q2, q3`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Telemetry {
    pub sigma: [f64; 6],
    pub alpha: [f64; 6],
    pub beta: [f64; 6],
}

/// A quadrotor controller: state in, `U1..U4` out.
pub trait Controller {
    /// Computes the command for one period. Must not allocate.
    fn update(&mut self, input: &ControlInput) -> ControlOutput;

    /// Returns integrators, adaptive gains and memories to their initial values.
    fn reset(&mut self);
}
