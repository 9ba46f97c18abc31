//! What the receive loop makes of the samples it drains: counts, events, the verdict's evidence
//! and, at the end, the summary.

use bus::payload::mode;
use bus::payload::{loop_flags, state_flags};
use bus::{CommandSample, Domain, StateSample, Watcher};

use monitor::events::{Event, EventKind, mode_name};
use monitor::verdict::{Corruption, Judge, RecordCounts, verdict_name};
use monitor::{
    Histograms, LiveSummary, Recorded, Recorder, SCHEMA, SequenceAccount, Summary, Tracker,
    wake_latency_ns,
};
use runner::Divergence;

/// What the receive loop has seen so far.
#[derive(Debug, Clone, Default)]
pub(crate) struct Watch {
    pub(crate) histograms: Histograms,
    states: SequenceAccount,
    commands: SequenceAccount,
    tracker: Tracker,
    pub(crate) last_state: Option<StateSample>,
    /// Deadline misses, missed ticks and ticks flown of closed runs.
    closed_misses: u64,
    closed_missed_ticks: u64,
    closed_ticks: u64,
    pub(crate) lockstep: bool,
    pub(crate) ended: bool,
    last_command_seq: Option<u64>,
    controller_heap_allocations: u64,
    /// Publish stamp of the run's first state seen.
    first_stamp_ns: u64,
    pub(crate) events: Vec<Event>,
    started_ns: u64,
    /// Simulated time the plant went back to NORMAL, while tracking has not recovered yet.
    recovering_since_s: Option<f64>,
    /// Live nodes and deaths of the watched processes at the last look.
    processes: [(u32, u64); WATCHED.len()],
    /// A live plant node was seen at a look (a dead one left by an earlier flight does not
    /// count: it is gone before this watch's plant comes).
    plant_seen_alive: bool,
    judge: Judge,
    /// The plant runs seen lately (a ring): a command for none of them is foreign.
    runs_seen: [u64; 8],
    runs_seen_next: usize,
    /// Run ids of commands that came before any state of their run (a ring).
    unknown_command_runs: [u64; 8],
    unknown_next: usize,
}

/// The processes whose deaths and restarts the monitor records.
pub(crate) const WATCHED: [&str; 2] = ["plant", "controller"];
const PLANT: usize = 0;
/// Position error under which tracking counts as recovered, m.
const RECOVERED_M: f64 = 0.1;

impl Watch {
    /// A watch that starts at `started_ns` (the wall clock of its events) and judges with
    /// `judge`.
    pub(crate) fn new(judge: Judge, started_ns: u64) -> Watch {
        Watch {
            judge,
            started_ns,
            events: Vec::with_capacity(1024),
            ..Watch::default()
        }
    }

    #[inline]
    pub(crate) fn on_state(&mut self, s: &StateSample) {
        let h = &s.header;
        let new_run = self
            .last_state
            .is_none_or(|last| last.header.run_id != h.run_id);
        let current = self.run_id();
        // A plant stopped before its first period publishes only its END_OF_RUN, state 0 of its
        // run: before any other run that is the whole record of one, not a foreign sample.
        let whole_run = self.last_state.is_none() && h.seq == 0;
        if s.is_end_of_run() && new_run && !whole_run {
            // Not this run's plant: ignored, so that it cannot end the watch.
            self.judge.flag(Corruption::ForeignEndOfRun, || {
                format!("an END_OF_RUN of run {} during run {}", h.run_id, current)
            });
            return;
        }
        // A plant numbers its states from 0 and never goes back within its run; a plant stopped
        // while it waited for a command ends with the seq of its last state.
        let back =
            |l: &StateSample| h.seq < l.header.seq || (h.seq == l.header.seq && !s.is_end_of_run());
        if let Some(last) = self.last_state.filter(|l| !new_run && back(l)) {
            self.judge.flag(Corruption::ForeignSamples, || {
                format!(
                    "state {} of run {} after state {}: a second publisher",
                    h.seq, h.run_id, last.header.seq
                )
            });
            return;
        }
        if new_run && self.last_state.is_some() && !self.judge.expect_faults {
            self.judge.flag(Corruption::ForeignSamples, || {
                format!(
                    "states of a second plant run {} after run {}",
                    h.run_id, current
                )
            });
        }
        if self.last_state.is_none() && h.seq > 0 && !self.judge.expect_faults {
            // The record lacks the run's start: this monitor joined the flight under way (started
            // by hand), or its queue overflowed before it first looked.
            self.judge.flag(Corruption::Incomplete, || {
                format!(
                    "the record starts at state {} (t = {:.3} s) of run {}: the monitor did not \
                     see the flight from its start",
                    h.seq, h.sim_time_s, h.run_id
                )
            });
        }
        if !s.is_finite() {
            self.judge.flag(Corruption::NonFiniteState, || {
                format!("state {} holds a non-finite value", h.seq)
            });
        }
        if let Some(last) = self
            .last_state
            .filter(|l| !new_run && h.tick > l.header.tick + 1)
        {
            self.event(
                h.sim_time_s,
                EventKind::PlantStalled {
                    ticks: h.tick - last.header.tick - 1,
                    duration_ms: h
                        .publish_stamp_ns
                        .saturating_sub(last.header.publish_stamp_ns)
                        as f64
                        * 1e-6,
                },
            );
        }
        if new_run && let Some(last) = self.last_state {
            self.closed_misses += last.header.loop_figures.deadline_misses;
            self.closed_missed_ticks += last.header.loop_figures.missed_ticks;
            self.closed_ticks += last.header.tick;
            self.states.new_run();
        }
        let lost = self.states.see(h.seq, h.loop_figures.published);
        if lost > 0 {
            self.event(
                h.sim_time_s,
                EventKind::Gap {
                    topic: "state".into(),
                    lost,
                },
            );
        }
        if new_run {
            self.runs_seen[self.runs_seen_next % self.runs_seen.len()] = h.run_id;
            self.runs_seen_next += 1;
            self.first_stamp_ns = h.publish_stamp_ns;
            self.event(h.sim_time_s, EventKind::PlantRun { run_id: h.run_id });
            self.recovering_since_s = Some(h.sim_time_s);
        }
        if let Some(last) = self
            .last_state
            .filter(|l| !new_run && l.header.mode != h.mode)
        {
            self.event(
                h.sim_time_s,
                EventKind::ModeChange {
                    from: mode_name(last.header.mode).into(),
                    to: mode_name(h.mode).into(),
                    tick: h.mode_since_tick,
                },
            );
            if h.mode == mode::NORMAL {
                self.recovering_since_s = Some(h.sim_time_s);
            }
            if h.mode == mode::FAILSAFE && !self.judge.expect_faults {
                self.judge.flag(Corruption::UnexpectedFailsafe, || {
                    format!("the failsafe flew from t = {:.3} s", h.sim_time_s)
                });
            }
        }
        self.lockstep = h.flags & state_flags::LOCKSTEP != 0;
        let period_ns = (h.dt_s * 1e9).round() as u64;
        if let Some(last) = self.last_state.filter(|_| !new_run) {
            let period = h
                .publish_stamp_ns
                .saturating_sub(last.header.publish_stamp_ns);
            if !self.lockstep && h.seq == last.header.seq + 1 {
                self.histograms.period.record(period);
                self.histograms
                    .period_jitter
                    .record(period.abs_diff(period_ns));
            }
            let f = &h.loop_figures;
            if f.flags & loop_flags::COMMAND_IN_TIME != 0 {
                self.histograms.latency.record(f.round_trip_ns);
            }
        }
        if !self.lockstep {
            self.histograms.wake_latency.record(wake_latency_ns(h));
        }
        if s.is_end_of_run() {
            self.ended = true;
        } else {
            self.tracker.on_state(s);
        }
        self.last_state = Some(*s);
    }

    #[inline]
    pub(crate) fn on_command(&mut self, c: &CommandSample, recorder: &mut Recorder) {
        let h = &c.header;
        let t = self.last_state.map_or(0.0, |s| s.header.sim_time_s);
        if let Some(last) = self
            .last_command_seq
            .filter(|&last| h.seq <= last && h.seq != 0)
        {
            // A restarted controller numbers its commands from 0 again; anything else going
            // back is a second publisher.
            self.judge.flag(Corruption::ForeignSamples, || {
                format!("command {} after command {last}: a second publisher", h.seq)
            });
            return;
        }
        if self.last_command_seq.is_none_or(|last| h.seq <= last) {
            self.commands.new_run();
            self.event(t, EventKind::ControllerRun);
        }
        self.last_command_seq = Some(h.seq);
        self.controller_heap_allocations = h.heap_allocations;
        let lost = self.commands.see(h.seq, h.published);
        if lost > 0 {
            self.event(
                t,
                EventKind::Gap {
                    topic: "command".into(),
                    lost,
                },
            );
        }
        self.histograms.compute.record(h.compute_ns);
        self.histograms
            .response
            .record(h.publish_stamp_ns.saturating_sub(h.state_stamp_ns));
        // A command for a run not seen yet may precede that run's first state (a restarted
        // plant): it is judged at the end, once every state has been seen.
        if h.run_id == 0 || !self.runs_seen.contains(&h.run_id) {
            self.unknown_command_runs[self.unknown_next % self.unknown_command_runs.len()] =
                h.run_id;
            self.unknown_next += 1;
        }
        if let Some(pair) = self.tracker.on_command(c) {
            match self.tracker.divergence() {
                Some(Divergence::NonFinite) => self.judge.flag(Corruption::NonFiniteState, || {
                    format!(
                        "a non-finite state or command at t = {:.3} s",
                        pair.state.header.sim_time_s
                    )
                }),
                Some(d) => self.judge.flag(Corruption::LeftEnvelope, || {
                    format!("{d:?} at t = {:.3} s", pair.state.header.sim_time_s)
                }),
                None => {}
            }
            let error = pair.error.position_m.norm();
            if let Some(since) = self
                .recovering_since_s
                .filter(|_| error < RECOVERED_M && pair.state.header.mode == mode::NORMAL)
            {
                let t = pair.state.header.sim_time_s;
                self.event(
                    t,
                    EventKind::TrackingRecovered {
                        after_s: t - since,
                        error_m: error,
                    },
                );
                self.recovering_since_s = None;
            }
            recorder.push(pair);
        }
    }

    fn run_id(&self) -> u64 {
        self.last_state.map_or(0, |s| s.header.run_id)
    }

    fn event(&mut self, sim_time_s: f64, kind: EventKind) {
        self.events.push(Event {
            wall_s: rt::now_ns().saturating_sub(self.started_ns) as f64 * 1e-9,
            sim_time_s,
            kind,
        });
    }

    /// Records deaths and returns of the watched processes since the last look.
    pub(crate) fn look_at(&mut self, watcher: &Watcher) {
        let t = self.last_state.map_or(0.0, |s| s.header.sim_time_s);
        for (i, name) in WATCHED.iter().enumerate() {
            let now = (watcher.alive(name), watcher.departures(name));
            let (alive, deaths) = self.processes[i];
            // After the end of the run the processes leave on purpose.
            if now.1 > deaths && !self.ended {
                self.event(
                    t,
                    EventKind::ProcessDied {
                        process: name.to_string(),
                    },
                );
            }
            if now.0 > 0 && alive == 0 && (deaths > 0 || now.1 > 0) {
                self.event(
                    t,
                    EventKind::ProcessBack {
                        process: name.to_string(),
                    },
                );
            }
            self.processes[i] = now;
        }
        self.plant_seen_alive |= self.processes[PLANT].0 > 0;
    }

    /// Whether the plant left the bus (no live node at the last look, after one was seen)
    /// before its END_OF_RUN was read: killed, or gone while this monitor could not read.
    /// Without faults injected no plant is started again, and nothing else would end the watch.
    pub(crate) fn plant_left(&self) -> bool {
        let (alive, _) = self.processes[PLANT];
        !self.ended && !self.judge.expect_faults && self.plant_seen_alive && alive == 0
    }

    /// Whether `c` answers a state already seen (or one that will never come: an older tick or
    /// another run), so that it can be handled now.
    pub(crate) fn answers_known_state(&self, c: &CommandSample) -> bool {
        match self.last_state {
            Some(s) => s.header.run_id != c.header.run_id || c.header.state_tick <= s.header.tick,
            None => false,
        }
    }

    /// Periods without a command in time plus periods the plant could not serve, over every
    /// period the plants flew (their own counts, not what reached the monitor).
    fn miss_rate(&self) -> f64 {
        let (misses, missed) = self.misses();
        let ticks = self.closed_ticks + self.last_state.map_or(0, |s| s.header.tick);
        (misses + missed) as f64 / ticks.max(1) as f64
    }

    fn misses(&self) -> (u64, u64) {
        let f = self
            .last_state
            .map(|s| s.header.loop_figures)
            .unwrap_or_default();
        (
            self.closed_misses + f.deadline_misses,
            self.closed_missed_ticks + f.missed_ticks,
        )
    }

    pub(crate) fn summary(
        &self,
        domain: &Domain,
        ended_by: &str,
        recorded: &Recorded,
        csv_rows: u64,
        csv_rows_dropped: u64,
    ) -> Summary {
        let last = self.last_state.unwrap_or_default();
        let (deadline_misses, missed_ticks) = self.misses();
        let (state, command) = (self.states.counts(), self.commands.counts());
        let h = &self.histograms;
        let miss_rate = self.miss_rate();
        let mut judge = self.judge.clone();
        judge.check_miss_rate(miss_rate);
        judge.check_ending(ended_by, self.last_state.map(|s| s.header.sim_time_s));
        judge.check_record(&RecordCounts {
            state_lost: state.lost,
            command_lost: command.lost,
            unaccounted: state.unaccounted() + command.unaccounted(),
            csv_rows_dropped,
        });
        let filled = self.unknown_next.min(self.unknown_command_runs.len());
        if let Some(run) = self.unknown_command_runs[..filled]
            .iter()
            .find(|r| **r == 0 || !self.runs_seen.contains(r))
        {
            judge.flag(Corruption::ForeignSamples, || {
                format!("commands for run {run}, whose plant never published a state")
            });
        }
        let reasons = judge.reasons();
        Summary {
            schema: SCHEMA.into(),
            verdict: verdict_name(&reasons).into(),
            reasons,
            domain: domain.name().into(),
            run_id: last.header.run_id,
            mode: if self.lockstep {
                "lockstep"
            } else {
                "realtime"
            }
            .into(),
            ended_by: ended_by.into(),
            runs: self.states.runs(),
            sim_time_s: last.header.sim_time_s,
            wall_time_s: last
                .header
                .publish_stamp_ns
                .saturating_sub(self.first_stamp_ns) as f64
                * 1e-9,
            ticks: last.header.tick,
            nominal_period_ns: (last.header.dt_s * 1e9).round() as u64,
            latency_ns: h.latency.percentiles(),
            period_jitter_ns: h.period_jitter.percentiles(),
            period_ns: h.period.percentiles(),
            wake_latency_ns: h.wake_latency.percentiles(),
            controller_compute_ns: h.compute.percentiles(),
            controller_response_ns: h.response.percentiles(),
            deadline_misses,
            deadline_miss_rate: miss_rate,
            missed_ticks,
            published: state.published + command.published,
            received: state.received + command.received,
            lost: state.lost + command.lost,
            unaccounted: state.unaccounted() + command.unaccounted(),
            state,
            command,
            unpaired_commands: self.tracker.unpaired,
            itae: self.tracker.figures().itae.into(),
            inputs: self.tracker.figures().control.channels(),
            final_position_error_m: self.tracker.last_error.map_or(0.0, |e| e.position_m.norm()),
            plant_heap_allocations: last.header.loop_figures.heap_allocations,
            controller_heap_allocations: self.controller_heap_allocations,
            events: self.events.clone(),
            csv_rows,
            csv_rows_dropped,
            mcap_messages: recorded
                .mcap
                .iter()
                .flat_map(|m| &m.messages)
                .map(|(t, n)| (t.to_string(), *n))
                .collect(),
            mcap_bytes: recorded.mcap.as_ref().map_or(0, |m| m.bytes),
            live: recorded
                .live
                .map_or_else(LiveSummary::default, |l| LiveSummary {
                    viewers: l.viewers,
                    sent: l.sent,
                    dropped: l.dropped,
                }),
        }
    }

    /// The one-line status, written straight to stderr (no string is built).
    pub(crate) fn print_status(&self) {
        let h = &self.histograms;
        let (misses, missed) = self.misses();
        let us = |ns: u64| ns as f64 / 1000.0;
        let (s, c) = (self.states.counts(), self.commands.counts());
        rt::say!(
            "monitor: t {:6.2} s | rtt p50 {:.1} p99 {:.1} max {:.1} µs | jitter p99 {:.1} µs | misses {} | missed ticks {} | late {:.2} % | lost {}/{} | |e| {:.3} m",
            self.last_state.map_or(0.0, |s| s.header.sim_time_s),
            us(h.latency.value_at_quantile(0.5)),
            us(h.latency.value_at_quantile(0.99)),
            us(h.latency.percentiles().max),
            us(h.period_jitter.value_at_quantile(0.99)),
            misses,
            missed,
            100.0 * self.miss_rate(),
            s.lost,
            c.lost,
            self.tracker.last_error.map_or(0.0, |e| e.position_m.norm()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use monitor::RecordTo;

    fn state(run_id: u64, seq: u64, tick: u64) -> StateSample {
        let mut s = StateSample::default();
        s.header.run_id = run_id;
        s.header.seq = seq;
        s.header.tick = tick;
        s.header.dt_s = 0.002;
        s.header.sim_time_s = tick as f64 * 0.002;
        s.header.loop_figures.published = seq as u32;
        s.body.attitude = [1.0, 0.0, 0.0, 0.0];
        s
    }

    fn kinds(w: &Watch) -> Vec<Corruption> {
        w.judge.reasons().iter().map(|r| r.kind).collect()
    }

    #[test]
    fn a_state_numbered_back_within_its_run_is_a_second_publishers_and_not_counted() {
        let mut w = Watch::default();
        for seq in 0..5 {
            w.on_state(&state(7, seq, seq));
        }
        assert!(kinds(&w).is_empty());
        w.on_state(&state(7, 2, 2));
        assert_eq!(kinds(&w), [Corruption::ForeignSamples]);
        assert!(
            w.judge.reasons()[0]
                .detail
                .contains("state 2 of run 7 after state 4")
        );
        let c = w.states.counts();
        assert_eq!(
            (c.published, c.received, c.lost, w.states.runs()),
            (5, 5, 0, 1)
        );
    }

    #[test]
    fn a_record_without_the_runs_start_is_incomplete_unless_faults_are_injected() {
        let mut w = Watch::default();
        for seq in 0..3 {
            w.on_state(&state(7, seq, seq));
        }
        assert!(kinds(&w).is_empty());
        let mut late = Watch::default();
        for seq in 1..3 {
            late.on_state(&state(7, seq, seq));
        }
        assert_eq!(kinds(&late), [Corruption::Incomplete]);
        assert!(
            late.judge.reasons()[0]
                .detail
                .contains("starts at state 1 (t = 0.002 s) of run 7")
        );
        // A monitor restarted by the chaos runner joins under way by design.
        let mut restarted = Watch::new(Judge::new(true, None), 0);
        restarted.on_state(&state(7, 500, 500));
        assert!(kinds(&restarted).is_empty());
    }

    #[test]
    fn the_plant_has_left_only_once_a_live_one_was_seen_and_no_end_was_read() {
        let mut w = Watch::default();
        // A dead plant node already on the domain when the watch began is not this flight's.
        w.processes[PLANT] = (0, 1);
        assert!(!w.plant_left());
        w.processes[PLANT] = (1, 1);
        w.plant_seen_alive = true;
        assert!(!w.plant_left());
        w.processes[PLANT] = (0, 2);
        assert!(w.plant_left());
        let mut faults = Watch::new(Judge::new(true, None), 0);
        faults.processes[PLANT] = (0, 1);
        faults.plant_seen_alive = true;
        assert!(!faults.plant_left(), "a restarted plant is waited for");
        w.ended = true;
        assert!(!w.plant_left(), "its END_OF_RUN was read");
    }

    #[test]
    fn a_plant_stopped_while_waiting_ends_with_the_seq_of_its_last_state() {
        let mut w = Watch::default();
        for seq in 0..4 {
            w.on_state(&state(7, seq, seq));
        }
        let mut end = state(7, 3, 4);
        end.header.flags |=
            bus::payload::state_flags::END_OF_RUN | bus::payload::state_flags::STOPPED;
        w.on_state(&end);
        assert!(kinds(&w).is_empty(), "{:?}", w.judge.reasons());
        assert!(w.ended);
    }

    #[test]
    fn an_end_of_run_as_a_runs_only_state_ends_it_and_one_of_another_run_is_foreign() {
        let stopped_end = |run_id: u64, seq: u64| {
            let mut end = state(run_id, seq, seq);
            end.header.flags |=
                bus::payload::state_flags::END_OF_RUN | bus::payload::state_flags::STOPPED;
            end
        };
        // A plant stopped before its first period: its END_OF_RUN is state 0 of its run.
        let mut w = Watch::default();
        w.on_state(&stopped_end(7, 0));
        assert!(kinds(&w).is_empty(), "{:?}", w.judge.reasons());
        assert!(w.ended);
        // Another run's END_OF_RUN, state 0 or not, during a run does not end it.
        for seq in [0, 5] {
            let mut w = Watch::default();
            for s in 0..3 {
                w.on_state(&state(7, s, s));
            }
            w.on_state(&stopped_end(8, seq));
            assert_eq!(kinds(&w), [Corruption::ForeignEndOfRun]);
            assert!(!w.ended);
        }
        // Nor does one whose run this monitor never saw start.
        let mut w = Watch::default();
        w.on_state(&stopped_end(8, 5));
        assert_eq!(kinds(&w), [Corruption::ForeignEndOfRun]);
        assert!(!w.ended);
    }

    #[test]
    fn a_command_numbered_back_but_not_from_zero_is_a_second_publishers() {
        let mut w = Watch::default();
        let mut recorder = Recorder::start(RecordTo {
            csv: None,
            mcap: None,
            metadata: Vec::new(),
            live: None,
        })
        .unwrap();
        let command = |seq: u64| {
            let mut c = CommandSample::default();
            c.header.seq = seq;
            c.header.published = seq as u32;
            c
        };
        for seq in 0..4 {
            w.on_command(&command(seq), &mut recorder);
        }
        // A restarted controller counts from 0 again: a new run, not a forgery.
        w.on_command(&command(0), &mut recorder);
        assert!(!kinds(&w).contains(&Corruption::ForeignSamples));
        w.on_command(&command(1), &mut recorder);
        w.on_command(&command(1), &mut recorder);
        let reasons = w.judge.reasons();
        let forged = reasons
            .iter()
            .find(|r| r.kind == Corruption::ForeignSamples)
            .expect("flagged");
        assert!(
            forged.detail.contains("command 1 after command 1"),
            "{forged:?}"
        );
        assert_eq!(w.commands.runs(), 2);
    }

    #[test]
    fn a_period_costs_the_receive_loop_no_allocation_and_every_row_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut recorder = Recorder::start(RecordTo {
            csv: Some(dir.path().join("samples.csv")),
            mcap: Some(dir.path().join("flight.mcap")),
            metadata: Vec::new(),
            live: None,
        })
        .unwrap();
        let mut w = Watch::new(Judge::default(), 0);
        let period = |w: &mut Watch, recorder: &mut Recorder, seq: u64| {
            let s = state(3, seq, seq + 1);
            w.on_state(&s);
            let mut c = CommandSample::default();
            c.header.seq = seq;
            c.header.published = seq as u32;
            c.header.run_id = 3;
            c.header.state_tick = s.header.tick;
            c.body.attitude_setpoint = [1.0, 0.0, 0.0, 0.0];
            w.on_command(&c, recorder);
        };
        // The first periods size the score's and the histograms' storage, once a flight.
        for seq in 0..100 {
            period(&mut w, &mut recorder, seq);
        }
        let before = rt::allocations();
        for seq in 100..2100 {
            period(&mut w, &mut recorder, seq);
        }
        let allocations = rt::allocations() - before;
        assert_eq!(allocations, 0, "in 2000 periods");
        // The counter counts in this test binary: a Box is one.
        let before = rt::allocations();
        drop(std::hint::black_box(Box::new(0u8)));
        assert_eq!(rt::allocations() - before, 1);
        assert!(kinds(&w).is_empty(), "{:?}", w.judge.reasons());
        assert_eq!(recorder.dropped, 0);
        let recorded = recorder.finish().unwrap();
        assert_eq!(recorded.rows, 2100);
        let csv_lines = std::fs::read_to_string(dir.path().join("samples.csv"))
            .unwrap()
            .lines()
            .count();
        assert_eq!(csv_lines, 2101, "the header and one line a period");
    }

    #[test]
    fn the_miss_rate_counts_missed_ticks_over_the_ticks_the_plants_flew() {
        let mut w = Watch::default();
        // A run of 100 ticks with 3 late commands and a 10-tick stall, then a restarted plant
        // that flew 50 with 2 late: 15 of 150 periods.
        let mut s = state(1, 0, 0);
        w.on_state(&s);
        s = state(1, 1, 100);
        s.header.loop_figures.deadline_misses = 3;
        s.header.loop_figures.missed_ticks = 10;
        w.on_state(&s);
        s = state(2, 0, 0);
        w.on_state(&s);
        s = state(2, 1, 50);
        s.header.loop_figures.deadline_misses = 2;
        w.on_state(&s);
        assert!(
            (w.miss_rate() - 15.0 / 150.0).abs() < 1e-12,
            "{}",
            w.miss_rate()
        );
    }
}
