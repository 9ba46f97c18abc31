//! The `controller` process: answers every state on the bus with a command. The control laws of
//! the `controller` crate are pure; this crate is the process shell around them (see
//! `docs/pipeline.md`).

use std::sync::atomic::{AtomicBool, Ordering};

use bus::payload::{CommandBody, CommandHeader, GainsSample, command_flags, state_flags};
use bus::{ArrivalPredictor, Bus, BusError, CommandSample, Depth, Domain, StateSample, Waiter};
use scenario::Scenario;

use controller::{AnyController, ControlInput, Controller, ControllerKind, Gains, Trajectory};
use plant::State;

/// How often the loop looks at its stop flag while no state arrives.
const IDLE_CHECK_NS: u64 = 100_000_000;

/// How the `controller` process runs.
#[derive(Debug, Clone)]
pub struct ControllerConfig {
    pub domain: Domain,
    pub gains: Gains,
    /// Gives the nominal vehicle and the reference.
    pub scenario: Scenario,
    pub waiter: Waiter,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ControllerReport {
    pub commands: u64,
    pub runs: u64,
    pub ended: bool,
    /// Heap allocations between the first command and the end (counted when the binary
    /// installs `rt::CountingAllocator`).
    pub loop_allocations: u64,
    /// The plant's warm-up pings answered (see `plant_node::WarmUp`).
    pub warm_up_answers: u64,
    /// A stop signal came while a run was being flown (after its first state, before its
    /// END_OF_RUN): the plant flew on without this controller.
    pub stopped_mid_run: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("the plant runs at dt = {plant} s but the controller's scenario says {ours} s")]
    PeriodMismatch { plant: f64, ours: f64 },
}

/// A state stream silent this long is an outage: as long as the plant's default command timeout,
/// so that an outage seen here is one in which the plant's failsafe took over (or the plant was
/// gone), and shorter hiccups of this VM (up to ~100 ms) are not.
const STALE_NS: u64 = 250_000_000;

/// Tells outages of the state stream from its normal pauses (lockstep episodes, ends of runs).
#[derive(Debug, Default)]
struct Staleness {
    last_state_ns: Option<u64>,
    reported: bool,
}

impl Staleness {
    /// Called when nothing new came: the silence, the first time it exceeds [`STALE_NS`].
    fn notice(&mut self, now_ns: u64) -> Option<u64> {
        let silent = now_ns.saturating_sub(self.last_state_ns?);
        (silent > STALE_NS && !std::mem::replace(&mut self.reported, true)).then_some(silent)
    }

    /// Called for each new state: the outage it ends, if there was one (whether the plant or this
    /// process was the one that stalled).
    fn arrived(&mut self, now_ns: u64) -> Option<u64> {
        let gap = self.last_state_ns.map(|t| now_ns.saturating_sub(t));
        self.last_state_ns = Some(now_ns);
        self.reported = false;
        gap.filter(|&g| g > STALE_NS)
    }

    /// A pause that is not an outage (end of a run, between lockstep episodes).
    fn pause(&mut self) {
        self.last_state_ns = None;
        self.reported = false;
    }
}

/// The least time before a ping's deadline in which the controller still answers it: its
/// compute and send (a few µs), so that a rehearsal never holds up the state that follows.
const WARM_UP_ANSWER_NS: u64 = 10_000;

/// How long a run that asks for gains by id waits for them to arrive on the gains topic.
const GAINS_WAIT_NS: u64 = 1_000_000_000;

/// The gains the controller flies, and the ones it was sent.
struct LiveGains {
    kind: ControllerKind,
    /// Id of the gains in use: 0 for the ones the controller started with.
    id: u64,
    /// Ids refused already, so that each is reported once.
    rejected: u64,
}

impl LiveGains {
    /// Validates `sample` and, if it holds sound gains for this controller, swaps them in.
    fn apply(
        &mut self,
        sample: &GainsSample,
        controller: &mut AnyController,
        scenario: &Scenario,
    ) -> bool {
        if sample.id == 0 || sample.id == self.id || sample.id == self.rejected {
            return sample.id == self.id;
        }
        let verdict = match sample.gains() {
            Some(gains) if gains.kind() == self.kind => gains
                .check("gains topic")
                .map(|()| gains)
                .map_err(|e| e.to_string()),
            _ => Err(format!(
                "they are for controller {} but this is `{}`",
                sample.controller, self.kind
            )),
        };
        match verdict {
            Ok(gains) => {
                *controller = AnyController::new(&gains, &scenario.vehicle);
                self.id = sample.id;
                rt::say!(
                    "controller: flying gains {} from the gains topic",
                    sample.id
                );
                true
            }
            Err(reason) => {
                self.rejected = sample.id;
                rt::say!(
                    "controller: rejected gains {}: {reason}; keeping gains {}",
                    sample.id,
                    self.id
                );
                false
            }
        }
    }
}

/// Answers states until the plant's END_OF_RUN or `stop`; after an END_OF_RUN its commands stay
/// on the bus until the monitor has left ([`Bus::linger_while`]).
///
/// A state is answered once (a newer tick of the same run, or a new run); a new run (the plant
/// restarted) resets the controller first. `dt` is the number of ticks since the last answered
/// state times the period, so periods the plant skipped are accounted for.
pub fn run(
    config: &ControllerConfig,
    stop: &AtomicBool,
) -> Result<ControllerReport, ControllerError> {
    let bus = Bus::open(&config.domain, "controller")?;
    let states = bus.inbox::<StateSample>(Depth::Latest)?;
    let gains_topic = bus.inbox::<GainsSample>(Depth::Latest)?;
    // The plant's warm-up pings (plant_node::WarmUp): optional, so a lane that cannot be opened
    // or fails later costs the rehearsal, never the flight.
    let mut warm_up = bus
        .warm_up_inbox::<StateSample>()
        .and_then(|pings| Ok((pings, bus.warm_up_outbox::<CommandSample>()?)))
        .inspect_err(|e| rt::say!("controller: warning: no warm-up answers: {e}"))
        .ok();
    // Last: the plant flies once it sees a command publisher. Opened first, it left the plant
    // flying while this process still opened the rest (about 5 ms here): a benchmark flight's
    // first 11 states went unanswered.
    let commands = bus.outbox::<CommandSample>()?;
    let mut controller = AnyController::new(&config.gains, &config.scenario.vehicle);
    // The law a warm-up ping is computed on: a copy of the one flying, taken at each ping, so
    // that rehearsing touches what the period's update will and changes nothing of it.
    let mut rehearsal = controller.clone();
    let mut rehearsed_tick = None;
    // Lockstep has no lead to rehearse in, and a second inbox polled at every turn of its spin
    // is a cost on each of its round trips (a bench run with it: 145.7 ms for the 10 s
    // episode, against 23.4 ms in the run before the ping).
    let mut lockstep = false;
    // Between a run's first state and its END_OF_RUN.
    let mut in_run = false;
    let trajectory = Trajectory::new(config.scenario.reference);
    let dt = config.scenario.dt_s;
    let period_ns = (dt * 1e9).round() as u64;
    let mut waiter = config.waiter.clone();
    let mut arrivals = ArrivalPredictor::default();
    let mut last: Option<(u64, u64)> = None;
    let mut report = ControllerReport::default();
    let mut allocations_at_first = 0;
    let mut live = LiveGains {
        kind: config.gains.kind(),
        id: 0,
        rejected: 0,
    };
    let mut stale = Staleness::default();
    let mut refused: Option<u64> = None;

    while !stop.load(Ordering::Relaxed) {
        let newer = |s: &StateSample| match last {
            Some((run, tick)) => s.header.run_id != run || s.header.tick > tick,
            None => true,
        };
        // A ping of this run's next period, answered once and only while its state is not
        // about to land: a stale, foreign, repeated or late one costs a take and nothing more.
        let mut lane_failed = None;
        let answer_ping = || {
            let Some((pings, answers)) = warm_up.as_ref().filter(|_| !lockstep) else {
                return;
            };
            let ping = match pings.take_latest() {
                Ok(Some(ping)) => ping,
                Ok(None) => return,
                Err(e) => {
                    lane_failed = Some(e);
                    return;
                }
            };
            let Some((run, tick)) = last else {
                return;
            };
            let p = &ping.header;
            if p.run_id != run
                || p.tick != tick + 1
                || rehearsed_tick == Some(p.tick)
                || rt::now_ns() + WARM_UP_ANSWER_NS > p.deadline_ns
                || ping.is_end_of_run()
                || !ping.is_finite()
            {
                return;
            }
            rehearsed_tick = Some(p.tick);
            rehearsal.clone_from(&controller);
            let (body, _) = law_output(&mut rehearsal, &trajectory, &ping, dt);
            match answers.send(&CommandSample {
                body,
                ..CommandSample::answering(&ping)
            }) {
                Ok(_) => report.warm_up_answers += 1,
                Err(e) => lane_failed = Some(e),
            }
        };
        let taken =
            waiter.wait_serving(&states, rt::now_ns() + IDLE_CHECK_NS, newer, answer_ping)?;
        if let Some(e) = lane_failed {
            close_lanes(&mut warm_up, &e);
        }
        let Some(state) = taken else {
            // Nothing new: no command is computed on old data. Say so once per outage.
            if let Some(silent) = stale.notice(rt::now_ns()) {
                rt::say!(
                    "controller: no fresh state for {} ms; publishing nothing until the plant is back",
                    silent / 1_000_000
                );
            }
            continue;
        };
        if !state.is_finite() {
            if refused != Some(state.header.run_id) {
                rt::say!(
                    "controller: state {} holds a non-finite value; publishing nothing for it",
                    state.header.seq
                );
                refused = Some(state.header.run_id);
            }
            last = Some((state.header.run_id, state.header.tick));
            continue;
        }
        if state.is_end_of_run() {
            // A serving plant ends an episode, not the session: wait for the next run.
            if state.header.flags & state_flags::SERVING != 0 {
                last = Some((state.header.run_id, state.header.tick));
                stale.pause();
                in_run = false;
                continue;
            }
            report.ended = true;
            break;
        }
        let h = &state.header;
        in_run = true;
        let mut flags = 0;
        // Gains sent while flying are swapped in at this period boundary.
        if let Some(sample) = gains_topic.take_latest()? {
            live.apply(&sample, &mut controller, &config.scenario);
        }
        // After an outage (the plant or this process stalled) the loop starts over: integrators
        // and adaptive gains from their initial values, as for a new run.
        let resumed = stale.arrived(rt::now_ns());
        if let Some(gap) = resumed {
            rt::say!(
                "controller: fresh states again after {} ms; restarting from the initial controller state",
                gap / 1_000_000
            );
        }
        let since = match last {
            Some((run, tick)) if run == h.run_id && resumed.is_none() => h.tick - tick,
            Some((run, _)) if run == h.run_id => {
                controller.reset();
                flags |= command_flags::RESET;
                1
            }
            _ => {
                if h.dt_s != dt {
                    return Err(ControllerError::PeriodMismatch {
                        plant: h.dt_s,
                        ours: dt,
                    });
                }
                if h.gains_id != 0 && h.gains_id != live.id {
                    await_gains(
                        &gains_topic,
                        h.gains_id,
                        &mut live,
                        &mut controller,
                        &config.scenario,
                    )?;
                }
                controller.reset();
                report.runs += 1;
                flags |= command_flags::RESET;
                1
            }
        };
        last = Some((h.run_id, h.tick));

        let compute_start = rt::now_ns();
        let (body, law_flags) = law_output(&mut controller, &trajectory, &state, since as f64 * dt);
        flags |= law_flags;
        let publish = rt::now_ns();
        commands.send(&CommandSample {
            header: CommandHeader {
                seq: report.commands,
                state_seq: h.seq,
                state_tick: h.tick,
                state_stamp_ns: h.publish_stamp_ns,
                run_id: h.run_id,
                publish_stamp_ns: publish,
                compute_ns: publish - compute_start,
                heap_allocations: if report.commands == 0 {
                    0
                } else {
                    rt::allocations() - allocations_at_first
                },
                gains_id: live.id,
                flags,
                published: report.commands as u32,
            },
            body,
        })?;
        report.commands += 1;
        if report.commands == 1 {
            allocations_at_first = rt::allocations();
        }
        waiter.tidy(&states)?;
        // The answers' publisher updates its connections only when it answers, which a plant
        // that pings rarely (under load, or resting) makes seldom: a plant that died would leave
        // its connection file behind for as long (see `plant_node::WarmUp`).
        if let Some((_, answers)) = &warm_up
            && let Err(e) = answers.update_connections()
        {
            close_lanes(&mut warm_up, &e);
        }
        // In real time the next state is due one period after this one's deadline, as late as
        // the plant usually is; in lockstep it follows the command at once.
        lockstep = h.flags & state_flags::LOCKSTEP != 0;
        waiter.expect(
            (!lockstep).then(|| arrivals.next(h.deadline_ns, h.publish_stamp_ns, period_ns)),
        );
    }
    if report.commands > 0 {
        report.loop_allocations = rt::allocations() - allocations_at_first;
    }
    report.stopped_mid_run = in_run && !report.ended;
    if report.ended {
        // Off the topics it no longer reads: who is still subscribed says who still flies.
        drop((states, gains_topic));
        if !bus.linger_while("monitor", bus::LINGER_NS, stop)? && !stop.load(Ordering::Relaxed) {
            rt::say!(
                "controller: the monitor did not leave the bus after END_OF_RUN; leaving without it"
            );
        }
    }
    Ok(report)
}

/// A warm-up lane failed: said once, and the controller answers no more pings (the flight
/// does not need them).
fn close_lanes<L>(lanes: &mut Option<L>, e: &BusError) {
    rt::say!("controller: warning: warm-up lane failed, answering no more pings: {e}");
    *lanes = None;
}

/// One update of `controller` on `state`, `dt_s` after the last: the command's body and its
/// telemetry flag.
#[inline]
fn law_output(
    controller: &mut AnyController,
    trajectory: &Trajectory,
    state: &StateSample,
    dt_s: f64,
) -> (CommandBody, u32) {
    let t_s = state.header.sim_time_s;
    let plant_state = State::from(&state.body);
    let reference = trajectory.sample(t_s);
    let out = controller.update(&ControlInput {
        t_s,
        dt_s,
        state: &plant_state,
        reference: &reference,
    });
    let q = out.attitude_setpoint;
    let mut body = CommandBody {
        u: out.wrench.to_array(),
        reference_position_m: reference.position_m.into(),
        reference_yaw_rad: reference.yaw_rad,
        attitude_setpoint: [q.w, q.i, q.j, q.k],
        ..CommandBody::default()
    };
    let mut flags = 0;
    if let Some(t) = out.telemetry {
        (body.sigma, body.alpha, body.beta) = (t.sigma, t.alpha, t.beta);
        flags |= command_flags::HAS_TELEMETRY;
    }
    (body, flags)
}

/// A run asked for gains `id`: they were published just before it, so wait for them briefly.
fn await_gains(
    topic: &bus::Inbox<GainsSample>,
    id: u64,
    live: &mut LiveGains,
    controller: &mut AnyController,
    scenario: &Scenario,
) -> Result<(), BusError> {
    let deadline = rt::now_ns() + GAINS_WAIT_NS;
    loop {
        if let Some(sample) = topic.take_latest()?
            && sample.id == id
        {
            live.apply(&sample, controller, scenario);
            return Ok(());
        }
        if rt::now_ns() >= deadline {
            rt::say!(
                "controller: the run asks for gains {id}, which never came; keeping gains {}",
                live.id
            );
            return Ok(());
        }
        topic.wait_readable(deadline)?;
    }
}
