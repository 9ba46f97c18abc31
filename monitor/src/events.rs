//! Timed events of a flight for `summary.json`: sample gaps, mode changes, process deaths and
//! restarts, and when tracking came back.

use serde::{Deserialize, Serialize};

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// `lost` samples of `topic` never arrived before this one.
    Gap { topic: String, lost: u64 },
    /// The plant changed mode (`normal`, `failsafe`, `handover`) at `tick`.
    ModeChange { from: String, to: String, tick: u64 },
    /// A plant run started (the first one, or a restarted plant's).
    PlantRun { run_id: u64 },
    /// The command sequence started over: a (re)started controller.
    ControllerRun,
    /// The process's node died (iceoryx2 lists it dead) or left the bus mid-run (another
    /// process had already removed it, or it exited).
    ProcessDied { process: String },
    /// A process of that name is on the bus again.
    ProcessBack { process: String },
    /// The plant published nothing for `ticks` periods (it was frozen or starved) and the
    /// watchdog flew them; `duration_ms` between its last two states.
    PlantStalled { ticks: u64, duration_ms: f64 },
    /// After a failsafe (or a new run), the position error is under 10 cm again, `after_s`
    /// of simulated time after the plant went back to NORMAL.
    TrackingRecovered { after_s: f64, error_m: f64 },
}

impl EventKind {
    /// The `kind` of the event's JSON.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::Gap { .. } => "gap",
            EventKind::ModeChange { .. } => "mode_change",
            EventKind::PlantRun { .. } => "plant_run",
            EventKind::ControllerRun => "controller_run",
            EventKind::ProcessDied { .. } => "process_died",
            EventKind::ProcessBack { .. } => "process_back",
            EventKind::PlantStalled { .. } => "plant_stalled",
            EventKind::TrackingRecovered { .. } => "tracking_recovered",
        }
    }
}

/// One event: when (monitor wall clock since it started, and simulated time) and what.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub wall_s: f64,
    pub sim_time_s: f64,
    #[serde(flatten)]
    pub kind: EventKind,
}

pub fn mode_name(mode: u32) -> &'static str {
    match mode {
        bus::payload::mode::NORMAL => "normal",
        bus::payload::mode::FAILSAFE => "failsafe",
        bus::payload::mode::HANDOVER => "handover",
        _ => "unknown",
    }
}
