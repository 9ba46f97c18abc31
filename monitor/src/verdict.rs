//! The monitor's verdict on a flight: clean, or corrupted for named reasons, each with its own
//! exit code (`docs/reliability.md`), so that a launch exits 0 only for a clean flight of its run.

use serde::{Deserialize, Serialize};

/// A way a flight can be corrupted, in the order their exit codes take precedence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Corruption {
    /// Samples of another plant run, or commands answering no state of this run: a second
    /// plant or controller, or a forger, on the domain.
    ForeignSamples,
    /// An END_OF_RUN that this run's plant did not send.
    ForeignEndOfRun,
    /// A state holding NaN or infinity.
    NonFiniteState,
    /// The vehicle left the envelope: tilted past 90°, or more than 20 m from its reference.
    LeftEnvelope,
    /// The plant's failsafe flew although no fault was injected.
    UnexpectedFailsafe,
    /// More deadline misses than `--max-miss-rate` allows.
    MissRate,
}

impl Corruption {
    /// The monitor's (and so the launch's) exit code for it: 3 and up, after 1 (a process
    /// failed) and 2 (bad input).
    pub fn exit_code(self) -> u8 {
        3 + self as u8
    }
}

/// One reason, with what was seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reason {
    pub kind: Corruption,
    pub detail: String,
}

/// Collects the reasons over a flight, each kind once (the first time it is seen).
#[derive(Debug, Clone, Default)]
pub struct Judge {
    /// Faults are injected (the chaos runner): failsafes and restarted processes are expected.
    pub expect_faults: bool,
    pub max_miss_rate: Option<f64>,
    reasons: Vec<Reason>,
}

impl Judge {
    pub fn new(expect_faults: bool, max_miss_rate: Option<f64>) -> Judge {
        Judge {
            expect_faults,
            max_miss_rate,
            reasons: Vec::new(),
        }
    }

    /// Records `kind` unless it was already recorded; `detail` is only built then.
    pub fn flag(&mut self, kind: Corruption, detail: impl FnOnce() -> String) {
        if !self.reasons.iter().any(|r| r.kind == kind) {
            self.reasons.push(Reason {
                kind,
                detail: detail(),
            });
        }
    }

    /// Judges the miss rate at the end of the flight.
    pub fn check_miss_rate(&mut self, rate: f64) {
        if let Some(max) = self.max_miss_rate.filter(|&max| rate > max) {
            self.flag(Corruption::MissRate, || {
                format!(
                    "deadline miss rate {:.3} % > --max-miss-rate {:.3} %",
                    100.0 * rate,
                    100.0 * max
                )
            });
        }
    }

    /// The reasons in order of precedence.
    pub fn reasons(&self) -> Vec<Reason> {
        let mut r = self.reasons.clone();
        r.sort_by_key(|r| r.kind);
        r
    }
}

/// `clean` or `corrupted`, for `summary.json`.
pub fn verdict_name(reasons: &[Reason]) -> &'static str {
    if reasons.is_empty() {
        "clean"
    } else {
        "corrupted"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_is_kept_once_and_the_first_by_precedence_gives_the_exit_code() {
        let mut j = Judge::new(false, Some(0.01));
        j.flag(Corruption::UnexpectedFailsafe, || "at 1.2 s".into());
        j.flag(Corruption::UnexpectedFailsafe, || unreachable!("kept once"));
        j.flag(Corruption::ForeignSamples, || "run 7".into());
        j.check_miss_rate(0.005);
        j.check_miss_rate(0.02);
        let kinds: Vec<_> = j.reasons().iter().map(|r| r.kind).collect();
        assert_eq!(
            kinds,
            [
                Corruption::ForeignSamples,
                Corruption::UnexpectedFailsafe,
                Corruption::MissRate
            ]
        );
        assert_eq!(j.reasons()[0].kind.exit_code(), 3);
        assert_eq!(Corruption::MissRate.exit_code(), 8);
        assert_eq!(verdict_name(&j.reasons()), "corrupted");
        assert_eq!(verdict_name(&[]), "clean");
    }
}
