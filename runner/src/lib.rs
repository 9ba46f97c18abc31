//! The one simulation loop of quadloop: controller and plant flown together for a scenario.
//!
//! - [`episode`]: [`fly`] (the order of one control period, and when to stop) and the
//!   [`Accumulator`] that scores every period; the tuner's offline and pipeline routes, the
//!   monitor's tracking and the tests' oracle all score with it, so their figures agree bit for
//!   bit for the same samples.
//! - [`trace`]: every period of an episode kept in memory, and [`FlightRecord`], the one CSV row
//!   of offline traces and live flights.
//!
//! Nothing here knows of processes or transport.

pub mod episode;
pub mod trace;

pub use episode::{
    Accumulator, DIVERGENCE_PENALTY, Divergence, EpisodeResult, FLY_AWAY_M, Outcome, Recorder,
    StepRecord, fly,
};
pub use trace::{FlightRecord, Trace, TraceRow};
