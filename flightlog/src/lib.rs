//! Flight logs in the formats control engineers already read, written off the control path.
//!
//! - [`Frame`]: one control period as the logs see it (state, command, reference, attitude
//!   setpoint, tracking error, loop figures), built from the bus's samples by the monitor and
//!   from [`runner::trace::TraceRow`] by the tuner.
//! - [`schema`]: the channels and their protobuf messages (`quadloop.*` and Foxglove's
//!   `foxglove.FrameTransform`, `foxglove.PoseInFrame`, `foxglove.Log`).
//! - [`McapLog`]: an `.mcap` file of those channels in zstd chunks, with per-channel counts.
//! - [`LiveServer`]: the same channels over Foxglove's WebSocket protocol
//!   (`foxglove.websocket.v1`), dropping and counting what a slow viewer cannot take.
//! - [`Record`]: what a run records (`mcap`, `csv` or `both`).

mod error;
mod frame;
pub mod live;
pub mod mcap_log;
pub mod schema;

pub use error::FlightLogError;
pub use frame::{Frame, LoopFrame, Telemetry};
pub use live::{LiveServer, LiveStats};
pub use mcap_log::{McapLog, McapStats};

/// Which files a run records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Record {
    /// `.mcap` only (the default: a fifteenth of the CSV's size).
    #[default]
    Mcap,
    Csv,
    Both,
}

impl Record {
    pub fn mcap(self) -> bool {
        matches!(self, Record::Mcap | Record::Both)
    }

    pub fn csv(self) -> bool {
        matches!(self, Record::Csv | Record::Both)
    }
}

impl std::str::FromStr for Record {
    type Err = FlightLogError;

    fn from_str(s: &str) -> Result<Record, FlightLogError> {
        match s {
            "mcap" => Ok(Record::Mcap),
            "csv" => Ok(Record::Csv),
            "both" => Ok(Record::Both),
            _ => Err(FlightLogError::Record(s.to_string())),
        }
    }
}

/// Where the live view listens unless told otherwise (loopback only).
pub const DEFAULT_LIVE_ADDR: &str = "127.0.0.1:8765";
