//! The quadrotor plant: the paper's quaternion model (Sec. II, eq. 6-16) with the printed typos
//! fixed, integrated by fixed-step RK4 with a zero-order hold on the command.
//!
//! - [`State`]: position, velocity, attitude quaternion (body to world, Hamilton, scalar first),
//!   body rates and the four rotor speeds.
//! - [`Wrench`]: the paper's inputs `U1..U4` (total thrust and the three body torques).
//! - [`Mixer`]: eq. 15 and its inverse, with motor speed limits.
//! - [`Plant`]: the vehicle in its world (true parameters, disturbance), stepped by [`Plant::step`].
//! - [`attitude`]: quaternion helpers shared with the controllers.
//!
//! Conventions: world frame z up, gravity along -z; see `docs/model.md` for every equation and
//! each departure from the print. Nothing here allocates, reads a clock or does I/O.

pub mod attitude;
mod dynamics;
pub mod failsafe;
mod mixer;
mod plant;
pub mod setpoint;
mod state;

pub use failsafe::{Failsafe, FailsafeParams, Mode, Watchdog};
pub use mixer::{Allocation, Mixer};
pub use plant::{Plant, StepReport};
pub use state::{State, Wrench};
