//! `samples.csv`: one [`FlightRecord`] (the same row schema as offline traces) per state and the
//! command that answered it, written by [`crate::Recorder`] and read back by the report, the tests
//! and the chaos runner.

use std::path::Path;

use bus::payload::command_flags;
use controller::Telemetry;
use nalgebra::{Quaternion, Vector3};
use plant::State;
use runner::{FlightRecord, TraceRow};

use crate::Pair;

/// The line of `pair`, whose state came `period_ns` after the previous one.
pub fn sample_record(pair: &Pair, period_ns: u64) -> FlightRecord {
    let (s, c) = (&pair.state, &pair.command);
    let (h, cb) = (&s.header, &c.body);
    let [w, i, j, k] = cb.attitude_setpoint;
    let row = TraceRow {
        tick: h.tick,
        t_s: h.sim_time_s,
        state: State::from(&s.body),
        reference_m: Vector3::from(cb.reference_position_m),
        reference_yaw_rad: cb.reference_yaw_rad,
        command: cb.u,
        setpoint: Quaternion::new(w, i, j, k),
        error: pair.error,
        telemetry: (c.header.flags & command_flags::HAS_TELEMETRY != 0).then_some(Telemetry {
            sigma: cb.sigma,
            alpha: cb.alpha,
            beta: cb.beta,
        }),
    };
    let f = &h.loop_figures;
    FlightRecord {
        seq: Some(h.seq),
        mode: Some(h.mode),
        period_ns: Some(period_ns),
        wake_latency_ns: Some(crate::wake_latency_ns(h)),
        round_trip_prev_ns: Some(f.round_trip_ns),
        controller_response_ns: Some(c.header.publish_stamp_ns.saturating_sub(h.publish_stamp_ns)),
        compute_ns: Some(c.header.compute_ns),
        deadline_misses: Some(f.deadline_misses),
        missed_ticks: Some(f.missed_ticks),
        ..FlightRecord::from(&row)
    }
}

/// The column names of [`FlightRecord`], in order: its serde field names.
pub fn header() -> csv::StringRecord {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(FlightRecord::default())
        .expect("a record serialises to memory");
    let bytes = w.into_inner().expect("memory does not fail");
    csv::Reader::from_reader(bytes.as_slice())
        .headers()
        .expect("the header was written")
        .clone()
}

/// Every complete line of a `samples.csv`. A last line cut short (the monitor was killed while
/// writing it) is left out; any other malformed line is an error.
pub fn read_samples(path: &Path) -> Result<Vec<FlightRecord>, csv::Error> {
    let text = std::fs::read(path)?;
    let complete = match text.iter().rposition(|&b| b == b'\n') {
        Some(end) => &text[..=end],
        None => &text[..0],
    };
    csv::Reader::from_reader(complete).deserialize().collect()
}
