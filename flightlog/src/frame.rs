//! One control period, as the flight logs record it.

use runner::trace::TraceRow;

/// ASTSMC super-twisting channels x, y, z, q1, q2, q3.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Telemetry {
    pub sigma: [f64; 6],
    pub alpha: [f64; 6],
    pub beta: [f64; 6],
}

/// What the live loop measured about a period (an offline episode has none).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopFrame {
    /// Publish to publish of consecutive states (0 for a run's first).
    pub period_ns: u64,
    pub wake_latency_ns: u64,
    /// The previous period's state-to-command round trip, as the plant measured it.
    pub round_trip_prev_ns: u64,
    /// State publish to command publish, for this state.
    pub controller_response_ns: u64,
    pub compute_ns: u64,
    pub deadline_misses: u64,
    pub missed_ticks: u64,
}

/// A state, the command that answered it, what the command aimed at and the error from it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Frame {
    pub sim_time_s: f64,
    pub tick: u64,
    /// State sequence number within the run (the tick offline).
    pub seq: u64,
    pub run_id: u64,
    /// `bus::payload::mode` (0 offline).
    pub mode: u32,
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    /// Body to world, `[q0, q1, q2, q3]`, scalar first.
    pub attitude: [f64; 4],
    pub body_rate_rad_s: [f64; 3],
    pub rotor_speed_rad_s: [f64; 4],
    pub command_seq: u64,
    /// `U1..U4`: thrust (N) and body torques (N m).
    pub u: [f64; 4],
    pub reference_position_m: [f64; 3],
    pub reference_yaw_rad: f64,
    pub attitude_setpoint: [f64; 4],
    pub error_position_m: [f64; 3],
    /// Vector part of the attitude error quaternion.
    pub error_attitude: [f64; 3],
    pub error_yaw_rad: f64,
    pub telemetry: Option<Telemetry>,
    pub loop_figures: Option<LoopFrame>,
}

impl Frame {
    /// The frame of an offline episode's row (`runner::fly` at period `dt_s`).
    pub fn offline(r: &TraceRow, dt_s: f64) -> Frame {
        let s = &r.state;
        let tick = (r.t_s / dt_s).round() as u64;
        let q = |q: &nalgebra::Quaternion<f64>| [q.w, q.i, q.j, q.k];
        Frame {
            sim_time_s: r.t_s,
            tick,
            seq: tick,
            run_id: 0,
            mode: 0,
            position_m: s.position_m.into(),
            velocity_m_s: s.velocity_m_s.into(),
            attitude: q(&s.attitude),
            body_rate_rad_s: s.body_rate_rad_s.into(),
            rotor_speed_rad_s: s.rotor_speed_rad_s.into(),
            command_seq: tick,
            u: r.command,
            reference_position_m: r.reference_m.into(),
            reference_yaw_rad: r.reference_yaw_rad,
            attitude_setpoint: q(&r.setpoint),
            error_position_m: r.error.position_m.into(),
            error_attitude: r.error.attitude.into(),
            error_yaw_rad: r.error.yaw_rad,
            telemetry: r.telemetry.map(|t| Telemetry {
                sigma: t.sigma,
                alpha: t.alpha,
                beta: t.beta,
            }),
            loop_figures: None,
        }
    }
}
