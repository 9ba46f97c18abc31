//! The channels of a flight log and their messages.
//!
//! Physical values are protobuf `float` (f32: 7 significant digits, 0.2 µm on a 2 m helix): a
//! float of a smooth signal leaves zstd two or three bytes of noise, a double six or seven, and
//! that difference is most of the file (docs/outputs.md). Times and counters stay exact
//! (`double` simulated time, varint nanoseconds and counts).

use foxglove::Encode;
use foxglove::messages::{FrameTransform, Log, Pose, PoseInFrame, Quaternion, Timestamp, Vector3};

use crate::Frame;

/// The plant's state (`/state`).
#[derive(Debug, Clone, Default, Encode)]
pub struct QuadState {
    pub sim_time_s: f64,
    pub tick: u64,
    pub seq: u64,
    pub run_id: u64,
    /// 0 normal, 1 failsafe, 2 handover.
    pub mode: u32,
    pub x_m: f32,
    pub y_m: f32,
    pub z_m: f32,
    pub vx_m_s: f32,
    pub vy_m_s: f32,
    pub vz_m_s: f32,
    pub q0: f32,
    pub q1: f32,
    pub q2: f32,
    pub q3: f32,
    pub p_rad_s: f32,
    pub q_rad_s: f32,
    pub r_rad_s: f32,
    pub rotor1_rad_s: f32,
    pub rotor2_rad_s: f32,
    pub rotor3_rad_s: f32,
    pub rotor4_rad_s: f32,
}

/// The controller's command (`/command`) and, for the ASTSMC, its super-twisting channels.
#[derive(Debug, Clone, Default, Encode)]
pub struct QuadCommand {
    pub seq: u64,
    pub state_tick: u64,
    pub u1_n: f32,
    pub u2_n_m: f32,
    pub u3_n_m: f32,
    pub u4_n_m: f32,
    pub sigma: Vec<f32>,
    pub alpha: Vec<f32>,
    pub beta: Vec<f32>,
}

/// The reference the command tracked (`/reference`) and the size of the error from it.
#[derive(Debug, Clone, Default, Encode)]
pub struct QuadReference {
    pub x_ref_m: f32,
    pub y_ref_m: f32,
    pub z_ref_m: f32,
    pub yaw_ref_rad: f32,
    /// `|p_ref - p|`; the error's components are the difference of two channels, and each
    /// float field costs about 8 MB per hour of flight.
    pub e_position_norm_m: f32,
}

/// The attitude the position loop asked for (`/attitude_setpoint`), scalar first.
#[derive(Debug, Clone, Default, Encode)]
pub struct QuadAttitudeSetpoint {
    pub qd0: f32,
    pub qd1: f32,
    pub qd2: f32,
    pub qd3: f32,
}

/// What the live loop measured (`/loop`; live flights only).
#[derive(Debug, Clone, Default, Encode)]
pub struct QuadLoop {
    pub period_ns: u64,
    pub wake_latency_ns: u64,
    pub round_trip_prev_ns: u64,
    pub controller_response_ns: u64,
    pub compute_ns: u64,
    pub deadline_misses: u64,
    pub missed_ticks: u64,
}

/// `/tf` and `/pose` come every this many ticks (50 Hz at 2 ms): a 3-D panel needs no more,
/// and the full-rate pose is in `/state`.
pub const POSE_EVERY_TICKS: u64 = 10;

/// The channels, in the order of [`Channel`]'s discriminants.
pub const TOPICS: [&str; 8] = [
    "/state",
    "/command",
    "/reference",
    "/attitude_setpoint",
    "/loop",
    "/tf",
    "/pose",
    "/events",
];

/// The vehicle's frame in `/tf` and `/pose`'s frame; the world is `world`, z up.
pub const BODY_FRAME: &str = "quadrotor";
pub const WORLD_FRAME: &str = "world";

/// A channel of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Channel {
    State,
    Command,
    Reference,
    AttitudeSetpoint,
    Loop,
    Tf,
    Pose,
    Events,
}

impl Channel {
    pub const ALL: [Channel; 8] = [
        Channel::State,
        Channel::Command,
        Channel::Reference,
        Channel::AttitudeSetpoint,
        Channel::Loop,
        Channel::Tf,
        Channel::Pose,
        Channel::Events,
    ];

    pub fn topic(self) -> &'static str {
        TOPICS[self as usize]
    }

    /// The channel's schema (name, encoding `protobuf`, a FileDescriptorSet).
    pub fn schema(self) -> foxglove::Schema {
        match self {
            Channel::State => QuadState::get_schema(),
            Channel::Command => QuadCommand::get_schema(),
            Channel::Reference => QuadReference::get_schema(),
            Channel::AttitudeSetpoint => QuadAttitudeSetpoint::get_schema(),
            Channel::Loop => QuadLoop::get_schema(),
            Channel::Tf => FrameTransform::get_schema(),
            Channel::Pose => PoseInFrame::get_schema(),
            Channel::Events => Log::get_schema(),
        }
        .expect("every channel has a schema")
    }
}

fn f(v: f64) -> f32 {
    v as f32
}

fn timestamp(log_time_ns: u64) -> Timestamp {
    Timestamp::new(
        (log_time_ns / 1_000_000_000) as u32,
        (log_time_ns % 1_000_000_000) as u32,
    )
}

/// Encodes the messages of one frame; keeps its buffers between frames.
#[derive(Debug, Default)]
pub struct Encoder {
    command: QuadCommand,
}

impl Encoder {
    /// Calls `out(channel, bytes)` for each message of `frame` (with `/tf` and `/pose` every
    /// [`POSE_EVERY_TICKS`] ticks), in [`Channel`] order.
    pub fn encode(
        &mut self,
        frame: &Frame,
        log_time_ns: u64,
        buf: &mut Vec<u8>,
        mut out: impl FnMut(Channel, &[u8]),
    ) {
        let mut emit = |channel: Channel, msg: &dyn Fn(&mut Vec<u8>)| {
            buf.clear();
            msg(buf);
            out(channel, buf);
        };
        let (p, v, q, w, r) = (
            &frame.position_m,
            &frame.velocity_m_s,
            &frame.attitude,
            &frame.body_rate_rad_s,
            &frame.rotor_speed_rad_s,
        );
        let state = QuadState {
            sim_time_s: frame.sim_time_s,
            tick: frame.tick,
            seq: frame.seq,
            run_id: frame.run_id,
            mode: frame.mode,
            x_m: f(p[0]),
            y_m: f(p[1]),
            z_m: f(p[2]),
            vx_m_s: f(v[0]),
            vy_m_s: f(v[1]),
            vz_m_s: f(v[2]),
            q0: f(q[0]),
            q1: f(q[1]),
            q2: f(q[2]),
            q3: f(q[3]),
            p_rad_s: f(w[0]),
            q_rad_s: f(w[1]),
            r_rad_s: f(w[2]),
            rotor1_rad_s: f(r[0]),
            rotor2_rad_s: f(r[1]),
            rotor3_rad_s: f(r[2]),
            rotor4_rad_s: f(r[3]),
        };
        emit(Channel::State, &|b| state.encode(b).expect("a Vec grows"));

        let c = &mut self.command;
        c.seq = frame.command_seq;
        c.state_tick = frame.tick;
        [c.u1_n, c.u2_n_m, c.u3_n_m, c.u4_n_m] = frame.u.map(f);
        for (dst, src) in [
            (&mut c.sigma, frame.telemetry.map(|t| t.sigma)),
            (&mut c.alpha, frame.telemetry.map(|t| t.alpha)),
            (&mut c.beta, frame.telemetry.map(|t| t.beta)),
        ] {
            dst.clear();
            dst.extend(src.iter().flatten().map(|&v| f(v)));
        }
        let command = &*c;
        emit(Channel::Command, &|b| {
            command.encode(b).expect("a Vec grows")
        });

        let (rf, ep) = (&frame.reference_position_m, &frame.error_position_m);
        let reference = QuadReference {
            x_ref_m: f(rf[0]),
            y_ref_m: f(rf[1]),
            z_ref_m: f(rf[2]),
            yaw_ref_rad: f(frame.reference_yaw_rad),
            e_position_norm_m: f((ep[0] * ep[0] + ep[1] * ep[1] + ep[2] * ep[2]).sqrt()),
        };
        emit(Channel::Reference, &|b| {
            reference.encode(b).expect("a Vec grows")
        });

        let qd = &frame.attitude_setpoint;
        let setpoint = QuadAttitudeSetpoint {
            qd0: f(qd[0]),
            qd1: f(qd[1]),
            qd2: f(qd[2]),
            qd3: f(qd[3]),
        };
        emit(Channel::AttitudeSetpoint, &|b| {
            setpoint.encode(b).expect("a Vec grows")
        });

        if let Some(l) = &frame.loop_figures {
            let figures = QuadLoop {
                period_ns: l.period_ns,
                wake_latency_ns: l.wake_latency_ns,
                round_trip_prev_ns: l.round_trip_prev_ns,
                controller_response_ns: l.controller_response_ns,
                compute_ns: l.compute_ns,
                deadline_misses: l.deadline_misses,
                missed_ticks: l.missed_ticks,
            };
            emit(Channel::Loop, &|b| figures.encode(b).expect("a Vec grows"));
        }

        if frame.tick.is_multiple_of(POSE_EVERY_TICKS) {
            let translation = Some(Vector3 {
                x: p[0],
                y: p[1],
                z: p[2],
            });
            let rotation = Some(Quaternion {
                x: q[1],
                y: q[2],
                z: q[3],
                w: q[0],
            });
            let tf = FrameTransform {
                timestamp: Some(timestamp(log_time_ns)),
                parent_frame_id: WORLD_FRAME.into(),
                child_frame_id: BODY_FRAME.into(),
                translation,
                rotation,
            };
            emit(Channel::Tf, &|b| tf.encode(b).expect("a Vec grows"));
            let pose = PoseInFrame {
                timestamp: Some(timestamp(log_time_ns)),
                frame_id: WORLD_FRAME.into(),
                pose: Some(Pose {
                    position: translation,
                    orientation: rotation,
                }),
            };
            emit(Channel::Pose, &|b| pose.encode(b).expect("a Vec grows"));
        }
    }

    /// Encodes an event (its JSON in `message`, its kind in `name`) as a `foxglove.Log`.
    pub fn event(&self, kind: &str, json: String, log_time_ns: u64, buf: &mut Vec<u8>) {
        buf.clear();
        let level = if kind == "mode_change" || kind == "process_died" || kind == "gap" {
            foxglove::messages::log::Level::Warning
        } else {
            foxglove::messages::log::Level::Info
        };
        Log {
            timestamp: Some(timestamp(log_time_ns)),
            level: level as i32,
            message: json,
            name: kind.to_string(),
            file: String::new(),
            line: 0,
        }
        .encode(buf)
        .expect("a Vec grows");
    }
}
