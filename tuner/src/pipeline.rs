//! The PSO's pipeline route: every candidate flown through running `plant` and `controller`
//! processes in lockstep. The tuner sends the candidate's gains on the gains topic and asks the
//! plant (`plant --serve`) for an episode that must be flown with them; it then reads the
//! episode's states and commands off the bus and scores them with the monitor's [`Tracker`],
//! which scores with the offline runner's accumulator, so the fitness is the in-process one, bit
//! for bit.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use bus::payload::{EpisodeSample, GainsSample};
use bus::{Bus, CommandSample, Depth, Domain, Inbox, Outbox, StateSample};
use monitor::Tracker;

use crate::TunerError;
use crate::evaluators::StopFlag;
use crate::fitness::Problem;
use crate::pso::BatchEvaluator;

/// How often the tuner reads the pipeline's samples during an episode.
const DRAIN_EVERY_NS: u64 = 2_000_000;
/// How long a wait on an event goes without looking at the stop.
const STOP_LOOK_NS: u64 = 20_000_000;
/// Longest an episode may take before the pipeline is declared stuck.
const EPISODE_TIMEOUT_NS: u64 = 30_000_000_000;

/// A plant and a controller process serving episodes, and the tuner's ports to them.
pub struct Pipeline<'a> {
    problem: &'a Problem,
    _bus: Bus,
    gains: Outbox<GainsSample>,
    episodes: Outbox<EpisodeSample>,
    states: Inbox<StateSample>,
    commands: Inbox<CommandSample>,
    children: Vec<supervisor::Proc>,
    next_id: u64,
    duration_s: f64,
    /// Looked at in every wait.
    stop: StopFlag,
}

impl<'a> Pipeline<'a> {
    /// Starts `plant --serve` and `controller` (found in `bin_dir`) on `domain` for `problem`,
    /// whose scenario is `scenario_spec`, and waits until they are on the bus; every wait of the
    /// pipeline ends with [`TunerError::Interrupted`] once `stop` is set.
    pub fn start(
        bin_dir: &Path,
        domain: &Domain,
        problem: &'a Problem,
        scenario_spec: &str,
        stop: StopFlag,
    ) -> Result<Pipeline<'a>, TunerError> {
        // The plant process flies the one scenario it was started with.
        let Some(scenario) = problem.scenarios.only() else {
            return Err(TunerError::Config(scenario::ConfigError::Invalid {
                origin: "command line".into(),
                field: "--via".into(),
                reason: format!(
                    "pipeline flies one scenario through the processes, not {}",
                    problem.scenarios
                ),
            }));
        };
        let duration_s = scenario.duration_s;
        let bus = Bus::open(domain, "tuner")?;
        // Subscribed before the processes start, so that no sample of theirs is missed.
        let states = bus.polled_inbox::<StateSample>(Depth::Every)?;
        let commands = bus.polled_inbox::<CommandSample>(Depth::Every)?;
        let gains = bus.outbox::<GainsSample>()?;
        let episodes = bus.outbox::<EpisodeSample>()?;
        let mut pipeline = Pipeline {
            problem,
            _bus: bus,
            gains,
            episodes,
            states,
            commands,
            children: Vec::new(),
            next_id: 0,
            duration_s,
            stop,
        };
        let common = ["--domain", domain.name(), "--scenario", scenario_spec];
        // Plant and controller wait for each other by spinning first (the predictive wait), which
        // only pays when each has a CPU of its own; on one CPU they block on events instead.
        let two_cpus = std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2);
        let placement = |cpu: &'static str| -> [&'static str; 2] {
            if two_cpus {
                ["--cpu", cpu]
            } else {
                ["--wait", "event"]
            }
        };
        for (name, extra, cpu) in [
            ("controller", &["--controller", "astsmc"][..], "1"),
            ("plant", &["--serve"][..], "0"),
        ] {
            let mut command = Command::new(bin_dir.join(name));
            command
                .args(common)
                .args(extra)
                .args(placement(cpu))
                // Lockstep: SCHED_FIFO spinning would starve this tuner of the CPUs it drains on.
                .args(["--rt-priority", "0"])
                .stdin(Stdio::null());
            let child = supervisor::Proc::spawn(name, &mut command)
                .map_err(|e| TunerError::Process(format!("{e} (from {})", bin_dir.display())))?;
            pipeline.children.push(child);
        }
        pipeline.await_ready()?;
        Ok(pipeline)
    }

    fn await_ready(&mut self) -> Result<(), TunerError> {
        let deadline = rt::now_ns() + 20_000_000_000;
        while self.episodes.subscriber_count() < 1
            || self.gains.subscriber_count() < 1
            || self.commands.publisher_count() < 1
        {
            self.check_children()?;
            self.stop.check()?;
            if rt::now_ns() > deadline {
                return Err(TunerError::Process(
                    "plant and controller not on the bus after 20 s".into(),
                ));
            }
            // The counts have no event of their own; look again shortly.
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    fn check_children(&mut self) -> Result<(), TunerError> {
        for child in &mut self.children {
            if let Ok(supervisor::Waited::Exited) = child.wait(0, None)
                && let Some(exit) = child.exit()
            {
                // Plant and controller serve until stopped: one that left was stopped by
                // someone else, between episodes (0) or in the middle of one (3).
                let how = match exit.code() {
                    Some(0) => "was stopped by a signal between episodes (exit code 0)".into(),
                    Some(c) if c == i32::from(rt::EXIT_STOPPED_MID_RUN) => {
                        "was stopped by a signal in the middle of an episode (exit code 3)".into()
                    }
                    _ => exit.describe(),
                };
                return Err(TunerError::Process(format!(
                    "the pipeline's {} {how}",
                    child.name()
                )));
            }
        }
        Ok(())
    }

    /// Flies `x` through the processes and scores it.
    pub fn fitness(&mut self, x: &[f64]) -> Result<f64, TunerError> {
        self.next_id += 1;
        let id = self.next_id;
        self.gains
            .send(&GainsSample::new(id, &self.problem.gains(x)))?;
        self.episodes.send(&EpisodeSample { id, gains_id: id })?;

        let mut tracker = Tracker::for_horizon(self.duration_s);
        // The run, tick and seq of the newest state of this episode: a command is scored once
        // its state has been seen, and dropped when it belongs to another run.
        let mut last: Option<(u64, u64, u64)> = None;
        let mut held: Option<CommandSample> = None;
        let mut last_command: Option<u64> = None;
        let mut ended = false;
        let deadline = rt::now_ns() + EPISODE_TIMEOUT_NS;
        loop {
            // States and commands interleaved by tick (see the monitor's receive loop).
            loop {
                while let Some(c) = held
                    .take()
                    .map_or_else(|| self.commands.take(), |c| Ok(Some(c)))?
                {
                    let Some((run, tick, _)) = last else {
                        held = Some(c);
                        break;
                    };
                    if c.header.run_id != run {
                        continue;
                    }
                    if c.header.state_tick > tick {
                        held = Some(c);
                        break;
                    }
                    if let Some(prev) = last_command.replace(c.header.seq)
                        && c.header.seq != prev + 1
                    {
                        return Err(TunerError::Process(format!(
                            "episode {id}: commands {}..{} lost on the bus; not scored",
                            prev + 1,
                            c.header.seq
                        )));
                    }
                    if c.header.gains_id != id {
                        return Err(TunerError::Process(format!(
                            "the controller flew gains {} in the episode for gains {id}",
                            c.header.gains_id
                        )));
                    }
                    tracker.on_command(&c);
                }
                // The end of the run comes after its last command, which the pass above has
                // scored once the end is seen.
                if ended {
                    return Ok(self.problem.objective.of(&tracker.figures()));
                }
                match self.states.take()? {
                    Some(s) if s.header.episode_id != id => {}
                    Some(s) => {
                        // A gap is a lost state: scoring the rest would score another episode.
                        let expected = last.map_or(0, |(_, _, seq)| seq + 1);
                        if s.header.seq != expected {
                            return Err(TunerError::Process(format!(
                                "episode {id}: states {expected}..{} lost on the bus; not scored",
                                s.header.seq
                            )));
                        }
                        last = Some((s.header.run_id, s.header.tick, s.header.seq));
                        if s.is_end_of_run() {
                            ended = true;
                        } else {
                            tracker.on_state(&s);
                        }
                    }
                    None => break,
                }
            }
            if rt::now_ns() > deadline {
                return Err(TunerError::Process(format!(
                    "episode {id} did not finish within 30 s"
                )));
            }
            self.check_children()?;
            self.stop.check()?;
            // Drain in batches rather than waking with each of the thousands of samples an
            // episode makes in a few tens of ms; the queues hold 2048 of each.
            rt::sleep_until_ns(rt::now_ns() + DRAIN_EVERY_NS);
        }
    }
}

impl BatchEvaluator for Pipeline<'_> {
    type Error = TunerError;

    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, TunerError> {
        positions.iter().map(|x| self.fitness(x)).collect()
    }
}

impl Drop for Pipeline<'_> {
    fn drop(&mut self) {
        // SIGTERM lets each leave the bus cleanly.
        let _ = supervisor::terminate_all(&mut self.children);
    }
}

/// Sends `gains` to the controller running on `domain`, which validates them and swaps them in
/// at its next period, and waits until its commands say it flies them. Returns their id.
///
/// The publisher stays until then: a sample that its subscriber has not taken yet disappears
/// with its publisher.
pub fn publish_gains(
    domain: &Domain,
    gains: &controller::Gains,
    stop: &StopFlag,
) -> Result<u64, TunerError> {
    let bus = Bus::open(domain, "tuner-publish")?;
    let outbox = bus.outbox::<GainsSample>()?;
    let commands = bus.inbox::<CommandSample>(Depth::Latest)?;
    let deadline = rt::now_ns() + 5_000_000_000;
    while outbox.subscriber_count() < 1 {
        stop.check()?;
        if rt::now_ns() > deadline {
            return Err(TunerError::Process(format!(
                "no controller subscribes to gains on domain `{domain}`"
            )));
        }
        // The counts have no event of their own; look again shortly.
        std::thread::sleep(Duration::from_millis(2));
    }
    let id = rt::now_ns();
    outbox.send(&GainsSample::new(id, gains))?;
    let deadline = rt::now_ns() + 2_000_000_000;
    loop {
        if commands
            .take_latest()?
            .is_some_and(|c| c.header.gains_id == id)
        {
            return Ok(id);
        }
        if rt::now_ns() > deadline {
            return Err(TunerError::Process(format!(
                "the controller on `{domain}` did not take gains {id} within 2 s (rejected? see its log)"
            )));
        }
        stop.check()?;
        commands.wait_readable(deadline.min(rt::now_ns() + STOP_LOOK_NS))?;
    }
}
