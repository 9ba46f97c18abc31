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
    /// The record is not the whole flight: the plant or the monitor was stopped before its end,
    /// or the monitor did not see its start.
    Incomplete,
    /// Samples the publishers sent never reached the monitor: the record has holes.
    SamplesLost,
}

impl Corruption {
    /// The monitor's (and so the launch's) exit code for it: 3 and up, after 1 (a process
    /// failed) and 2 (bad input).
    pub fn exit_code(self) -> u8 {
        3 + self as u8
    }

    /// The kind whose exit code `code` is, if any: how a supervisor tells a verdict from a
    /// failure.
    pub fn from_exit_code(code: i32) -> Option<Corruption> {
        Corruption::ALL
            .into_iter()
            .find(|k| i32::from(k.exit_code()) == code)
    }

    pub const ALL: [Corruption; 8] = [
        Corruption::ForeignSamples,
        Corruption::ForeignEndOfRun,
        Corruption::NonFiniteState,
        Corruption::LeftEnvelope,
        Corruption::UnexpectedFailsafe,
        Corruption::MissRate,
        Corruption::Incomplete,
        Corruption::SamplesLost,
    ];
}

/// What the record of a flight is missing, from the two sides of each topic's accounting and
/// from the CSV writer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordCounts {
    pub state_lost: u64,
    pub command_lost: u64,
    /// `published - received - lost`, both topics.
    pub unaccounted: i64,
    /// Rows the recorder dropped, whichever files it writes (`summary.json`'s name).
    pub csv_rows_dropped: u64,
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

    /// Judges the miss rate at the end of the flight: periods without a command in time and
    /// periods the plant could not serve, over all the periods it flew.
    pub fn check_miss_rate(&mut self, rate: f64) {
        if let Some(max) = self.max_miss_rate.filter(|&max| rate > max) {
            self.flag(Corruption::MissRate, || {
                format!(
                    "late periods (deadline misses and missed ticks) {:.3} % > --max-miss-rate {:.3} %",
                    100.0 * rate,
                    100.0 * max
                )
            });
        }
    }

    /// Judges how the watch ended: only the plant's own END_OF_RUN at the end of its run is a
    /// whole flight. `last_state_s`: the simulated time of the last state read, if any was.
    pub fn check_ending(&mut self, ended_by: &str, last_state_s: Option<f64>) {
        let cut_short = |who: &str| match last_state_s {
            Some(t) => format!("{who} at t = {t:.3} s, before the end of the run"),
            None => format!("{who} before any state reached the monitor"),
        };
        let detail = match (ended_by, last_state_s) {
            ("end_of_run", _) => return,
            ("plant_stopped", _) => cut_short("the plant was stopped"),
            ("plant_left", Some(t)) => format!(
                "the plant left the bus after t = {t:.3} s without an END_OF_RUN the monitor \
                 could read (killed, or gone while the monitor could not read)"
            ),
            ("plant_left", None) => "the plant left the bus before any of its states reached \
                 the monitor (it did not fly: see its log; or it was killed at once)"
                .to_string(),
            _ => cut_short("the monitor was stopped"),
        };
        self.flag(Corruption::Incomplete, || detail);
    }

    /// Judges the record: samples lost on the way (gaps in the reader's sequence numbers), samples
    /// the publishers' own counts and the reader's disagree on, and rows the CSV writer dropped
    /// are all holes in it. With faults injected, a monitor frozen past its queue loses samples
    /// by design: the gaps are then not judged, the other two still are.
    pub fn check_record(&mut self, record: &RecordCounts) {
        let lost = if self.expect_faults {
            0
        } else {
            record.state_lost + record.command_lost
        };
        if lost == 0 && record.unaccounted == 0 && record.csv_rows_dropped == 0 {
            return;
        }
        self.flag(Corruption::SamplesLost, || {
            let mut holes = Vec::new();
            if lost > 0 {
                holes.push(format!(
                    "{} states and {} commands never reached the monitor",
                    record.state_lost, record.command_lost
                ));
            }
            if record.unaccounted != 0 {
                holes.push(format!(
                    "{} samples the publishers' counts and the reader's disagree on",
                    record.unaccounted
                ));
            }
            if record.csv_rows_dropped > 0 {
                holes.push(format!(
                    "{} rows of the flight log (flight.mcap, samples.csv) dropped by a writer that fell behind",
                    record.csv_rows_dropped
                ));
            }
            holes.join("; ")
        });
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
        assert_eq!(Corruption::SamplesLost.exit_code(), 10);
        assert_eq!(verdict_name(&j.reasons()), "corrupted");
        assert_eq!(verdict_name(&[]), "clean");
    }

    #[test]
    fn exit_codes_are_distinct_and_map_back() {
        for k in Corruption::ALL {
            assert_eq!(Corruption::from_exit_code(k.exit_code().into()), Some(k));
        }
        for code in [0, 1, 2, 11, 101, 130] {
            assert_eq!(Corruption::from_exit_code(code), None);
        }
    }

    #[test]
    fn only_the_plants_end_of_run_and_no_loss_is_whole() {
        let mut j = Judge::new(false, None);
        j.check_ending("end_of_run", Some(10.0));
        j.check_record(&RecordCounts::default());
        assert!(j.reasons().is_empty());
        j.check_ending("plant_stopped", Some(3.25));
        j.check_record(&RecordCounts {
            command_lost: 2,
            ..RecordCounts::default()
        });
        let r = j.reasons();
        assert_eq!(r[0].kind, Corruption::Incomplete);
        assert!(r[0].detail.contains("plant was stopped at t = 3.250 s"));
        assert_eq!(r[1].kind, Corruption::SamplesLost);
        assert_eq!(
            r[1].detail,
            "0 states and 2 commands never reached the monitor"
        );
        let mut j = Judge::new(false, None);
        j.check_ending("signal", Some(1.0));
        assert!(j.reasons()[0].detail.contains("monitor was stopped"));
        let mut j = Judge::new(false, None);
        j.check_ending("plant_left", Some(2.5));
        assert_eq!(j.reasons()[0].kind, Corruption::Incomplete);
        assert!(
            j.reasons()[0]
                .detail
                .starts_with("the plant left the bus after t = 2.500 s without an END_OF_RUN")
        );
        let mut j = Judge::new(false, None);
        j.check_ending("plant_left", None);
        assert!(
            j.reasons()[0]
                .detail
                .starts_with("the plant left the bus before any of its states reached")
        );
    }

    #[test]
    fn with_faults_gaps_are_expected_but_disagreeing_counts_and_dropped_rows_are_not() {
        let gaps = RecordCounts {
            state_lost: 40,
            command_lost: 3,
            ..RecordCounts::default()
        };
        let mut j = Judge::new(true, None);
        j.check_record(&gaps);
        assert!(j.reasons().is_empty());
        for (record, detail) in [
            (
                RecordCounts {
                    unaccounted: -5,
                    ..gaps
                },
                "-5 samples the publishers' counts and the reader's disagree on",
            ),
            (
                RecordCounts {
                    csv_rows_dropped: 7,
                    ..gaps
                },
                "7 rows of the flight log (flight.mcap, samples.csv) dropped by a writer that fell behind",
            ),
        ] {
            let mut j = Judge::new(true, None);
            j.check_record(&record);
            assert_eq!(j.reasons()[0].kind, Corruption::SamplesLost);
            assert_eq!(j.reasons()[0].detail, detail);
        }
        let mut j = Judge::new(false, None);
        j.check_record(&RecordCounts {
            unaccounted: 1,
            csv_rows_dropped: 2,
            ..gaps
        });
        assert_eq!(
            j.reasons()[0].detail,
            "40 states and 3 commands never reached the monitor; 1 samples the publishers' \
             counts and the reader's disagree on; 2 rows of the flight log (flight.mcap, \
             samples.csv) dropped by a writer that fell behind"
        );
    }
}
