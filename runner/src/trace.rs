//! A per-step record of an episode, for CSV files and plots.

use std::path::Path;

use controller::Telemetry;
use metrics::TrackingError;
use nalgebra::{Quaternion, Vector3};
use plant::{State, attitude};
use serde::{Deserialize, Serialize};

use crate::{Recorder, StepRecord};

/// What one control period leaves in the trace.
#[derive(Debug, Clone, Copy)]
pub struct TraceRow {
    pub tick: u64,
    pub t_s: f64,
    pub state: State,
    pub reference_m: Vector3<f64>,
    pub reference_yaw_rad: f64,
    pub command: [f64; 4],
    pub setpoint: Quaternion<f64>,
    pub error: TrackingError,
    pub telemetry: Option<Telemetry>,
}

/// Every period of an episode, in memory (10 s at 2 ms is 5000 rows, about 2 MB).
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub rows: Vec<TraceRow>,
}

/// One line of a flight's CSV file, offline (`tuner evaluate`) or live (the monitor's
/// `samples.csv`): one schema for both, described in `docs/outputs.md`. The bus and loop columns
/// are empty offline; the super-twisting columns are empty for controllers without them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FlightRecord {
    pub t_s: f64,
    /// The control period's index.
    pub tick: u64,
    /// The state sample's sequence number on the bus.
    pub seq: Option<u64>,
    /// The plant's mode (`docs/bus.md` gives the numbers).
    pub mode: Option<u32>,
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
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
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
    /// Publish stamp minus the previous state's of the same run.
    pub period_ns: Option<u64>,
    /// How late after its deadline the plant published the state.
    pub wake_latency_ns: Option<u64>,
    /// The plant's round trip for the previous period.
    pub round_trip_prev_ns: Option<u64>,
    /// State publish to command publish.
    pub controller_response_ns: Option<u64>,
    pub compute_ns: Option<u64>,
    pub deadline_misses: Option<u64>,
    pub missed_ticks: Option<u64>,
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

impl From<&TraceRow> for FlightRecord {
    /// The columns a run has offline; the bus and loop columns stay empty.
    fn from(r: &TraceRow) -> FlightRecord {
        let s = &r.state;
        let euler = attitude::euler_rad(&s.attitude);
        let (q, qd, e) = (&s.attitude, &r.setpoint, &r.error);
        let t = r.telemetry;
        let sigma = |i: usize| t.map(|t| t.sigma[i]);
        let alpha = |i: usize| t.map(|t| t.alpha[i]);
        let beta = |i: usize| t.map(|t| t.beta[i]);
        FlightRecord {
            t_s: r.t_s,
            tick: r.tick,
            x_m: s.position_m.x,
            y_m: s.position_m.y,
            z_m: s.position_m.z,
            vx_m_s: s.velocity_m_s.x,
            vy_m_s: s.velocity_m_s.y,
            vz_m_s: s.velocity_m_s.z,
            q0: q.w,
            q1: q.i,
            q2: q.j,
            q3: q.k,
            p_rad_s: s.body_rate_rad_s.x,
            q_rad_s: s.body_rate_rad_s.y,
            r_rad_s: s.body_rate_rad_s.z,
            rotor1_rad_s: s.rotor_speed_rad_s.x,
            rotor2_rad_s: s.rotor_speed_rad_s.y,
            rotor3_rad_s: s.rotor_speed_rad_s.z,
            rotor4_rad_s: s.rotor_speed_rad_s.w,
            roll_rad: euler.x,
            pitch_rad: euler.y,
            yaw_rad: euler.z,
            x_ref_m: r.reference_m.x,
            y_ref_m: r.reference_m.y,
            z_ref_m: r.reference_m.z,
            yaw_ref_rad: r.reference_yaw_rad,
            e_x_m: e.position_m.x,
            e_y_m: e.position_m.y,
            e_z_m: e.position_m.z,
            e_q1: e.attitude.x,
            e_q2: e.attitude.y,
            e_q3: e.attitude.z,
            e_yaw_rad: e.yaw_rad,
            u1_n: r.command[0],
            u2_n_m: r.command[1],
            u3_n_m: r.command[2],
            u4_n_m: r.command[3],
            qd0: qd.w,
            qd1: qd.i,
            qd2: qd.j,
            qd3: qd.k,
            sigma_x: sigma(0),
            sigma_y: sigma(1),
            sigma_z: sigma(2),
            sigma_q1: sigma(3),
            sigma_q2: sigma(4),
            sigma_q3: sigma(5),
            alpha_x: alpha(0),
            alpha_y: alpha(1),
            alpha_z: alpha(2),
            alpha_q1: alpha(3),
            alpha_q2: alpha(4),
            alpha_q3: alpha(5),
            beta_x: beta(0),
            beta_y: beta(1),
            beta_z: beta(2),
            beta_q1: beta(3),
            beta_q2: beta(4),
            beta_q3: beta(5),
            ..FlightRecord::default()
        }
    }
}

impl Trace {
    pub fn with_capacity(steps: u64) -> Trace {
        Trace {
            rows: Vec::with_capacity(steps as usize),
        }
    }

    /// `(t, f(row))` for every row, for plotting.
    pub fn series(&self, f: impl Fn(&TraceRow) -> f64) -> Vec<(f64, f64)> {
        self.rows.iter().map(|r| (r.t_s, f(r))).collect()
    }

    /// Writes one [`FlightRecord`] per period, with a header line.
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        let mut w = csv::Writer::from_path(path)?;
        for r in &self.rows {
            w.serialize(FlightRecord::from(r))?;
        }
        w.flush()
    }

    /// Reads back what [`Trace::write_csv`] wrote.
    pub fn read_csv(path: &Path) -> Result<Vec<FlightRecord>, csv::Error> {
        csv::Reader::from_path(path)?.deserialize().collect()
    }
}

impl Recorder for Trace {
    fn record(&mut self, step: &StepRecord) {
        self.rows.push(TraceRow {
            tick: step.k,
            t_s: step.t_s,
            state: *step.state,
            reference_m: step.reference.position_m,
            reference_yaw_rad: step.reference.yaw_rad,
            command: step.output.wrench.to_array(),
            setpoint: step.output.attitude_setpoint,
            error: *step.error,
            telemetry: step.output.telemetry,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{ControllerKind, Gains};

    #[test]
    fn a_written_trace_reads_back_to_the_same_numbers() {
        let scenario = scenario::Scenario::builtin("nominal")
            .unwrap()
            .with_duration(0.2)
            .unwrap();
        for kind in [ControllerKind::Astsmc, ControllerKind::Pid] {
            let mut trace = Trace::with_capacity(scenario.steps());
            crate::fly(&scenario, &Gains::load(kind, None).unwrap(), &mut trace);
            let dir = std::env::temp_dir().join(format!("runner-trace-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join(format!("{}.csv", kind.name()));
            trace.write_csv(&path).unwrap();
            let back = Trace::read_csv(&path).unwrap();
            std::fs::remove_file(&path).unwrap();
            assert_eq!(back.len(), trace.rows.len());
            for (record, row) in back.iter().zip(&trace.rows) {
                assert_eq!(*record, FlightRecord::from(row));
            }
            assert_eq!(
                back[10].sigma_x.is_some(),
                kind == ControllerKind::Astsmc,
                "super-twisting columns only for the ASTSMC"
            );
        }
    }
}
