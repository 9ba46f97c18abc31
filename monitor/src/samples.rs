//! `samples.csv`: one [`SampleRecord`] per state and the command that answered it, written by
//! [`crate::Recorder`] and read back by the report, the tests and the chaos runner.

use std::path::Path;

use bus::payload::command_flags;
use serde::{Deserialize, Serialize};

use crate::Pair;

/// One line of `samples.csv`; `docs/pipeline.md` describes each column. The super-twisting
/// columns are empty for controllers without them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SampleRecord {
    pub t_s: f64,
    pub tick: u64,
    pub seq: u64,
    pub mode: u32,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub vx_m_s: f64,
    pub vy_m_s: f64,
    pub vz_m_s: f64,
    pub q0: f64,
    pub q1: f64,
    pub q2: f64,
    pub q3: f64,
    pub p_rad_s: f64,
    pub q_rad_s: f64,
    pub r_rad_s: f64,
    pub rotor1_rad_s: f64,
    pub rotor2_rad_s: f64,
    pub rotor3_rad_s: f64,
    pub rotor4_rad_s: f64,
    pub x_ref_m: f64,
    pub y_ref_m: f64,
    pub z_ref_m: f64,
    pub yaw_ref_rad: f64,
    pub e_x_m: f64,
    pub e_y_m: f64,
    pub e_z_m: f64,
    pub e_q1: f64,
    pub e_q2: f64,
    pub e_q3: f64,
    pub e_yaw_rad: f64,
    pub u1_n: f64,
    pub u2_n_m: f64,
    pub u3_n_m: f64,
    pub u4_n_m: f64,
    pub qd0: f64,
    pub qd1: f64,
    pub qd2: f64,
    pub qd3: f64,
    /// Publish stamp minus the previous state's of the same run (0 for the first).
    pub period_ns: u64,
    pub wake_latency_ns: u64,
    /// The plant's round trip for the previous period.
    pub round_trip_prev_ns: u64,
    /// State publish to command publish.
    pub controller_response_ns: u64,
    pub compute_ns: u64,
    pub deadline_misses: u64,
    pub missed_ticks: u64,
    pub sigma_x: Option<f64>,
    pub sigma_y: Option<f64>,
    pub sigma_z: Option<f64>,
    pub sigma_q1: Option<f64>,
    pub sigma_q2: Option<f64>,
    pub sigma_q3: Option<f64>,
    pub alpha_x: Option<f64>,
    pub alpha_y: Option<f64>,
    pub alpha_z: Option<f64>,
    pub alpha_q1: Option<f64>,
    pub alpha_q2: Option<f64>,
    pub alpha_q3: Option<f64>,
    pub beta_x: Option<f64>,
    pub beta_y: Option<f64>,
    pub beta_z: Option<f64>,
    pub beta_q1: Option<f64>,
    pub beta_q2: Option<f64>,
    pub beta_q3: Option<f64>,
}

impl SampleRecord {
    /// The column names, in order: the serde field names.
    pub fn header() -> csv::StringRecord {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(SampleRecord::default())
            .expect("a record serialises to memory");
        let bytes = w.into_inner().expect("memory does not fail");
        csv::Reader::from_reader(bytes.as_slice())
            .headers()
            .expect("the header was written")
            .clone()
    }

    /// The line of `pair`, whose state came `period_ns` after the previous one.
    pub fn new(pair: &Pair, period_ns: u64) -> SampleRecord {
        let (s, c, e) = (&pair.state, &pair.command, &pair.error);
        let (h, b, cb) = (&s.header, &s.body, &c.body);
        let f = &h.loop_figures;
        let telemetry = c.header.flags & command_flags::HAS_TELEMETRY != 0;
        let t = |block: &[f64; 6], i: usize| telemetry.then_some(block[i]);
        SampleRecord {
            t_s: h.sim_time_s,
            tick: h.tick,
            seq: h.seq,
            mode: h.mode,
            x_m: b.position_m[0],
            y_m: b.position_m[1],
            z_m: b.position_m[2],
            vx_m_s: b.velocity_m_s[0],
            vy_m_s: b.velocity_m_s[1],
            vz_m_s: b.velocity_m_s[2],
            q0: b.attitude[0],
            q1: b.attitude[1],
            q2: b.attitude[2],
            q3: b.attitude[3],
            p_rad_s: b.body_rate_rad_s[0],
            q_rad_s: b.body_rate_rad_s[1],
            r_rad_s: b.body_rate_rad_s[2],
            rotor1_rad_s: b.rotor_speed_rad_s[0],
            rotor2_rad_s: b.rotor_speed_rad_s[1],
            rotor3_rad_s: b.rotor_speed_rad_s[2],
            rotor4_rad_s: b.rotor_speed_rad_s[3],
            x_ref_m: cb.reference_position_m[0],
            y_ref_m: cb.reference_position_m[1],
            z_ref_m: cb.reference_position_m[2],
            yaw_ref_rad: cb.reference_yaw_rad,
            e_x_m: e.position_m.x,
            e_y_m: e.position_m.y,
            e_z_m: e.position_m.z,
            e_q1: e.attitude.x,
            e_q2: e.attitude.y,
            e_q3: e.attitude.z,
            e_yaw_rad: e.yaw_rad,
            u1_n: cb.u[0],
            u2_n_m: cb.u[1],
            u3_n_m: cb.u[2],
            u4_n_m: cb.u[3],
            qd0: cb.attitude_setpoint[0],
            qd1: cb.attitude_setpoint[1],
            qd2: cb.attitude_setpoint[2],
            qd3: cb.attitude_setpoint[3],
            period_ns,
            wake_latency_ns: crate::wake_latency_ns(h),
            round_trip_prev_ns: f.round_trip_ns,
            controller_response_ns: c.header.publish_stamp_ns.saturating_sub(h.publish_stamp_ns),
            compute_ns: c.header.compute_ns,
            deadline_misses: f.deadline_misses,
            missed_ticks: f.missed_ticks,
            sigma_x: t(&cb.sigma, 0),
            sigma_y: t(&cb.sigma, 1),
            sigma_z: t(&cb.sigma, 2),
            sigma_q1: t(&cb.sigma, 3),
            sigma_q2: t(&cb.sigma, 4),
            sigma_q3: t(&cb.sigma, 5),
            alpha_x: t(&cb.alpha, 0),
            alpha_y: t(&cb.alpha, 1),
            alpha_z: t(&cb.alpha, 2),
            alpha_q1: t(&cb.alpha, 3),
            alpha_q2: t(&cb.alpha, 4),
            alpha_q3: t(&cb.alpha, 5),
            beta_x: t(&cb.beta, 0),
            beta_y: t(&cb.beta, 1),
            beta_z: t(&cb.beta, 2),
            beta_q1: t(&cb.beta, 3),
            beta_q2: t(&cb.beta, 4),
            beta_q3: t(&cb.beta, 5),
        }
    }
}

/// Every complete line of a `samples.csv`. A last line cut short (the monitor was killed while
/// writing it) is left out; any other malformed line is an error.
pub fn read_samples(path: &Path) -> Result<Vec<SampleRecord>, csv::Error> {
    let text = std::fs::read(path)?;
    let complete = match text.iter().rposition(|&b| b == b'\n') {
        Some(end) => &text[..=end],
        None => &text[..0],
    };
    csv::Reader::from_reader(complete).deserialize().collect()
}
