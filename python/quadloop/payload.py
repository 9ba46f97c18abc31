"""The samples on the bus as ctypes structures, field for field the `#[repr(C)]` structs of
`bus/src/payload.rs` (schema v3). Pure ctypes: importing this module needs no iceoryx2, so the
layout check (`python -m quadloop.layout`) runs anywhere.

Times are `CLOCK_MONOTONIC` nanoseconds (`_ns`, `time.monotonic_ns()` in Python) or simulated
seconds (`_s`). Frames: world z up; quaternions `[q0, q1, q2, q3]`, scalar first, body to world.
"""

import ctypes

SCHEMA_VERSION = 3

u8 = ctypes.c_uint8
u32 = ctypes.c_uint32
u64 = ctypes.c_uint64
f64 = ctypes.c_double


class mode:
    """`StateHeader.mode`."""

    NORMAL = 0
    FAILSAFE = 1
    HANDOVER = 2


class state_flags:
    """Bits of `StateHeader.flags`."""

    END_OF_RUN = 1
    LOCKSTEP = 2
    STOPPED = 4
    SERVING = 8


class loop_flags:
    """Bits of `LoopFigures.flags`."""

    COMMAND_IN_TIME = 1


class command_flags:
    """Bits of `CommandHeader.flags`."""

    HAS_TELEMETRY = 1
    RESET = 2


class _Payload(ctypes.Structure):
    """A sample type with the iceoryx2 type name of its Rust twin. iceoryx2's Python bindings
    call `type_name()` when they open a service; without it they would use the class name, and
    the open would fail with `IncompatibleTypes`."""

    _type_name = None

    @classmethod
    def type_name(cls):
        return cls._type_name


class LoopFigures(ctypes.Structure):
    _fields_ = [
        ("round_trip_ns", u64),
        ("wake_latency_ns", u64),
        ("step_ns", u64),
        ("deadline_misses", u64),
        ("missed_ticks", u64),
        ("heap_allocations", u64),
        ("flags", u32),
        ("published", u32),
    ]


class StateHeader(ctypes.Structure):
    _fields_ = [
        ("seq", u64),
        ("run_id", u64),
        ("tick", u64),
        ("sim_time_s", f64),
        ("dt_s", f64),
        ("deadline_ns", u64),
        ("publish_stamp_ns", u64),
        ("mode", u32),
        ("flags", u32),
        ("mode_since_tick", u64),
        ("episode_id", u64),
        ("gains_id", u64),
        ("loop_figures", LoopFigures),
    ]


class StateBody(ctypes.Structure):
    _fields_ = [
        ("position_m", f64 * 3),
        ("velocity_m_s", f64 * 3),
        ("attitude", f64 * 4),
        ("body_rate_rad_s", f64 * 3),
        ("rotor_speed_rad_s", f64 * 4),
    ]


class StateSample(_Payload):
    """The plant's state at one control period (`<domain>/state`)."""

    _type_name = "quadloop.StateSample.v3"
    _fields_ = [("header", StateHeader), ("body", StateBody)]

    def is_end_of_run(self):
        return self.header.flags & state_flags.END_OF_RUN != 0


class CommandHeader(ctypes.Structure):
    _fields_ = [
        ("seq", u64),
        ("state_seq", u64),
        ("state_tick", u64),
        ("state_stamp_ns", u64),
        ("run_id", u64),
        ("publish_stamp_ns", u64),
        ("compute_ns", u64),
        ("heap_allocations", u64),
        ("gains_id", u64),
        ("flags", u32),
        ("published", u32),
    ]


class CommandBody(ctypes.Structure):
    _fields_ = [
        ("u", f64 * 4),
        ("reference_position_m", f64 * 3),
        ("reference_yaw_rad", f64),
        ("attitude_setpoint", f64 * 4),
        ("sigma", f64 * 6),
        ("alpha", f64 * 6),
        ("beta", f64 * 6),
    ]


class CommandSample(_Payload):
    """The controller's answer to one state (`<domain>/command`)."""

    _type_name = "quadloop.CommandSample.v3"
    _fields_ = [("header", CommandHeader), ("body", CommandBody)]


class GainsSample(_Payload):
    """Gains for a running controller (`<domain>/gains`)."""

    _type_name = "quadloop.GainsSample.v3"
    _fields_ = [
        ("id", u64),
        ("controller", u32),
        ("reserved", u32),
        ("values", f64 * 32),
    ]


class EpisodeSample(_Payload):
    """Asks a serving plant to fly its scenario once more (`<domain>/episode`)."""

    _type_name = "quadloop.EpisodeSample.v3"
    _fields_ = [("id", u64), ("gains_id", u64)]


class JobSample(_Payload):
    """A PSO tuning job (`<domain>/job`)."""

    _type_name = "quadloop.JobSample.v3"
    _fields_ = [
        ("job_id", u64),
        ("target", u32),
        ("scenario_len", u32),
        ("effort_weight", f64),
        ("base_gains", f64 * 32),
        ("scenario", u8 * 256),
    ]


class CandidateSample(_Payload):
    """One candidate gain vector of a PSO iteration (`<domain>/candidates`)."""

    _type_name = "quadloop.CandidateSample.v3"
    _fields_ = [
        ("job_id", u64),
        ("batch", u64),
        ("index", u32),
        ("worker", u32),
        ("dims", u32),
        ("reserved", u32),
        ("values", f64 * 16),
    ]


class FitnessSample(_Payload):
    """A worker's fitness of one candidate (`<domain>/fitness`)."""

    _type_name = "quadloop.FitnessSample.v3"
    _fields_ = [
        ("job_id", u64),
        ("batch", u64),
        ("index", u32),
        ("worker", u32),
        ("fitness", f64),
    ]


# Every payload with its topic: the service is `<domain>/<topic>`.
TOPICS = {
    StateSample: "state",
    CommandSample: "command",
    GainsSample: "gains",
    EpisodeSample: "episode",
    JobSample: "job",
    CandidateSample: "candidates",
    FitnessSample: "fitness",
}

# Every structure whose layout must equal the Rust one.
STRUCTURES = [
    LoopFigures,
    StateHeader,
    StateBody,
    StateSample,
    CommandHeader,
    CommandBody,
    CommandSample,
    GainsSample,
    EpisodeSample,
    JobSample,
    CandidateSample,
    FitnessSample,
]
