//! The monitor: watches the loop from off its path and reports on it.
//!
//! - [`LatencyHistogram`]: HdrHistogram of nanosecond figures (1 µs to 10 s, 3 significant
//!   digits) with the percentiles of `summary.json` and the `.hgrm` text of HdrHistogram's tools.
//! - [`SequenceAccount`]: published, received and lost samples of a topic, from their `seq`.
//! - [`Tracker`]: pairs each state with the command that answered it and keeps the tracking
//!   error, ITAE and control statistics with the same code as the offline runner.
//! - [`Recorder`]: writes `flight.mcap` and/or `samples.csv` (`runner::FlightRecord` rows, the
//!   schema of offline traces; flushed at least every 100 ms) and feeds the live Foxglove view,
//!   from its own thread; [`read_samples`] reads the CSV back.
//! - [`verdict`]: clean, or corrupted for named reasons with their exit codes.
//! - [`Summary`]: the schema of `summary.json` (`docs/pipeline.md`).
//! - [`report`]: `summary.json`, `summary.txt`, `latency.hgrm` and the plots of a finished run.
//!
//! The `monitor` process itself is the `monitor-node` crate.

mod accounting;
mod error;
pub mod events;
mod histogram;
mod recorder;
pub mod report;
mod samples;
mod summary;
mod tracker;
pub mod verdict;

pub use accounting::SequenceAccount;
pub use error::{MonitorError, io_error};
pub use histogram::{Histograms, LatencyHistogram, Percentiles};
pub use recorder::{RecordTo, Recorded, Recorder, Row};
pub use samples::{read_samples, sample_record};
pub use summary::{LiveSummary, SCHEMA, Summary, TopicCounts};
pub use tracker::{Pair, Tracker};

/// The files that hold a monitor's record of a flight: a directory holding any of them has been
/// flown into, and a second record there would be taken for (or overwrite) the first.
pub const FLIGHT_RECORD: [&str; 3] = ["summary.json", "flight.mcap", "samples.csv"];

/// How late the plant published a state after its period's deadline (0 in lockstep).
pub fn wake_latency_ns(h: &bus::payload::StateHeader) -> u64 {
    if h.deadline_ns == 0 {
        0
    } else {
        h.publish_stamp_ns.saturating_sub(h.deadline_ns)
    }
}
