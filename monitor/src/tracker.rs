use bus::{CommandSample, StateSample};
use metrics::TrackingError;
use nalgebra::{Quaternion, Vector3};
use plant::{State, Wrench};
use runner::{Accumulator, Divergence, EpisodeResult};

/// States kept while their command is on its way (it normally arrives within the period).
const PENDING: usize = 256;

/// A state and the command that answered it, with the tracking error between them.
#[derive(Debug, Clone, Copy)]
pub struct Pair {
    pub state: StateSample,
    pub command: CommandSample,
    pub error: TrackingError,
}

/// Pairs states with their commands off the bus and scores each pair, in tick order, with the
/// offline runner's [`Accumulator`]: the error is taken on state `k` against the reference and
/// the attitude setpoint the controller used for it. Like the offline runner it stops scoring at
/// the first divergence (a non-finite state or command, a fly-away, a flip); pairing goes on.
#[derive(Debug, Clone)]
pub struct Tracker {
    pending: [Option<StateSample>; PENDING],
    run_id: Option<u64>,
    /// The run's duration, s (for the divergence penalty); unknown to the monitor.
    horizon_s: f64,
    score: Option<Accumulator>,
    divergence: Option<Divergence>,
    pub paired: u64,
    /// Commands whose state was never seen (lost, or from another run).
    pub unpaired: u64,
    pub last_error: Option<TrackingError>,
}

impl Default for Tracker {
    fn default() -> Self {
        Tracker {
            pending: [None; PENDING],
            run_id: None,
            horizon_s: f64::INFINITY,
            score: None,
            divergence: None,
            paired: 0,
            unpaired: 0,
            last_error: None,
        }
    }
}

fn quaternion(q: &[f64; 4]) -> Quaternion<f64> {
    Quaternion::new(q[0], q[1], q[2], q[3])
}

impl Tracker {
    /// For runs of a known duration, so that a divergence is penalised as the offline runner does.
    pub fn for_horizon(duration_s: f64) -> Tracker {
        Tracker {
            horizon_s: duration_s,
            ..Tracker::default()
        }
    }

    /// Keeps `state` until its command comes; a new run id starts the figures afresh.
    #[inline]
    pub fn on_state(&mut self, state: &StateSample) {
        if self.run_id != Some(state.header.run_id) {
            *self = Tracker {
                run_id: Some(state.header.run_id),
                ..Tracker::for_horizon(self.horizon_s)
            };
        }
        self.pending[(state.header.tick % PENDING as u64) as usize] = Some(*state);
    }

    /// Pairs `command` with its state, if that was seen, and scores the pair.
    #[inline]
    pub fn on_command(&mut self, command: &CommandSample) -> Option<Pair> {
        let h = &command.header;
        let slot = &mut self.pending[(h.state_tick % PENDING as u64) as usize];
        let state = match slot.take() {
            Some(s) if s.header.tick == h.state_tick && s.header.run_id == h.run_id => s,
            other => {
                *slot = other;
                self.unpaired += 1;
                return None;
            }
        };
        let b = &command.body;
        let (sh, reference_m) = (&state.header, Vector3::from(b.reference_position_m));
        let setpoint = quaternion(&b.attitude_setpoint);
        let score = self
            .score
            .get_or_insert_with(|| Accumulator::for_horizon(self.horizon_s, sh.dt_s));
        let error = if self.divergence.is_none() {
            let (error, divergence) = score.record(
                sh.sim_time_s,
                &State::from(&state.body),
                (&reference_m, b.reference_yaw_rad),
                &Wrench::from_array(b.u),
                &setpoint,
            );
            self.divergence = divergence;
            error
        } else {
            TrackingError::new(
                &Vector3::from(state.body.position_m),
                &reference_m,
                &quaternion(&state.body.attitude),
                &setpoint,
                b.reference_yaw_rad,
            )
        };
        self.paired += 1;
        self.last_error = Some(error);
        Some(Pair {
            state,
            command: *command,
            error,
        })
    }

    /// The figures so far (ITAE, control statistics, errors), scored up to the first divergence.
    pub fn figures(&self) -> EpisodeResult {
        self.score.as_ref().map_or_else(
            || *Accumulator::for_horizon(self.horizon_s, 0.0).result(),
            |s| *s.result(),
        )
    }

    /// The first divergence of this run, if any.
    pub fn divergence(&self) -> Option<Divergence> {
        self.divergence
    }
}
