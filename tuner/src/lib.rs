//! The offline side of quadloop: controller and plant flown together in one process.
//!
//! Every figure comes from the `runner` crate's closed loop (`runner::fly`).
//! - [`evaluate`] and [`compare`]: the `tuner evaluate` and `tuner compare` commands.
//! - [`report`]: the plots and tables they produce; [`paper`]: the paper's published figures;
//!   [`paper_gains`]: where the paper's gains break (`tuner paper-gains`).
//! - [`tune`], [`pso`], [`fitness`], [`scenarios`]: `tuner pso` on one scenario, a set or
//!   Monte-Carlo draws; [`robust`]: `tuner robust`, tuned against default gains on held-out
//!   draws; [`evaluators`], [`distributed`], [`pipeline`]: who flies the candidates.

pub mod compare;
pub mod distributed;
mod error;
pub mod evaluate;
pub mod evaluators;
pub mod fitness;
pub mod output;
pub mod paper;
pub mod paper_gains;
pub mod pipeline;
pub mod report;
pub mod robust;
pub mod scenarios;
pub mod tune;

pub use error::TunerError;
/// The swarm (its own crate: no flight in it, so its tests and its mutants build in seconds).
pub use pso;
