//! The samples on the bus. All plain `#[repr(C)]` data of fixed size (no pointers), so iceoryx2
//! sends them zero-copy and a C or Python client can read them with the layout in `docs/bus.md`.
//! Times are `CLOCK_MONOTONIC` nanoseconds (`_ns`) or simulated seconds (`_s`).

use iceoryx2::prelude::*;

/// Bumped whenever a payload's layout or meaning changes; it is part of the iceoryx2 type names,
/// so processes of different versions fail to connect with a clear error.
pub const SCHEMA_VERSION: u32 = 3;

/// Plant modes (`StateHeader::mode`).
pub mod mode {
    /// Flying the controller's commands.
    pub const NORMAL: u32 = 0;
    /// The controller is late or gone: the plant's built-in failsafe flies.
    pub const FAILSAFE: u32 = 1;
    /// Fresh commands are back: the plant blends from the failsafe to the controller.
    pub const HANDOVER: u32 = 2;
}

/// Bits of `StateHeader::flags`.
pub mod state_flags {
    /// The last sample of a run: its state is the final one and no command is expected.
    pub const END_OF_RUN: u32 = 1;
    /// The plant runs in lockstep (no wall clock).
    pub const LOCKSTEP: u32 = 2;
    /// With END_OF_RUN: the plant was stopped before the end of its scenario.
    pub const STOPPED: u32 = 4;
    /// The plant serves episodes on request: END_OF_RUN ends the episode, and another may follow.
    pub const SERVING: u32 = 8;
}

/// Bits of `LoopFigures::flags`.
pub mod loop_flags {
    /// The command for the previous period arrived within the budget.
    pub const COMMAND_IN_TIME: u32 = 1;
}

/// Bits of `CommandHeader::flags`.
pub mod command_flags {
    /// `sigma`, `alpha`, `beta` of the body are filled (ASTSMC).
    pub const HAS_TELEMETRY: u32 = 1;
    /// The controller reset its integrators and adaptive gains before this command.
    pub const RESET: u32 = 2;
}

/// What the plant measured about its previous period.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct LoopFigures {
    /// State publish to command in hand, for the previous period (0 if the command was missed).
    pub round_trip_ns: u64,
    /// How late the plant woke for the previous period, against its absolute deadline.
    pub wake_latency_ns: u64,
    /// Time the plant spent integrating the previous period.
    pub step_ns: u64,
    /// Commands that missed their budget since the run started.
    pub deadline_misses: u64,
    /// Periods the plant itself could not serve (it overran) since the run started.
    pub missed_ticks: u64,
    /// Heap allocations the plant made in its loop so far (iceoryx2's loan takes one per
    /// published sample; anything more is a bug).
    pub heap_allocations: u64,
    /// [`loop_flags`].
    pub flags: u32,
    /// States the plant has published in this run, this one not counted, as its own counter
    /// says (modulo 2^32; a run is at most a day, 43.2 M periods): the publisher's side of the
    /// accounting, independent of what a reader received.
    pub published: u32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct StateHeader {
    /// Counts published states from 0 within a run, without gaps: a gap at a reader is a loss.
    pub seq: u64,
    /// Random per plant start; a controller that sees it change starts over.
    pub run_id: u64,
    /// The control period `k` this state belongs to (`sim_time_s = k dt_s`). Jumps when the plant
    /// overran and skipped periods.
    pub tick: u64,
    pub sim_time_s: f64,
    pub dt_s: f64,
    /// The absolute deadline of this period (0 in lockstep): the plant woke for it and published
    /// `publish_stamp_ns - deadline_ns` later.
    pub deadline_ns: u64,
    pub publish_stamp_ns: u64,
    /// [`mode`].
    pub mode: u32,
    /// [`state_flags`].
    pub flags: u32,
    /// Tick at which the current mode was entered.
    pub mode_since_tick: u64,
    /// The episode request ([`EpisodeSample`]) this run answers; 0 for a free run.
    pub episode_id: u64,
    /// The gains ([`GainsSample`]) this run must be flown with; 0 for whatever the controller has.
    pub gains_id: u64,
    pub loop_figures: LoopFigures,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct StateBody {
    /// World frame, z up.
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    /// Body to world, Hamilton, `[q0, q1, q2, q3]` (scalar first).
    pub attitude: [f64; 4],
    pub body_rate_rad_s: [f64; 3],
    pub rotor_speed_rad_s: [f64; 4],
}

/// The plant's state at one control period.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.StateSample.v3")]
pub struct StateSample {
    pub header: StateHeader,
    pub body: StateBody,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandHeader {
    /// Counts published commands from 0 since the controller started.
    pub seq: u64,
    /// Echo of the state this command answers.
    pub state_seq: u64,
    pub state_tick: u64,
    pub state_stamp_ns: u64,
    pub run_id: u64,
    pub publish_stamp_ns: u64,
    /// Time the controller spent computing this command.
    pub compute_ns: u64,
    /// Heap allocations the controller made since its first command (one per published
    /// command is iceoryx2's loan; anything more is a bug).
    pub heap_allocations: u64,
    /// The gains ([`GainsSample`]) this command was computed with; 0 for the controller's own.
    pub gains_id: u64,
    /// [`command_flags`].
    pub flags: u32,
    /// Commands the controller has published since it started, this one not counted, as its
    /// own counter says (modulo 2^32).
    pub published: u32,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandBody {
    /// `U1..U4`: thrust (N) and body torques (N m).
    pub u: [f64; 4],
    /// The reference the controller tracked at the state's time.
    pub reference_position_m: [f64; 3],
    pub reference_yaw_rad: f64,
    /// The attitude the position loop asked for, `[q0, q1, q2, q3]`.
    pub attitude_setpoint: [f64; 4],
    /// ASTSMC channels x, y, z, q1, q2, q3 (see `HAS_TELEMETRY`).
    pub sigma: [f64; 6],
    pub alpha: [f64; 6],
    pub beta: [f64; 6],
}

/// The controller's answer to one state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.CommandSample.v3")]
pub struct CommandSample {
    pub header: CommandHeader,
    pub body: CommandBody,
}

/// Gains for a running controller, which validates them and swaps them in at the next period
/// (or, when a run asks for them by id, at the start of that run).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.GainsSample.v3")]
pub struct GainsSample {
    /// Nonzero; a controller applies each id once.
    pub id: u64,
    /// 0 ASTSMC, 1 PID, 2 BSMC.
    pub controller: u32,
    pub reserved: u32,
    /// `controller::Gains::to_values` layout.
    pub values: [f64; 32],
}

/// Asks a serving plant (`plant --serve`) to fly its scenario once more from the start.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.EpisodeSample.v3")]
pub struct EpisodeSample {
    /// Nonzero; echoed in the states of the run as `episode_id`.
    pub id: u64,
    /// Echoed as `gains_id`: the controller must fly the run with these gains.
    pub gains_id: u64,
}

/// A PSO tuning job, for `tuner worker` processes: what a candidate vector means and how it is
/// scored. Latest value, so workers that join late get it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.JobSample.v3")]
pub struct JobSample {
    pub job_id: u64,
    /// 0 attitude, 1 position.
    pub target: u32,
    /// Bytes of `scenario` in use.
    pub scenario_len: u32,
    pub effort_weight: f64,
    /// ASTSMC gains the candidate vectors are applied to (`controller::Gains::to_values`).
    pub base_gains: [f64; 32],
    /// A built-in scenario name or an absolute path to a scenario file, UTF-8.
    pub scenario: [u8; 256],
}

/// One candidate gain vector of a PSO iteration, for one worker.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.CandidateSample.v3")]
pub struct CandidateSample {
    pub job_id: u64,
    /// PSO iteration the candidate belongs to.
    pub batch: u64,
    /// Particle index.
    pub index: u32,
    /// The worker that must evaluate it.
    pub worker: u32,
    pub dims: u32,
    pub reserved: u32,
    pub values: [f64; 16],
}

/// A worker's answer: the fitness of one candidate.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("quadloop.FitnessSample.v3")]
pub struct FitnessSample {
    pub job_id: u64,
    pub batch: u64,
    pub index: u32,
    pub worker: u32,
    pub fitness: f64,
}

impl StateSample {
    pub fn is_end_of_run(&self) -> bool {
        self.header.flags & state_flags::END_OF_RUN != 0
    }

    /// Every number in the body is finite.
    pub fn is_finite(&self) -> bool {
        let b = &self.body;
        b.position_m
            .iter()
            .chain(&b.velocity_m_s)
            .chain(&b.attitude)
            .chain(&b.body_rate_rad_s)
            .chain(&b.rotor_speed_rad_s)
            .all(|v| v.is_finite())
    }
}

impl CommandSample {
    /// An empty command (zero body, no stamp of its own) answering `state`: its header echoes
    /// the state as a controller's does, so that the plant and the monitor pair the two.
    pub fn answering(state: &StateSample) -> CommandSample {
        let mut c = CommandSample::default();
        c.header.state_seq = state.header.seq;
        c.header.state_tick = state.header.tick;
        c.header.state_stamp_ns = state.header.publish_stamp_ns;
        c.header.run_id = state.header.run_id;
        c
    }

    /// The command itself and what it aimed at are finite (telemetry may not be).
    pub fn is_finite(&self) -> bool {
        let b = &self.body;
        b.u.iter()
            .chain(&b.reference_position_m)
            .chain(&b.attitude_setpoint)
            .chain(std::iter::once(&b.reference_yaw_rad))
            .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_fixed() {
        // docs/bus.md documents these sizes; a change here is a schema change.
        assert_eq!(size_of::<LoopFigures>(), 56);
        assert_eq!(size_of::<StateHeader>(), 144);
        assert_eq!(size_of::<StateBody>(), 136);
        assert_eq!(size_of::<StateSample>(), 280);
        assert_eq!(size_of::<CommandHeader>(), 80);
        assert_eq!(size_of::<CommandBody>(), 240);
        assert_eq!(size_of::<CommandSample>(), 320);
        assert_eq!(align_of::<StateSample>(), 8);
        assert_eq!(std::mem::offset_of!(StateSample, body), 144);
        assert_eq!(std::mem::offset_of!(StateHeader, loop_figures), 88);
        assert_eq!(std::mem::offset_of!(StateHeader, mode), 56);
        assert_eq!(std::mem::offset_of!(StateBody, rotor_speed_rad_s), 104);
        assert_eq!(std::mem::offset_of!(CommandSample, body), 80);
        assert_eq!(std::mem::offset_of!(CommandHeader, flags), 72);
        assert_eq!(std::mem::offset_of!(CommandBody, attitude_setpoint), 64);
        assert_eq!(std::mem::offset_of!(CommandBody, beta), 192);
    }

    #[test]
    fn tuning_layouts_are_fixed() {
        assert_eq!(size_of::<GainsSample>(), 272);
        assert_eq!(size_of::<EpisodeSample>(), 16);
        assert_eq!(size_of::<JobSample>(), 536);
        assert_eq!(size_of::<CandidateSample>(), 160);
        assert_eq!(size_of::<FitnessSample>(), 32);
    }

    #[test]
    fn type_names_carry_the_schema_version() {
        // SAFETY: type_name only reads a constant.
        let name = unsafe { <StateSample as ZeroCopySend>::type_name() };
        assert_eq!(name, format!("quadloop.StateSample.v{SCHEMA_VERSION}"));
        let name = unsafe { <CommandSample as ZeroCopySend>::type_name() };
        assert_eq!(name, format!("quadloop.CommandSample.v{SCHEMA_VERSION}"));
    }
}
