//! The episode runner: controller and plant in a closed loop for one scenario.

use controller::{
    AnyController, ControlInput, ControlOutput, Controller, Gains, ReferencePoint, Trajectory,
};
use metrics::{ControlStats, Itae, TrackingError};
use nalgebra::{Quaternion, Vector3};
use plant::{Plant, State, Wrench, attitude};
use scenario::Scenario;
use serde::{Deserialize, Serialize};

/// A position error beyond this is a fly-away (RotorPy's ExitStatus uses the same 20 m).
pub const FLY_AWAY_M: f64 = 20.0;
/// The finite fitness of an episode that diverged at its very start; one that diverged later
/// gets less, down to half of it at the horizon, and any completed episode far less.
pub const DIVERGENCE_PENALTY: f64 = 1e6;

/// Why an episode was stopped early.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// A state or a command is NaN or infinite.
    NonFinite,
    /// The vehicle is more than [`FLY_AWAY_M`] from its reference.
    FlyAway,
    /// The body z axis points below the horizon (tilt beyond 90°).
    Flipped,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    Completed,
    Diverged { at_s: f64, reason: Divergence },
}

/// The figures of one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeResult {
    pub outcome: Outcome,
    pub duration_s: f64,
    /// Control periods flown.
    pub steps: u64,
    pub itae: Itae,
    pub control: ControlStats,
    pub final_position_error_m: f64,
    pub max_position_error_m: f64,
}

impl EpisodeResult {
    pub fn failed(&self) -> bool {
        !matches!(self.outcome, Outcome::Completed)
    }

    /// `objective` if the episode completed, otherwise a finite penalty that is larger the earlier
    /// the episode diverged, and always larger than any completed episode's objective.
    pub fn penalised(&self, objective: f64) -> f64 {
        match self.outcome {
            Outcome::Completed if objective.is_finite() => objective,
            Outcome::Completed => DIVERGENCE_PENALTY,
            Outcome::Diverged { at_s, .. } => {
                DIVERGENCE_PENALTY * (1.0 - 0.5 * (at_s / self.duration_s).clamp(0.0, 1.0))
            }
        }
    }
}

/// One control period as the runner saw it, for recorders.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    pub k: u64,
    pub t_s: f64,
    pub state: &'a State,
    pub reference: &'a ReferencePoint,
    pub output: &'a ControlOutput,
    pub error: &'a TrackingError,
}

/// Receives every control period of an episode (e.g. to write a CSV); `()` records nothing.
pub trait Recorder {
    fn record(&mut self, step: &StepRecord);
}

impl Recorder for () {
    #[inline]
    fn record(&mut self, _: &StepRecord) {}
}

/// Accumulates an episode's figures period by period, and says when it must stop. The offline
/// runner and the PSO's pipeline route both feed it, so they score episodes identically.
#[derive(Debug, Clone)]
pub struct Accumulator {
    result: EpisodeResult,
    dt_s: f64,
}

impl Accumulator {
    /// For an episode of `scenario`.
    pub fn new(scenario: &Scenario) -> Accumulator {
        Accumulator::for_horizon(scenario.duration_s, scenario.dt_s)
    }

    /// For an episode of `duration_s` flown at the control period `dt_s`.
    pub fn for_horizon(duration_s: f64, dt_s: f64) -> Accumulator {
        Accumulator {
            result: EpisodeResult {
                outcome: Outcome::Completed,
                duration_s,
                steps: 0,
                itae: Itae::default(),
                control: ControlStats::default(),
                final_position_error_m: 0.0,
                max_position_error_m: 0.0,
            },
            dt_s,
        }
    }

    /// Records period `t_s`: the state the controller saw, the reference position and yaw it
    /// tracked and what it commanded. Returns the tracking error, and the divergence if the
    /// episode stops here.
    #[inline]
    pub fn record(
        &mut self,
        t_s: f64,
        state: &State,
        reference: (&Vector3<f64>, f64),
        wrench: &Wrench,
        setpoint: &Quaternion<f64>,
    ) -> (TrackingError, Option<Divergence>) {
        let (reference_m, reference_yaw_rad) = reference;
        let error = TrackingError::new(
            &state.position_m,
            reference_m,
            &state.attitude,
            setpoint,
            reference_yaw_rad,
        );
        let r = &mut self.result;
        r.itae.add(t_s, self.dt_s, &error);
        r.control.add(&wrench.to_array());
        let distance = error.position_m.norm();
        r.final_position_error_m = distance;
        r.max_position_error_m = r.max_position_error_m.max(distance);
        r.steps += 1;
        let divergence = divergence(state, wrench, distance);
        if let Some(reason) = divergence {
            r.outcome = Outcome::Diverged { at_s: t_s, reason };
        }
        (error, divergence)
    }

    /// The figures so far.
    pub fn result(&self) -> &EpisodeResult {
        &self.result
    }

    pub fn finish(self) -> EpisodeResult {
        self.result
    }
}

/// Flies `scenario` with the controller `gains` are for, designed on the scenario's nominal
/// vehicle, against the plant with the scenario's true vehicle and disturbance.
///
/// Each period `k` at `t = k dt`: the controller sees the state, the metrics are taken on that
/// state against the reference and the controller's attitude setpoint, and the plant integrates
/// one period holding the command. The pipeline's processes do exactly the same, in the same
/// order, which is what makes lockstep flights bitwise equal to this one.
pub fn fly(scenario: &Scenario, gains: &Gains, recorder: &mut impl Recorder) -> EpisodeResult {
    let mut plant = Plant::for_scenario(scenario);
    let mut controller = AnyController::new(gains, &scenario.vehicle);
    let trajectory = Trajectory::new(scenario.reference);
    let dt = scenario.dt_s;
    let mut episode = Accumulator::new(scenario);
    for k in 0..scenario.steps() {
        let t = k as f64 * dt;
        let state = *plant.state();
        let reference = trajectory.sample(t);
        let output = controller.update(&ControlInput {
            t_s: t,
            dt_s: dt,
            state: &state,
            reference: &reference,
        });
        let (error, divergence) = episode.record(
            t,
            &state,
            (&reference.position_m, reference.yaw_rad),
            &output.wrench,
            &output.attitude_setpoint,
        );
        recorder.record(&StepRecord {
            k,
            t_s: t,
            state: &state,
            reference: &reference,
            output: &output,
            error: &error,
        });
        if divergence.is_some() {
            break;
        }
        plant.step(t, dt, &output.wrench);
    }
    episode.finish()
}

fn divergence(state: &State, wrench: &Wrench, distance_m: f64) -> Option<Divergence> {
    if !state.is_finite() || !wrench.is_finite() || !distance_m.is_finite() {
        Some(Divergence::NonFinite)
    } else if distance_m > FLY_AWAY_M {
        Some(Divergence::FlyAway)
    } else if attitude::thrust_axis(&state.attitude).z < 0.0 {
        Some(Divergence::Flipped)
    } else {
        None
    }
}
