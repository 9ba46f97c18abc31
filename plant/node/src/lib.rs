//! The `plant` process: the model of the `plant` crate on a periodic clock, publishing its state
//! and flying the controller's commands over the bus. The model is pure; this crate is the process
//! shell around it: the clock, the ports, the watchdog's inputs (see `docs/pipeline.md`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use bus::cleanup::AliveNodes;
use bus::payload::{EpisodeSample, LoopFigures, StateHeader, loop_flags, state_flags};
use bus::{Bus, BusError, CommandSample, Depth, Domain, StateSample, Waiter, Watcher};
use nalgebra::Vector3;
use scenario::Scenario;

use plant::{Failsafe, FailsafeParams, Plant, Watchdog, Wrench};

/// How the `plant` process runs.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    pub domain: Domain,
    pub scenario: Scenario,
    /// No wall clock: publish, wait for the command, step, as fast as the bus allows.
    pub lockstep: bool,
    /// Fly the scenario once per episode request on the bus instead of once (lockstep only):
    /// the PSO's pipeline route.
    pub serve: bool,
    /// How long after publishing a state the command may arrive (real-time mode).
    pub command_budget_ns: u64,
    /// Real time: without a fresh command for this long the failsafe takes over.
    pub command_timeout_ns: u64,
    /// Consecutive fresh commands from a live controller that end the failsafe.
    pub recovery_commands: u32,
    /// Periods over which the vehicle is blended back to the controller.
    pub handover_periods: u32,
    /// Lockstep only: how long to wait for a command before giving up the run.
    pub lockstep_timeout_ns: u64,
    pub waiter: Waiter,
    /// Real time: the plant wakes up to this long before each deadline and spins to it (the
    /// lead is the 99.9th percentile of its own wake-up lateness plus a margin, up to this); 0
    /// sleeps to the deadline itself. See `fly`.
    pub wake_lead_ns: u64,
    /// Real time: in the lead before each deadline, rehearse the period's round trip on the
    /// warm-up lanes ([`WarmUp`]).
    pub warm_up: bool,
    /// Wait for the monitor (subscribed to both topics) as well as the controller before flying.
    pub await_monitor: bool,
    pub ready_timeout: Duration,
}

/// What a run did, for the closing line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantReport {
    pub ticks: u64,
    pub published: u64,
    pub deadline_misses: u64,
    pub missed_ticks: u64,
    pub stopped_early: bool,
    /// Heap allocations made inside the loop (counted when the binary installs
    /// `rt::CountingAllocator`).
    pub loop_allocations: u64,
    /// Episodes flown on request (serving plant).
    pub episodes: u64,
    /// Times the plant woke a whole period or more late (a frozen or starved process), and the
    /// longest of those delays.
    pub stalls: u64,
    pub longest_stall_ns: u64,
    /// Warm-up pings sent, and answered before the deadline.
    pub warm_up_pings: u64,
    pub warm_up_answers: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(
        "not ready after {waited:?} on domain `{domain}`: {what} (is the {who} running on this domain?)"
    )]
    NotReady {
        domain: String,
        waited: Duration,
        what: String,
        who: &'static str,
    },
    #[error(
        "lockstep: no command for state {seq} within {timeout_ms} ms; is the controller running?"
    )]
    LockstepStalled { seq: u64, timeout_ms: u64 },
    #[error(
        "stopped by signal before flying, while waiting for the {who} on domain `{domain}`: {what}"
    )]
    StoppedWaiting {
        domain: String,
        what: String,
        who: &'static str,
    },
}

/// Flies `config.scenario` until its end or until `stop` is set.
///
/// Each period `k`: sleep to the absolute deadline `t0 + k P` (real time), publish state `k`,
/// wait for the command that echoes it until the budget passes (else hold the last command and
/// count a deadline miss), integrate one period with the command held. If the plant wakes a
/// whole period or more late (this VM stalls a vCPU for up to ~100 ms), the periods it could not
/// serve are integrated with the held command, so simulated time stays locked to wall time, and
/// counted as missed ticks. After the last period a final state flagged END_OF_RUN is published,
/// and the plant stays on the bus until the monitor has left ([`Bus::linger_while`]).
pub fn run(config: &PlantConfig, stop: &AtomicBool) -> Result<PlantReport, PlantError> {
    let bus = Bus::open(&config.domain, "plant")?;
    let states = bus.outbox::<StateSample>()?;
    let commands = bus.inbox::<CommandSample>(Depth::Latest)?;
    // An optional rehearsal: a lane it cannot open (taken by another process, opened with
    // other settings) costs the warm-up, not the flight.
    let mut warm_up = if config.warm_up && !config.lockstep {
        WarmUp::open(&bus)
            .inspect_err(|e| rt::say!("plant: warning: no warm-up ping: {e}"))
            .ok()
    } else {
        None
    };
    // Subscribed before the peers are awaited, so that no request sent once they are is missed.
    let episodes = if config.serve {
        Some(bus.inbox::<EpisodeSample>(Depth::Latest)?)
    } else {
        None
    };
    await_peers(config, &states, &commands, stop)?;
    let Some(episodes) = episodes else {
        let report = fly(
            config,
            &states,
            &commands,
            warm_up.as_mut(),
            EpisodeSample::default(),
            stop,
        )?;
        // Off the topic it no longer reads: who is still subscribed says who still flies.
        drop(commands);
        if report.stopped_early {
            // Stopped by a signal, it still stays a moment: its states, the END_OF_RUN that says
            // it was stopped included, exist only while it does, and a monitor that had not
            // looked yet (it drains every 10 ms, and may be descheduled) would find nothing and
            // wait for a flight that is over. Not for long: the launcher that stops everything
            // kills what has not left after its grace.
            // Best effort: a failing node list must not turn the stopped run's exit (3) into
            // an error.
            let never = AtomicBool::new(false);
            if let Err(e) = bus.linger_while("monitor", STOPPED_LINGER_NS, &never) {
                rt::say!("plant: warning: not waiting for the monitor: {e}");
            }
        } else if !bus.linger_while("monitor", bus::LINGER_NS, stop)?
            && !stop.load(Ordering::Relaxed)
        {
            rt::say!(
                "plant: the monitor did not leave the bus after END_OF_RUN; leaving without it"
            );
        }
        return Ok(report);
    };
    let mut total = PlantReport::default();
    let mut last_id = 0;
    while !stop.load(Ordering::Relaxed) {
        episodes.wait_readable(rt::now_ns() + IDLE_CHECK_NS)?;
        let Some(episode) = episodes
            .take_latest()?
            .filter(|e| e.id != 0 && e.id != last_id)
        else {
            continue;
        };
        last_id = episode.id;
        let r = fly(config, &states, &commands, None, episode, stop)?;
        total.ticks += r.ticks;
        total.published += r.published;
        total.deadline_misses += r.deadline_misses;
        total.missed_ticks += r.missed_ticks;
        total.loop_allocations += r.loop_allocations;
        total.stalls += r.stalls;
        total.longest_stall_ns = total.longest_stall_ns.max(r.longest_stall_ns);
        // An episode cut short by a signal is not flown: the session ends there, and says so.
        if r.stopped_early {
            total.stopped_early = true;
            break;
        }
        total.episodes += 1;
    }
    Ok(total)
}

/// How long a plant stopped by a signal stays on the bus for the monitor: long beside the
/// monitor's 10 ms drain, short beside the 2 s grace of a launcher that stops every process
/// (`supervisor::GRACE_NS`) while a frozen monitor holds the plant.
const STOPPED_LINGER_NS: u64 = 250_000_000;

/// How often the controller's liveness is read from iceoryx2's node list.
const WATCH_EVERY: Duration = Duration::from_millis(20);

/// Added to the precise sleep's lead: the spin's first turns and the clock read.
const WAKE_MARGIN_NS: u64 = 5_000;

/// How often a plant waiting for a lockstep command looks at its stop flag.
const STOP_CHECK_NS: u64 = 100_000_000;

/// How often a serving plant looks at its stop flag while no episode is asked for.
const IDLE_CHECK_NS: u64 = 100_000_000;

/// The least time before a deadline in which a warm-up ping is still sent: what the rehearsal
/// takes at p99 here (a round trip and the controller's compute).
const WARM_UP_MIN_NS: u64 = 25_000;

/// How long before the deadline the plant stops waiting for the warm-up answer: the state is
/// never published late for a rehearsal.
const WARM_UP_MARGIN_NS: u64 = 2_000;

/// The period's round trip rehearsed just before it, on lanes of their own.
///
/// Between two periods the loop's path (iceoryx2's queues and code, the controller's law) goes
/// cold: on this kind of VM a round trip paced at 2 ms takes 2-3x one flown back to back, and
/// only a whole round trip just before restores it (docs/performance.md, "Why the misses").
/// In the lead its precise sleep leaves before each deadline, where it would only spin, the
/// plant sends the coming state as a ping on the warm-up lane of the state topic, and the
/// controller answers it, computed on a copy of its law, on the command topic's lane. Nobody
/// else reads the lanes: the monitor, the recorder and the watchdogs see nothing of it, and an
/// answer is never flown.
pub struct WarmUp {
    pings: bus::Outbox<StateSample>,
    answers: bus::Inbox<CommandSample>,
    /// Periods since the last answered ping, once [`WARM_UP_PATIENCE`] pings in a row went
    /// unanswered: a controller that blocks through the lead (`--wait event`, or `spin` past
    /// its cap under SCHED_FIFO) never answers, and a ping costs a loan.
    unanswered: u32,
}

/// What one period's [`WarmUp::rehearse`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rehearsal {
    /// No ping: too little time before the deadline, no controller on the lane, or resting
    /// after unanswered pings.
    Skipped,
    /// A ping went out and no answer came before the deadline's margin.
    Unanswered,
    Answered,
}

/// Unanswered pings in a row after which the plant pings only every [`WARM_UP_RETRY_EVERY`]
/// periods, to notice a controller that answers again.
const WARM_UP_PATIENCE: u32 = 16;
const WARM_UP_RETRY_EVERY: u32 = 256;

impl WarmUp {
    pub fn open(bus: &Bus) -> Result<WarmUp, BusError> {
        Ok(WarmUp {
            pings: bus.warm_up_outbox()?,
            answers: bus.warm_up_inbox()?,
            unanswered: 0,
        })
    }

    /// Releases what a controller that died left on the lanes. The lanes' ports update their
    /// connections only when they send or take, and a plant resting after unanswered pings, or
    /// whose lead is too short for a ping (most periods under load), rarely does: each killed
    /// controller left two connection files behind for seconds (the fault tests' "shared memory
    /// does not grow" check, beside `stress-ng`). After the period's work, off the latency path.
    fn tidy(&self) -> Result<(), BusError> {
        self.pings.update_connections()?;
        self.answers.update_connections()
    }

    /// Sends the ping `ping()` builds if a controller listens on the lane and there is time
    /// before `deadline_ns`, and spins for its answer until just before the deadline.
    fn rehearse(
        &mut self,
        deadline_ns: u64,
        ping: impl FnOnce() -> StateSample,
    ) -> Result<Rehearsal, BusError> {
        let resting = self.unanswered >= WARM_UP_PATIENCE
            && !(self.unanswered - WARM_UP_PATIENCE).is_multiple_of(WARM_UP_RETRY_EVERY);
        if resting {
            self.unanswered = self.unanswered.saturating_add(1);
            return Ok(Rehearsal::Skipped);
        }
        if rt::now_ns() + WARM_UP_MIN_NS > deadline_ns || self.pings.subscriber_count() == 0 {
            return Ok(Rehearsal::Skipped);
        }
        let ping = ping();
        self.pings.send(&ping)?;
        let give_up = deadline_ns - WARM_UP_MARGIN_NS;
        loop {
            if let Some(c) = self.answers.take_latest()?
                && c.header.state_seq == ping.header.seq
                && c.header.run_id == ping.header.run_id
            {
                self.unanswered = 0;
                return Ok(Rehearsal::Answered);
            }
            if rt::now_ns() >= give_up {
                self.unanswered = self.unanswered.saturating_add(1);
                return Ok(Rehearsal::Unanswered);
            }
            rt::spin_pause();
        }
    }
}

/// A warm-up lane failed: said once, and the plant flies the rest of this episode without
/// pinging (the lanes stay open; a serving plant tries them again in its next episode).
fn stop_pinging(warm_up: &mut Option<&mut WarmUp>, e: &BusError) {
    rt::say!("plant: warning: warm-up lane failed, flying on without: {e}");
    *warm_up = None;
}

/// One run of the scenario from its initial state (see [`run`]).
fn fly(
    config: &PlantConfig,
    states: &bus::Outbox<StateSample>,
    commands: &bus::Inbox<CommandSample>,
    mut warm_up: Option<&mut WarmUp>,
    episode: EpisodeSample,
    stop: &AtomicBool,
) -> Result<PlantReport, PlantError> {
    let scenario = &config.scenario;
    let dt = scenario.dt_s;
    let period_ns = (dt * 1e9).round() as u64;
    let steps = scenario.steps();
    let mut plant = Plant::for_scenario(scenario);
    // Until the first command arrives the plant holds what keeps the nominal vehicle up.
    let mut held = Wrench::new(
        scenario.vehicle.mass_kg * scenario.vehicle.gravity_m_s2,
        Vector3::zeros(),
    );
    let run_id = rt::now_ns() ^ (u64::from(std::process::id()) << 40);
    let flags = if config.lockstep {
        state_flags::LOCKSTEP
    } else {
        0
    } | if config.serve {
        state_flags::SERVING
    } else {
        0
    };
    let mut figures = LoopFigures::default();
    let mut report = PlantReport::default();
    let (mut seq, mut tick) = (0_u64, 0_u64);
    let t0 = rt::now_ns() + period_ns;
    let mut waiter = config.waiter.clone();
    // The period's jitter was the kernel's: on this VM a timed wake-up is late by tens of µs at
    // the median and by hundreds at p99 under SCHED_OTHER, and the state was stamped whenever
    // the plant woke. Waking early by what its wake-ups have been late and spinning to the
    // deadline puts the stamp on the deadline in all but the latest wake-ups, for about the
    // lead's worth of CPU per period (docs/performance.md, "Where the jitter came from").
    let mut sleeper = rt::PreciseSleeper::new(WAKE_MARGIN_NS, config.wake_lead_ns);
    let failsafe = Failsafe::new(
        &scenario.plant_vehicle(),
        FailsafeParams::gentle(scenario.initial.position_m[2]),
    );
    let mut watchdog = Watchdog::new(
        failsafe,
        config.command_timeout_ns,
        config.recovery_commands,
        config.handover_periods,
        t0,
        held,
    );
    // The controller's process is watched from another thread: a killed controller's node is
    // dead at once, long before the timeout.
    let watcher =
        (!config.lockstep).then(|| Watcher::start(&config.domain, &["controller"], WATCH_EVERY));
    // A state sample of this run: period `tick`, due at `deadline_ns` (0 in lockstep).
    let sample = move |seq: u64,
                       tick: u64,
                       deadline_ns: u64,
                       publish_stamp_ns: u64,
                       flags: u32,
                       loop_figures: LoopFigures,
                       watchdog: &Watchdog,
                       plant: &Plant| StateSample {
        header: StateHeader {
            seq,
            run_id,
            tick,
            sim_time_s: tick as f64 * dt,
            dt_s: dt,
            deadline_ns,
            publish_stamp_ns,
            mode: bus::mode_to_wire(watchdog.mode()),
            flags,
            mode_since_tick: watchdog.mode_since_tick(),
            episode_id: episode.id,
            gains_id: episode.gains_id,
            loop_figures,
        },
        body: plant.state().into(),
    };
    let allocations_before = rt::allocations();

    while tick < steps {
        if stop.load(Ordering::Relaxed) {
            report.stopped_early = true;
            break;
        }
        let mut deadline = 0;
        if !config.lockstep {
            deadline = t0 + tick * period_ns;
            // A sleep cut short by a signal publishes at once, as before; the loop then stops.
            let wake = match sleeper.wake_before_ns(deadline) {
                Some(woke) if woke < deadline => {
                    if let Some(w) = warm_up.as_deref_mut() {
                        let ping =
                            || sample(seq, tick, deadline, woke, flags, figures, &watchdog, &plant);
                        match w.rehearse(deadline, ping) {
                            Ok(done) => {
                                report.warm_up_pings += u64::from(done != Rehearsal::Skipped);
                                report.warm_up_answers += u64::from(done == Rehearsal::Answered);
                            }
                            Err(e) => stop_pinging(&mut warm_up, &e),
                        }
                    }
                    rt::spin_until_ns(deadline)
                }
                Some(woke) => woke,
                None => rt::now_ns(),
            };
            if wake >= deadline + period_ns {
                let behind = ((wake - deadline) / period_ns).min(steps - tick);
                // A plant that stalled got no command for these periods: to the vehicle that is
                // a loss of commands, so each goes through the watchdog on the clock of its own
                // deadline, and once the command timeout has passed the failsafe flies them.
                let dead = watcher.as_ref().is_some_and(controller_dead);
                for _ in 0..behind {
                    let t = tick as f64 * dt;
                    let due = t0 + tick * period_ns;
                    held = watchdog.wrench(due, tick, t, plant.state(), None, dead);
                    plant.step(t, dt, &held);
                    tick += 1;
                }
                figures.missed_ticks += behind;
                report.stalls += 1;
                report.longest_stall_ns = report.longest_stall_ns.max(wake - deadline);
                if tick >= steps {
                    break;
                }
                deadline = t0 + tick * period_ns;
            }
            figures.wake_latency_ns = wake.saturating_sub(deadline);
        }

        figures.heap_allocations = rt::allocations() - allocations_before;
        // The run is at most a day: the count fits its 32 bits.
        figures.published = report.published as u32;
        let stamp = rt::now_ns();
        let state = sample(
            seq, tick, deadline, stamp, flags, figures, &watchdog, &plant,
        );
        states.send(&state)?;
        report.published += 1;

        let budget_end = stamp
            + if config.lockstep {
                config.lockstep_timeout_ns
            } else {
                config.command_budget_ns
            };
        waiter.expect(Some(stamp));
        let answers = |c: &CommandSample| c.header.state_seq == seq && c.header.run_id == run_id;
        // Lockstep waits long for its command: in slices, so that a stop is seen within one.
        let mut command = None;
        loop {
            let slice_end = budget_end.min(rt::now_ns() + STOP_CHECK_NS);
            command = command.or(waiter.wait(commands, slice_end, answers)?);
            if command.is_some() || rt::now_ns() >= budget_end {
                break;
            }
            if stop.load(Ordering::Relaxed) {
                report.stopped_early = true;
                break;
            }
        }
        if report.stopped_early {
            // The END_OF_RUN follows this state as after any period, with the next numbers.
            seq += 1;
            tick += 1;
            break;
        }
        let in_hand = rt::now_ns();
        figures.flags = 0;
        let fresh = command
            .filter(CommandSample::is_finite)
            .map(|c| Wrench::from_array(c.body.u));
        match fresh {
            Some(w) => {
                held = w;
                figures.round_trip_ns = in_hand - stamp;
                figures.flags |= loop_flags::COMMAND_IN_TIME;
            }
            None if config.lockstep => {
                return Err(PlantError::LockstepStalled {
                    seq,
                    timeout_ms: config.lockstep_timeout_ns / 1_000_000,
                });
            }
            None => {
                figures.round_trip_ns = 0;
                figures.deadline_misses += 1;
            }
        }
        if let Some(w) = &watcher {
            // On the clock of the periods' deadlines, like the periods of a stall: a command that
            // comes after the plant was frozen answers its own period, not the present.
            let dead = controller_dead(w);
            held = watchdog.wrench(deadline, tick, tick as f64 * dt, plant.state(), fresh, dead);
        }

        let step_start = rt::now_ns();
        plant.step(tick as f64 * dt, dt, &held);
        figures.step_ns = rt::now_ns() - step_start;
        waiter.tidy(commands)?;
        if let Some(w) = warm_up.as_deref()
            && let Err(e) = w.tidy()
        {
            stop_pinging(&mut warm_up, &e);
        }
        seq += 1;
        tick += 1;
    }

    report.loop_allocations = rt::allocations() - allocations_before;
    figures.heap_allocations = report.loop_allocations;
    figures.published = report.published as u32;
    let end_flags = flags
        | state_flags::END_OF_RUN
        | if report.stopped_early {
            state_flags::STOPPED
        } else {
            0
        };
    let end = sample(
        seq,
        tick,
        0,
        rt::now_ns(),
        end_flags,
        figures,
        &watchdog,
        &plant,
    );
    states.send(&end)?;
    report.published += 1;
    report.ticks = tick;
    report.deadline_misses = figures.deadline_misses;
    report.missed_ticks = figures.missed_ticks;
    Ok(report)
}

/// Whether the controller's process is known dead: its node is gone from iceoryx2's list.
fn controller_dead(w: &Watcher) -> bool {
    w.alive("controller") == 0 && w.departures("controller") > 0
}

/// Waits until the controller (the command publisher, a state subscriber) and, if asked, the
/// monitor (a subscriber of both topics) are on the bus: readiness is what iceoryx2 reports, not
/// a guess at start-up times. Each port counts only if it belongs to a live node of that name
/// (iceoryx2 lists each port's node), so that another reader (an observer, a bridge's proxy of
/// another topic) cannot stand in for the monitor or the controller.
fn await_peers(
    config: &PlantConfig,
    states: &bus::Outbox<StateSample>,
    commands: &bus::Inbox<CommandSample>,
    stop: &AtomicBool,
) -> Result<(), PlantError> {
    let start = std::time::Instant::now();
    let readers = 1 + usize::from(config.await_monitor);
    loop {
        // The port counts are cheap; the node list (whose ports they are) is read only once
        // they are high enough, since the plant may already run at a real-time priority.
        let (publishers, state_readers, command_readers) = (
            commands.publisher_count(),
            states.subscriber_count(),
            commands.subscriber_count(),
        );
        let missing = if publishers < 1 || state_readers < readers || command_readers < readers {
            Some((
                // The plant's own command inbox is one of the command subscribers: not counted.
                format!(
                    "{publishers} command publisher(s) (1 needed), {state_readers} state \
                     subscriber(s) ({readers} needed) and {} other command subscriber(s) ({} \
                     needed)",
                    command_readers.saturating_sub(1),
                    readers - 1
                ),
                if config.await_monitor {
                    "controller or monitor"
                } else {
                    "controller"
                },
            ))
        } else {
            named_peers_missing(config, states, commands)?
        };
        let Some((what, who)) = missing else {
            return Ok(());
        };
        if stop.load(Ordering::Relaxed) {
            return Err(PlantError::StoppedWaiting {
                domain: config.domain.name().to_string(),
                what,
                who,
            });
        }
        if start.elapsed() > config.ready_timeout {
            return Err(PlantError::NotReady {
                domain: config.domain.name().to_string(),
                waited: start.elapsed(),
                what,
                who,
            });
        }
        // The counts have no event of their own; look again shortly.
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// What [`await_peers`] still waits for once the counts are there: the controller's ports and
/// every monitor's, by node name.
fn named_peers_missing(
    config: &PlantConfig,
    states: &bus::Outbox<StateSample>,
    commands: &bus::Inbox<CommandSample>,
) -> Result<Option<(String, &'static str)>, PlantError> {
    let nodes = AliveNodes::list(&config.domain)?;
    let controller = nodes.named("controller");
    if commands.published_by(&controller) < 1 {
        return Ok(Some(("no command publisher".into(), "controller")));
    }
    if states.subscribed_by(&controller) < 1 {
        return Ok(Some(("no state subscriber".into(), "controller")));
    }
    if !config.await_monitor {
        return Ok(None);
    }
    // Every monitor on the domain: the one that started first is not known to be the launch's,
    // and one that has not subscribed yet would miss the run's start.
    let monitors = nodes.named("monitor");
    let (s, c) = (
        states.subscribed_by(&monitors),
        commands.subscribed_by(&monitors),
    );
    let all = monitors.len().max(1);
    Ok((s < all || c < all).then(|| {
        (
            format!("{s} of {all} monitor(s) subscribed to the states, {c} to the commands"),
            "monitor",
        )
    }))
}
