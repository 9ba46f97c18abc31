//! Who computes the fitness of a swarm: threads of this process, worker processes on the bus,
//! or the plant and controller processes of the pipeline.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::TunerError;
use crate::fitness::Problem;
use crate::pso::BatchEvaluator;

/// Every particle's episode on this process's threads (rayon), results in particle order.
pub struct InProcess<'a> {
    pub problem: &'a Problem,
}

impl BatchEvaluator for InProcess<'_> {
    type Error = std::convert::Infallible;

    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, Self::Error> {
        Ok(positions
            .par_iter()
            .map(|x| self.problem.fitness(x))
            .collect())
    }
}

/// The tuner's stop flag (SIGINT, SIGTERM), looked at between swarms ([`UntilStopped`]) and in
/// the evaluators' own waits: a swarm waiting on a frozen worker, an episode on a stuck pipeline,
/// processes that do not come up, each end within one of their waits. The default is never set.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Option<Arc<AtomicBool>>);

impl StopFlag {
    pub fn on(flag: Arc<AtomicBool>) -> StopFlag {
        StopFlag(Some(flag))
    }

    pub fn is_set(&self) -> bool {
        self.0.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// `Err(Interrupted)` once the flag is set.
    pub fn check(&self) -> Result<(), TunerError> {
        if self.is_set() {
            Err(TunerError::Interrupted)
        } else {
            Ok(())
        }
    }
}

/// Any evaluator, ended before its next swarm once `stop` is set: the tuner then leaves through
/// its own teardown, its processes stopped and its domain's files removed, instead of dying with
/// them in place. An evaluator that fails once `stop` is set (its processes were stopped with
/// it, or its wait saw the stop) was interrupted, not broken.
pub struct UntilStopped<'a, E> {
    pub evaluator: &'a mut E,
    pub stop: &'a StopFlag,
}

impl<E: BatchEvaluator> BatchEvaluator for UntilStopped<'_, E>
where
    E::Error: Into<TunerError>,
{
    type Error = TunerError;

    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, TunerError> {
        self.stop.check()?;
        self.evaluator.evaluate(positions).map_err(|e| {
            if self.stop.is_set() {
                TunerError::Interrupted
            } else {
                e.into()
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counts its swarms; the stop is set while it evaluates the swarm numbered `stop_in`, and
    /// that swarm fails, as a pipeline whose plant was stopped with the tuner.
    struct Swarms {
        flown: usize,
        stop_in: Option<usize>,
        stop: Arc<AtomicBool>,
    }

    impl BatchEvaluator for Swarms {
        type Error = TunerError;

        fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, TunerError> {
            self.flown += 1;
            if self.stop_in == Some(self.flown) {
                self.stop.store(true, Ordering::Relaxed);
                return Err(TunerError::Process(
                    "the pipeline's plant was stopped".into(),
                ));
            }
            Ok(vec![0.0; positions.len()])
        }
    }

    #[test]
    fn a_stop_ends_the_tuning_at_the_next_swarm() {
        let stop = Arc::new(AtomicBool::new(false));
        let mut swarms = Swarms {
            flown: 0,
            stop_in: None,
            stop: Arc::clone(&stop),
        };
        let flag = StopFlag::on(Arc::clone(&stop));
        let mut e = UntilStopped {
            evaluator: &mut swarms,
            stop: &flag,
        };
        assert!(e.evaluate(&[vec![1.0]]).is_ok());
        stop.store(true, Ordering::Relaxed);
        assert!(matches!(
            e.evaluate(&[vec![1.0]]),
            Err(TunerError::Interrupted)
        ));
        assert_eq!(swarms.flown, 1, "no swarm is flown once stopped");
    }

    #[test]
    fn a_failure_is_the_evaluators_unless_a_stop_came_with_it() {
        let mut broken = Swarms {
            flown: 0,
            stop_in: Some(1),
            stop: Arc::new(AtomicBool::new(false)),
        };
        let e = UntilStopped {
            evaluator: &mut broken,
            stop: &StopFlag::default(),
        }
        .evaluate(&[vec![1.0]]);
        assert!(matches!(e, Err(TunerError::Process(_))), "{e:?}");

        let stop = Arc::new(AtomicBool::new(false));
        let mut interrupted = Swarms {
            flown: 0,
            stop_in: Some(1),
            stop: Arc::clone(&stop),
        };
        let e = UntilStopped {
            evaluator: &mut interrupted,
            stop: &StopFlag::on(stop),
        }
        .evaluate(&[vec![1.0]]);
        assert!(matches!(e, Err(TunerError::Interrupted)), "{e:?}");
    }
}
