//! The flight trial: plant, controller and monitor on a domain, a fault injected into one of
//! them, and what the bus shows meanwhile.

use super::*;

/// The last things seen on the bus, and what the checks need from them.
#[derive(Default)]
pub(super) struct Observed {
    pub(super) last_state: Option<StateSample>,
    pub(super) states_finite: bool,
    pub(super) lowest_z_in_failsafe: f64,
    /// (sim time, mode) of each mode change.
    pub(super) mode_changes: Vec<(f64, u32)>,
    /// Commands published after a plant fault and before its restart, other than the answer to
    /// the last state the plant published before it died (in flight when it was killed).
    pub(super) commands_while_plant_gone: u64,
    /// (run, state seq) of the newest command.
    pub(super) last_answered: Option<(u64, u64)>,
    /// Latest position error, from the newest state and its command.
    pub(super) error_m: Option<f64>,
    /// Sim time the error went under [`RECOVERED_M`] after each restart.
    pub(super) recovered_at_s: Vec<f64>,
    pub(super) awaiting_recovery_since: Option<f64>,
    pub(super) deadline_misses: u64,
}

/// Simulated time at wall-clock `now_ns`, from the newest state (sim time runs with wall time).
pub(super) fn sim_time_at(state: &StateSample, now_ns: u64) -> f64 {
    state.header.sim_time_s + now_ns.saturating_sub(state.header.publish_stamp_ns) as f64 * 1e-9
}

/// A flight with `config.faults` faults injected into `config.target`.
pub(super) fn flight_trial(config: &TrialConfig, result: &mut TrialResult) -> std::io::Result<()> {
    let d = &config.domain;
    let duration = format!("{}", config.duration_s);
    let two_cpus = std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2);
    let pin = |cpu: &str| {
        if two_cpus {
            vec!["--cpu".to_string(), cpu.to_string()]
        } else {
            Vec::new()
        }
    };
    let strings = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut procs = vec![
        Proc {
            name: "monitor",
            args: strings(&[
                "--domain",
                d,
                "--out",
                &config.dir.display().to_string(),
                "--status-every",
                "0",
                "--expect-faults",
                "--record",
                "both",
            ]),
            child: None,
        },
        Proc {
            name: "controller",
            args: [strings(&["--domain", d, "--no-idle-states"]), pin("1")].concat(),
            child: None,
        },
        Proc {
            name: "plant",
            args: [
                strings(&[
                    "--domain",
                    d,
                    "--duration",
                    &duration,
                    "--await-monitor",
                    "--no-idle-states",
                ]),
                pin("0"),
            ]
            .concat(),
            child: None,
        },
    ];
    for p in &mut procs {
        p.start(&config.dir)?;
    }
    let index = |procs: &[Proc], name: &str| {
        procs
            .iter()
            .position(|p| p.name == name)
            .expect("a process")
    };
    let target = index(&procs, config.target.name());
    let plant = index(&procs, "plant");
    let domain = Domain::new(d).expect("a valid domain");

    // The runner watches the bus itself, so that it sees what happens while any process is down.
    let bus = Bus::open(&domain, "chaos").map_err(std::io::Error::other)?;
    let states = bus
        .polled_inbox::<StateSample>(Depth::Every)
        .map_err(std::io::Error::other)?;
    let commands = bus
        .polled_inbox::<CommandSample>(Depth::Every)
        .map_err(std::io::Error::other)?;
    let mut seen = Observed {
        states_finite: true,
        lowest_z_in_failsafe: f64::INFINITY,
        ..Observed::default()
    };
    let mut next_fault_s = config.first_fault_s;
    let mut faults_done = 0;
    let mut restart_at_ns: Option<u64> = None;
    let mut plant_down = false;
    let mut misses_at_fault = 0;
    let mut fault_ns = 0;
    // A killed plant restarts from the start; a frozen one goes on with its run.
    let plant_restarts = config.target == Target::Plant && config.fault == Fault::Kill;
    let mut outage_misses = Vec::new();
    // After a plant restart the next fault waits for the new run's states.
    let mut stale_run: Option<u64> = None;
    let give_up =
        rt::now_ns() + ((config.duration_s * (1.0 + f64::from(config.faults)) + 30.0) * 1e9) as u64;
    let mut failures = Vec::new();

    loop {
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
        let now = rt::now_ns();
        observe(&states, &commands, &mut seen, plant_down).map_err(std::io::Error::other)?;
        if let Some(s) = seen.last_state.filter(|s| {
            restart_at_ns.is_none()
                && faults_done < config.faults
                && Some(s.header.run_id) != stale_run
        }) && sim_time_at(&s, now) >= next_fault_s
            && procs[target].running()
        {
            if plant_restarts {
                stale_run = Some(s.header.run_id);
            }
            result
                .shm_files_before_fault
                .push(bus::cleanup::domain_files(&domain).len());
            misses_at_fault = seen.deadline_misses;
            // The fault's time is taken around the signal, not before the listing of the
            // domain's files: beside `stress-ng --cpu 2` the listing and the signal took 0.5 to
            // 4.3 ms, while the controller answered on, and a failsafe on time was judged late.
            let sending = rt::now_ns();
            match config.fault {
                Fault::Kill => procs[target].signal(Signal::KILL),
                Fault::Stop => procs[target].signal(Signal::STOP),
            }
            fault_ns = rt::now_ns();
            result.fault_at_s.push(sim_time_at(&s, fault_ns));
            result
                .fault_sending_s
                .push((fault_ns - sending) as f64 * 1e-9);
            plant_down = config.target == Target::Plant;
            restart_at_ns = Some(fault_ns + (config.delay_s * 1e9) as u64);
            faults_done += 1;
            next_fault_s += config.fault_every_s;
        }
        if restart_at_ns.is_some_and(|at| now >= at) {
            restart_at_ns = None;
            result.restarts += 1;
            outage_misses.push(seen.deadline_misses.saturating_sub(misses_at_fault));
            let restarted = match config.fault {
                Fault::Kill => {
                    procs[target].exited();
                    procs[target].start(&config.dir).is_ok()
                }
                Fault::Stop => {
                    result
                        .figures
                        .push(("hold_ms".into(), (rt::now_ns() - fault_ns) as f64 * 1e-6));
                    procs[target].signal(Signal::CONT);
                    true
                }
            };
            if restarted {
                result.restarts_ok += 1;
            }
            plant_down = false;
            seen.awaiting_recovery_since = seen.last_state.map(|s| sim_time_at(&s, rt::now_ns()));
            if plant_restarts {
                // A restarted plant flies from the start: its time starts over.
                seen.awaiting_recovery_since = Some(0.0);
                next_fault_s = config.first_fault_s;
            }
        }
        for p in &mut procs {
            if let Some(status) = p.exited() {
                let killed = restart_at_ns.is_some() && p.name == config.target.name();
                if !status.success() && !killed {
                    failures.push(format!("{} exited with {status}", p.name));
                }
            }
        }
        let plant_done =
            !procs[plant].running() && restart_at_ns.is_none() && faults_done >= config.faults;
        if plant_done || now > give_up || !failures.is_empty() {
            break;
        }
    }
    // Controller and monitor end on the plant's END_OF_RUN.
    let finish_by = rt::now_ns() + 15_000_000_000;
    while procs.iter().any(Proc::running) && rt::now_ns() < finish_by && failures.is_empty() {
        rt::sleep_until_ns(rt::now_ns() + 10_000_000);
        for p in &mut procs {
            if let Some(status) = p.exited()
                && !status.success()
            {
                failures.push(format!("{} exited with {status}", p.name));
            }
        }
    }
    if procs.iter().any(Proc::running) && failures.is_empty() {
        failures.push("controller or monitor did not finish after the end of the run".into());
    }
    observe(&states, &commands, &mut seen, false).map_err(std::io::Error::other)?;
    drop((states, commands, bus));
    let timed_out = rt::now_ns() > give_up;
    for p in &mut procs {
        p.stop();
    }
    result.checks.push(Check::judged(
        "every process finished",
        failures.is_empty() && !timed_out,
        if timed_out {
            "the trial timed out".into()
        } else {
            failures.join("; ")
        },
    ));
    result.checks.push(Check::judged(
        "restarted",
        result.restarts_ok == config.faults && result.restarts == config.faults,
        format!(
            "{} of {} faults restarted",
            result.restarts_ok, config.faults
        ),
    ));
    result
        .checks
        .push(Check::judged("no NaN", seen.states_finite, String::new()));
    super::judge::judge(config, &seen, &outage_misses, result);
    Ok(())
}

/// Drains the bus and updates what the checks need.
pub(super) fn observe(
    states: &bus::Inbox<StateSample>,
    commands: &bus::Inbox<CommandSample>,
    seen: &mut Observed,
    plant_down: bool,
) -> Result<(), bus::BusError> {
    while let Some(s) = states.take()? {
        seen.states_finite &= s.is_finite();
        let h = &s.header;
        if let Some(last) = seen.last_state
            && last.header.run_id == h.run_id
            && last.header.mode != h.mode
        {
            seen.mode_changes
                .push((h.mode_since_tick as f64 * h.dt_s, h.mode));
        }
        if h.mode != mode::NORMAL {
            seen.lowest_z_in_failsafe = seen.lowest_z_in_failsafe.min(s.body.position_m[2]);
        }
        seen.deadline_misses = h.loop_figures.deadline_misses;
        seen.last_state = Some(s);
    }
    while let Some(c) = commands.take()? {
        let answers = (c.header.run_id, c.header.state_seq);
        let newest = seen.last_state.map(|s| (s.header.run_id, s.header.seq));
        // An answer to a state the plant did publish, the first for it, is no command for a state
        // that was not there, however late it comes (a loaded machine delays the controller's
        // answer to the state before the last); a repeated answer, or one for a state nobody
        // published, is.
        let answers_a_published_state = newest
            .is_some_and(|(run, seq)| run == answers.0 && answers.1 <= seq)
            && seen.last_answered != Some(answers);
        if plant_down && !answers_a_published_state {
            seen.commands_while_plant_gone += 1;
        }
        seen.last_answered = Some(answers);
        let Some(s) = seen
            .last_state
            .filter(|s| s.header.run_id == c.header.run_id)
        else {
            continue;
        };
        let e: f64 = (0..3)
            .map(|i| (c.body.reference_position_m[i] - s.body.position_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        seen.error_m = Some(e);
        if let Some(since) = seen.awaiting_recovery_since
            && e < RECOVERED_M
            && s.header.mode == mode::NORMAL
        {
            seen.recovered_at_s.push(s.header.sim_time_s - since);
            seen.awaiting_recovery_since = None;
        }
    }
    Ok(())
}
