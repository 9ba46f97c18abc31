use metrics::{ChannelStats, Itae};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::Percentiles;

/// Identifies the layout of `summary.json`.
pub const SCHEMA: &str = "quadloop.summary.v2";

/// Sample accounting of one topic: `received + lost = published`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TopicCounts {
    /// As the publisher counted them (from the first sample this reader saw).
    pub published: u64,
    /// As this reader received them.
    pub received: u64,
    /// The gaps in the samples' sequence numbers.
    pub lost: u64,
}

impl TopicCounts {
    /// `published - received - lost`: 0 when the two sides agree.
    pub fn unaccounted(&self) -> i64 {
        self.published as i64 - self.received as i64 - self.lost as i64
    }
}

/// ITAE with its two objectives spelled out.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ItaeSummary {
    #[serde(flatten)]
    pub itae: Itae,
    /// Eq. 35.
    pub position_total: f64,
    /// Eq. 36.
    pub attitude_total: f64,
}

impl From<Itae> for ItaeSummary {
    fn from(itae: Itae) -> Self {
        ItaeSummary {
            itae,
            position_total: itae.position_total(),
            attitude_total: itae.attitude_total(),
        }
    }
}

/// `summary.json`: everything the monitor measured over a flight (`docs/pipeline.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub schema: String,
    pub domain: String,
    /// The plant run the figures belong to (the last one seen).
    pub run_id: u64,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// `end_of_run` when the plant finished the scenario, `plant_stopped` when the plant was
    /// stopped before its end, `plant_left` when the plant left the bus before its END_OF_RUN
    /// was read (without faults injected), `signal` when the monitor was stopped.
    pub ended_by: String,
    /// `clean`, or `corrupted` for the `reasons` (`docs/reliability.md`).
    pub verdict: String,
    pub reasons: Vec<crate::verdict::Reason>,
    /// Plant runs seen (more than one when the plant was restarted).
    pub runs: u64,
    /// Simulated time of the last state, s.
    pub sim_time_s: f64,
    /// Wall-clock time from the first state of the run to the last, s.
    pub wall_time_s: f64,
    pub ticks: u64,
    pub nominal_period_ns: u64,
    /// State publish to command in hand, as the plant measures it.
    pub latency_ns: Percentiles,
    /// `|Δ publish stamp - period|` between consecutive states.
    pub period_jitter_ns: Percentiles,
    /// Δ publish stamp between consecutive states.
    pub period_ns: Percentiles,
    /// Plant publish stamp minus its period's deadline (like cyclictest's latency).
    pub wake_latency_ns: Percentiles,
    pub controller_compute_ns: Percentiles,
    /// State publish to command publish.
    pub controller_response_ns: Percentiles,
    pub deadline_misses: u64,
    /// Deadline misses plus missed ticks over every period the plant flew (its own counts).
    pub deadline_miss_rate: f64,
    pub missed_ticks: u64,
    /// Both topics together.
    pub published: u64,
    pub received: u64,
    pub lost: u64,
    /// `published - received - lost` over both topics: 0 when the publishers' own counts agree
    /// with what arrived and the gaps.
    pub unaccounted: i64,
    pub state: TopicCounts,
    pub command: TopicCounts,
    /// Commands whose state the monitor did not see.
    pub unpaired_commands: u64,
    pub itae: ItaeSummary,
    /// `U1..U4`.
    pub inputs: [ChannelStats; 4],
    pub final_position_error_m: f64,
    /// Heap allocations in the plant's and the controller's loops, as they report them. iceoryx2
    /// 0.10 allocates one small block per sample it loans; these are compared with the samples
    /// published (`docs/pipeline.md`).
    pub plant_heap_allocations: u64,
    pub controller_heap_allocations: u64,
    /// Sample gaps, mode changes, process deaths and restarts, tracking recovery, in order.
    pub events: Vec<crate::events::Event>,
    pub csv_rows: u64,
    /// Rows not written because the disk fell behind (should be 0).
    pub csv_rows_dropped: u64,
    /// `flight.mcap`'s messages per channel (empty without it).
    #[serde(default)]
    pub mcap_messages: BTreeMap<String, u64>,
    #[serde(default)]
    pub mcap_bytes: u64,
    /// The live view's viewers, messages queued for them, and messages a slow viewer lost.
    #[serde(default)]
    pub live: LiveSummary,
}

/// What `--foxglove` served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LiveSummary {
    pub viewers: u64,
    pub sent: u64,
    pub dropped: u64,
}
