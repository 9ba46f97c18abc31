//! The verdicts a user judges by, end to end: a frozen plant is a loss of commands to the
//! vehicle; losses are counted from the reader's gaps and agree with the publisher's own count;
//! a second publisher on the loop's topics is refused; a flight that leaves the envelope, whose
//! failsafe flew unasked, that lost samples or that was cut short exits non-zero naming why.

use std::path::Path;
use std::time::Duration;

use bus::payload::GainsSample;
use bus::{Bus, BusError, CommandSample, Depth, Domain, StateSample};
use quadloop_tests::{
    LAUNCH_TIMEOUT, Processes, binary, controller_on, launch, launch_flight, pids_with, stderr,
    summary, unique_domain,
};
use supervisor::Signal;

/// Starts `launch` with `args` on `domain` into `out`, and returns once the plant's states reach
/// `sim_time_s`.
fn launch_until(p: &mut Processes, domain: &str, out: &Path, args: &[&str], sim_time_s: f64) {
    let mut all = vec!["--domain", domain, "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    p.spawn("launch", &mut launch(&all));
    await_sim_time(domain, sim_time_s);
}

/// Returns once the plant's states on `domain` reach `sim_time_s` (read off the bus by an
/// observer of our own), within 60 s.
fn await_sim_time(domain: &str, sim_time_s: f64) {
    let d = Domain::new(domain).unwrap();
    let deadline = rt::now_ns() + 60_000_000_000;
    // The observer joins once the plant is on the bus (a launch has taken the domain).
    let bus = loop {
        assert!(rt::now_ns() < deadline, "the flight never started");
        if bus::cleanup::alive_node_names(&d)
            .unwrap()
            .iter()
            .any(|n| n == "plant")
        {
            break Bus::open(&d, "observer").unwrap();
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    };
    let states = bus.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    loop {
        assert!(
            rt::now_ns() < deadline,
            "the flight never reached {sim_time_s} s"
        );
        if let Some(s) = states.take().unwrap()
            && s.header.sim_time_s >= sim_time_s
        {
            return;
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
}

/// The launch in `p` once it ended, judged as a flight whose plant was stopped from outside:
/// exit 9 (`incomplete`), ended by `plant_stopped`; its output and summary.
fn launch_judged_plant_stopped(
    p: &mut Processes,
    out: &Path,
) -> (std::process::Output, serde_json::Value) {
    let o = p.output("launch", LAUNCH_TIMEOUT);
    assert_eq!(o.status.code(), Some(9), "{}", stderr(&o));
    let s = summary(out);
    assert_eq!(s["ended_by"], "plant_stopped", "{}", s["reasons"]);
    assert_eq!(s["reasons"][0]["kind"], "incomplete", "{}", s["reasons"]);
    (o, s)
}

/// A monitor started by hand on `domain`, as `name`, writing into `out`.
fn monitor_by_hand(p: &mut Processes, name: &str, domain: &str, out: &Path) {
    p.spawn(
        name,
        std::process::Command::new(binary("monitor"))
            .args(["--domain", domain, "--status-every", "0", "--out"])
            .arg(out)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped()),
    );
}

/// The monitor `name` in `p` once it ended, judged `incomplete` (exit 9) for that one reason:
/// its summary in `out` and the reason's detail.
fn monitor_judged_incomplete(
    p: &mut Processes,
    name: &str,
    out: &Path,
) -> (serde_json::Value, String) {
    let m = p.output(name, Duration::from_secs(60));
    let incomplete = monitor::verdict::Corruption::Incomplete;
    assert_eq!(
        m.status.code(),
        Some(i32::from(incomplete.exit_code())),
        "{}",
        stderr(&m)
    );
    let s = summary(out);
    assert_eq!(
        s["reasons"].as_array().unwrap().len(),
        1,
        "{}",
        s["reasons"]
    );
    assert_eq!(s["reasons"][0]["kind"], "incomplete");
    let detail = s["reasons"][0]["detail"].as_str().unwrap().to_string();
    (s, detail)
}

/// The pid of `process` flying on `domain`.
fn pid_of(process: &str, domain: &str) -> u32 {
    let pids = pids_with(&["--domain", domain])
        .into_iter()
        .filter(|&pid| {
            std::fs::read_to_string(format!("/proc/{pid}/comm")).is_ok_and(|c| c.trim() == process)
        })
        .collect::<Vec<_>>();
    assert_eq!(pids.len(), 1, "one {process} on {domain}: {pids:?}");
    pids[0]
}

fn signal(pid: u32, s: Signal) {
    rustix::process::kill_process(rustix::process::Pid::from_raw(pid as i32).unwrap(), s).unwrap();
}

#[test]
fn a_frozen_plant_flies_its_missed_periods_on_the_failsafe_and_the_launch_says_so() {
    let domain = unique_domain("frozenplant");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "6"], 2.0);
    let plant = pid_of("plant", &domain);
    signal(plant, Signal::STOP);
    // The fault is a hold of one second (not a synchronisation): the plant is frozen that long.
    std::thread::sleep(Duration::from_secs(1));
    signal(plant, Signal::CONT);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    let s = summary(&out);
    // The unasked failsafe makes the flight corrupted: exit code 7, reason named.
    assert_eq!(o.status.code(), Some(7), "{}", stderr(&o));
    assert_eq!(s["verdict"], "corrupted");
    let kinds: Vec<&str> = s["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["unexpected_failsafe"], "{}", s["reasons"]);
    let events = s["events"].as_array().unwrap();
    // The longest stall is the hold (a busy machine adds short ones of its own).
    let ticks = events
        .iter()
        .filter(|e| e["kind"] == "plant_stalled")
        .filter_map(|e| e["ticks"].as_u64())
        .max()
        .expect("a plant_stalled event");
    // About 500 periods of a 1 s hold at 2 ms; the scheduler adds to a hold, never removes.
    assert!((450..=1000).contains(&ticks), "stalled {ticks} ticks");
    assert!(
        events
            .iter()
            .any(|e| e["kind"] == "mode_change" && e["to"] == "failsafe"),
        "the failsafe flew the stall: {events:?}"
    );
    // It flew the missed periods: the vehicle stayed near its path (34 m off before the fix).
    let max_error = monitor::read_samples(&out.join("samples.csv"))
        .unwrap()
        .iter()
        .map(|r| (r.e_x_m.powi(2) + r.e_y_m.powi(2) + r.e_z_m.powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(max_error < 1.5, "max position error {max_error} m");
}

#[test]
fn losses_are_the_readers_gaps_and_agree_with_the_publishers_own_count() {
    let domain = unique_domain("realloss");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "10"], 1.0);
    // The monitor's queues hold 2048 samples, 4.1 s of the loop: frozen for 5 s it loses some.
    let monitor = pid_of("monitor", &domain);
    signal(monitor, Signal::STOP);
    std::thread::sleep(Duration::from_secs(5));
    signal(monitor, Signal::CONT);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    // The flight log has holes: the launch says so.
    assert_eq!(o.status.code(), Some(10), "{}", stderr(&o));
    let s = summary(&out);
    let kinds: Vec<_> = s["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["kind"].clone())
        .collect();
    assert_eq!(kinds, ["samples_lost"], "{}", s["reasons"]);
    let state = &s["state"];
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    let (published, received, lost) = (
        n(&state["published"]),
        n(&state["received"]),
        n(&state["lost"]),
    );
    assert!(lost > 100, "the monitor lost {lost} states while frozen");
    assert_eq!(published, received + lost, "{state}");
    // A third source: the plant's own closing line.
    let plant_log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    let said: u64 = plant_log
        .split(" states published")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count in {plant_log}"));
    assert_eq!(published, said, "{plant_log}");
    assert_eq!(s["unaccounted"], 0);
}

/// iceoryx2 hands a subscriber a publisher's samples only while that publisher exists (the
/// subscriber connects to it when it next receives). A reader that had not looked at the bus yet
/// when a short flight ended, such as a monitor descheduled through a lockstep flight of a few
/// milliseconds, found nothing, and the launch called the flight incomplete (one lockstep launch
/// in two on a quiet machine). The plant and the controller keep their samples on the bus until
/// the monitor has left.
#[test]
fn a_reader_that_first_looks_after_the_flight_still_gets_all_of_it() {
    let domain = unique_domain("latereader");
    let d = Domain::new(&domain).unwrap();
    // The observer takes the monitor's place, and its name: subscribed before the plant starts,
    // as the plant's --await-monitor asks, and reading nothing until the flight is over.
    let observer = Bus::open(&d, "monitor").unwrap();
    let commands = observer
        .polled_inbox::<CommandSample>(Depth::Every)
        .unwrap();
    let states = observer.polled_inbox::<StateSample>(Depth::Every).unwrap();
    let mut p = Processes::default();
    for (name, args) in [
        ("controller", &["--rt-priority", "0"][..]),
        (
            "plant",
            &[
                "--await-monitor",
                "--lockstep",
                "--duration",
                "0.2",
                "--rt-priority",
                "0",
            ][..],
        ),
    ] {
        p.spawn(
            name,
            std::process::Command::new(binary(name))
                .args(["--domain", &domain])
                .args(args)
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped()),
        );
    }
    // The flight is over once the plant and the controller have left each other's topics (the
    // controller on END_OF_RUN): the observer is the last reader of both.
    let deadline = rt::now_ns() + 60_000_000_000;
    let mut flying = false;
    loop {
        let publishing = states.publisher_count() == 1 && commands.publisher_count() == 1;
        assert!(
            publishing || !flying,
            "plant or controller left the bus before its last reader looked: its samples are gone"
        );
        flying |= publishing;
        if publishing && states.subscriber_count() == 1 && commands.subscriber_count() == 1 {
            break;
        }
        assert!(rt::now_ns() < deadline, "the flight never ended");
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    let mut seqs = Vec::new();
    let mut ended = false;
    while let Some(s) = states.take().unwrap() {
        seqs.push(s.header.seq);
        ended |= s.is_end_of_run();
    }
    let mut answered = 0;
    while commands.take().unwrap().is_some() {
        answered += 1;
    }
    drop((states, commands, observer));
    let controller = p.output("controller", Duration::from_secs(60));
    assert!(controller.status.success(), "{}", stderr(&controller));
    let plant = p.output("plant", Duration::from_secs(60));
    assert!(plant.status.success(), "{}", stderr(&plant));
    // Every state, in order, the END_OF_RUN last; as many as the plant says it published.
    assert!(ended, "no END_OF_RUN among {} states", seqs.len());
    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>());
    let said = |o: &std::process::Output, what: &str| -> usize {
        let text = stderr(o);
        text.split(what)
            .next()
            .and_then(|head| head.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count before '{what}' in {text}"))
    };
    assert_eq!(seqs.len(), said(&plant, " states published"));
    // 0.2 s of 2 ms periods, and a command for each.
    assert_eq!(seqs.len(), 101);
    assert_eq!(answered, said(&controller, " commands over"));
    assert_eq!(answered, 100);
}

/// The plant flies as soon as it sees a command publisher and a state subscriber, so by then
/// the controller must have every other port open and be in its loop: otherwise the first states
/// go unanswered (with the publisher opened first, the rest came about 5 ms later, and a
/// benchmark flight lost its first 11 periods). Watched by spinning, so that a port opened after
/// the publisher is seen.
#[test]
fn the_controller_is_ready_once_the_plant_sees_it() {
    let domain = unique_domain("ctlready");
    let d = Domain::new(&domain).unwrap();
    // The plant's side of every topic the controller opens, there before it starts.
    let bus = Bus::open(&d, "plant").unwrap();
    let states = bus.outbox::<StateSample>().unwrap();
    let commands = bus.polled_inbox::<CommandSample>(Depth::Latest).unwrap();
    let gains = bus.outbox::<GainsSample>().unwrap();
    let pings = bus.warm_up_outbox::<StateSample>().unwrap();
    let answers = bus.warm_up_inbox::<CommandSample>().unwrap();
    let mut p = Processes::default();
    p.spawn("controller", &mut controller_on(&domain));
    let deadline = rt::now_ns() + 60_000_000_000;
    while commands.publisher_count() < 1 {
        assert!(rt::now_ns() < deadline, "the controller never published");
        std::hint::spin_loop();
    }
    assert_eq!(
        (
            states.subscriber_count(),
            gains.subscriber_count(),
            pings.subscriber_count(),
            answers.publisher_count()
        ),
        (1, 1, 1, 1),
        "the command publisher came before the controller's other ports (state, gains, ping \
         subscribers; answer publisher)"
    );
}

/// A plant stopped (by the launcher, by a user's Ctrl-C) while it waits for its peers says that
/// it was stopped and what it waited for, not that the peers were not ready "after 2 µs".
#[test]
fn a_plant_stopped_while_it_waits_says_so() {
    let domain = unique_domain("stopwait");
    let d = Domain::new(&domain).unwrap();
    let mut p = Processes::default();
    let plant = p.spawn(
        "plant",
        std::process::Command::new(binary("plant"))
            .args(["--domain", &domain, "--rt-priority", "0"])
            .args(["--ready-timeout", "600"])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped()),
    );
    // Its signal handlers are installed before it joins the bus: once its state publisher is
    // seen, SIGTERM is a request to stop, not the default death.
    let probe = Bus::open(&d, "probe").unwrap();
    let states = probe.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    let deadline = rt::now_ns() + 60_000_000_000;
    while states.publisher_count() < 1 {
        assert!(rt::now_ns() < deadline, "the plant never published");
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    drop((states, probe));
    signal(plant, Signal::TERM);
    let o = p.output("plant", Duration::from_secs(60));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("stopped by signal before flying, while waiting for the controller")
            && err.contains("command publisher(s)"),
        "{err}"
    );
    assert!(!err.contains("not ready after"), "{err}");
}

/// A plant stopped by a signal once it flies did not fly its scenario: it exits 3, as a
/// controller stopped mid-run does, and says where it stopped (it exited 0 before).
#[test]
fn a_plant_stopped_mid_flight_exits_3_and_says_so() {
    let domain = unique_domain("stopflying");
    let d = Domain::new(&domain).unwrap();
    let mut p = Processes::default();
    p.spawn(
        "controller",
        controller_on(&domain).args(["--rt-priority", "0"]),
    );
    let plant = p.spawn(
        "plant",
        std::process::Command::new(binary("plant"))
            .args(["--domain", &domain, "--rt-priority", "0"])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped()),
    );
    let probe = Bus::open(&d, "probe").unwrap();
    let states = probe.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    let deadline = rt::now_ns() + 60_000_000_000;
    loop {
        assert!(rt::now_ns() < deadline, "the plant never flew 50 periods");
        if states.take().unwrap().is_some_and(|s| s.header.tick >= 50) {
            break;
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    drop((states, probe));
    signal(plant, Signal::TERM);
    let o = p.output("plant", Duration::from_secs(60));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("(stopped by signal before the end of its scenario)"),
        "{err}"
    );
    // The controller ends on the END_OF_RUN that says so, cleanly.
    let c = p.output("controller", Duration::from_secs(60));
    assert!(c.status.success(), "controller: {}", stderr(&c));
}

/// A serving plant (the tuner's pipeline) stopped in the middle of an episode did not fly it:
/// exit 3, and its line says so (it exited 0 and said nothing, and the tuner reported "the
/// pipeline's plant exited with code 0").
#[test]
fn a_serving_plant_stopped_mid_episode_exits_3_and_says_so() {
    let domain = unique_domain("stopserving");
    let d = Domain::new(&domain).unwrap();
    let mut p = Processes::default();
    p.spawn(
        "controller",
        controller_on(&domain).args(["--rt-priority", "0"]),
    );
    let plant = p.spawn(
        "plant",
        std::process::Command::new(binary("plant"))
            .args(["--domain", &domain, "--rt-priority", "0", "--serve"])
            // Lockstep: an hour of flight takes long enough to be stopped in.
            .args(["--duration", "3600"])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped()),
    );
    let tuner = Bus::open(&d, "tuner").unwrap();
    let episodes = tuner.outbox::<bus::payload::EpisodeSample>().unwrap();
    let states = tuner.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    let deadline = rt::now_ns() + 60_000_000_000;
    while episodes.subscriber_count() < 1 {
        assert!(
            rt::now_ns() < deadline,
            "the plant never asked for episodes"
        );
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    episodes
        .send(&bus::payload::EpisodeSample { id: 1, gains_id: 0 })
        .unwrap();
    loop {
        assert!(rt::now_ns() < deadline, "the episode never flew 50 periods");
        if states
            .take()
            .unwrap()
            .is_some_and(|s| s.header.episode_id == 1 && s.header.tick >= 50)
        {
            break;
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    drop((states, episodes, tuner));
    signal(plant, Signal::TERM);
    let o = p.output("plant", Duration::from_secs(60));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("0 episodes,")
            && err.contains("(stopped by signal in the middle of an episode)"),
        "{err}"
    );
}

/// A plant stopped by a signal stays on the bus (at most 250 ms) until the monitor has read its
/// samples: a monitor that had not read them yet (it drains every 10 ms, and may be
/// descheduled) judges the flight `incomplete` (9). Before, the plant left at once: the monitor
/// found nothing, waited for a flight that was over, and the launch failed after 10 s naming
/// the monitor (a hostile tester, busy machine: 6 of 27 stops in the first 12 ms). Here the
/// monitor is frozen across the stop, so that it has not read the END_OF_RUN.
#[test]
fn a_stopped_plant_stays_until_the_monitor_has_read_its_end() {
    let domain = unique_domain("earlystop");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "10"], 0.0);
    let monitor = pid_of("monitor", &domain);
    signal(monitor, Signal::STOP);
    let observer = Bus::open(&Domain::new(&domain).unwrap(), "observer").unwrap();
    let states = observer.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    signal(pid_of("plant", &domain), Signal::TERM);
    // The plant's END_OF_RUN, read while it is still on the bus.
    let deadline = rt::now_ns() + 60_000_000_000;
    loop {
        if rt::now_ns() > deadline {
            signal(monitor, Signal::CONT);
            panic!("no END_OF_RUN seen from the stopped plant");
        }
        if states.take().unwrap().is_some_and(|s| s.is_end_of_run()) {
            break;
        }
        rt::sleep_until_ns(rt::now_ns() + 100_000);
    }
    drop((states, observer));
    signal(monitor, Signal::CONT);
    let (_, s) = launch_judged_plant_stopped(&mut p, &out);
    assert_eq!(s["lost"], 0, "{s}");
}

/// The plant's `--await-monitor` waits for the subscriptions of the nodes named `monitor`, every
/// one of them, and of no other reader: an observer of both topics does not let it fly, and
/// neither does one monitor while a second (started by hand, say) has not subscribed yet, which
/// would miss the run's start.
#[test]
fn the_plant_waits_for_every_monitor_and_no_other_reader() {
    let domain = unique_domain("whoreads");
    let d = Domain::new(&domain).unwrap();
    let mut p = Processes::default();
    p.spawn(
        "controller",
        controller_on(&domain).args(["--rt-priority", "0"]),
    );
    // The controller's command publisher first, so that only the monitor can be what is missing.
    let deadline = rt::now_ns() + 60_000_000_000;
    let probe = Bus::open(&d, "probe").unwrap();
    let published = probe.polled_inbox::<CommandSample>(Depth::Latest).unwrap();
    while published.publisher_count() < 1 {
        assert!(rt::now_ns() < deadline, "the controller never published");
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    drop((published, probe));
    let fly = |p: &mut Processes| {
        p.spawn(
            "plant",
            std::process::Command::new(binary("plant"))
                .args([
                    "--domain",
                    &domain,
                    "--await-monitor",
                    "--ready-timeout",
                    "1",
                ])
                .args(["--lockstep", "--duration", "0.2", "--rt-priority", "0"])
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped()),
        );
        p.output("plant", Duration::from_secs(60))
    };
    // Readers of both topics, on nodes named as given.
    let reader = |name: &str| {
        let bus = Bus::open(&d, name).unwrap();
        let states = bus.polled_inbox::<StateSample>(Depth::Latest).unwrap();
        let commands = bus.polled_inbox::<CommandSample>(Depth::Latest).unwrap();
        (states, commands, bus)
    };
    let observer = reader("observer");
    let o = fly(&mut p);
    assert!(
        !o.status.success(),
        "flew without a monitor: {}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains("0 of 1 monitor(s) subscribed to the states, 0 to the commands"),
        "{}",
        stderr(&o)
    );
    let monitor = reader("monitor");
    let not_yet_subscribed = Bus::open(&d, "monitor").unwrap();
    let o = fly(&mut p);
    assert!(
        !o.status.success(),
        "flew before the second monitor: {}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains("1 of 2 monitor(s) subscribed to the states, 1 to the commands"),
        "{}",
        stderr(&o)
    );
    // With the second one gone, the one monitor is all the plant waits for.
    drop(not_yet_subscribed);
    let o = fly(&mut p);
    assert!(o.status.success(), "{}", stderr(&o));
    drop((observer, monitor));
}

/// A monitor started by hand on a flight under way records only its rest: its verdict says the
/// record lacks the run's start (incomplete, exit 9), while the launch's own monitor, there from
/// the first state, calls the same flight clean.
#[test]
fn a_monitor_started_mid_flight_says_its_record_lacks_the_start() {
    let domain = unique_domain("latemonitor");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let late_out = dir.path().join("late");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "3"], 1.0);
    monitor_by_hand(&mut p, "late monitor", &domain, &late_out);
    let (_, detail) = monitor_judged_incomplete(&mut p, "late monitor", &late_out);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&out)["verdict"], "clean");
    assert!(
        detail.contains("the monitor did not see the flight from its start"),
        "{detail}"
    );
}

/// A plant killed under a monitor started by hand (no launch to stop it): the monitor sees the
/// plant's node gone without an END_OF_RUN read and ends by itself, `incomplete` (9), ended by
/// `plant_left`, its files written. Before, it waited for that END_OF_RUN until stopped; so did
/// a monitor frozen (a hostile tester's SIGSTOP) until a stopped plant had left the bus, and
/// the launch failed 10 s later naming the monitor.
#[test]
fn a_monitor_whose_plant_left_without_its_end_says_so_and_ends() {
    use std::process::{Command, Stdio};
    let domain = unique_domain("plantleft");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    monitor_by_hand(&mut p, "monitor", &domain, &out);
    p.spawn("controller", &mut controller_on(&domain));
    let flying = p.spawn(
        "plant",
        Command::new(binary("plant"))
            .args(["--domain", &domain, "--await-monitor", "--duration", "30"])
            .stdin(Stdio::null())
            .stderr(Stdio::null()),
    );
    await_sim_time(&domain, 1.0);
    signal(flying, Signal::KILL);
    let (s, detail) = monitor_judged_incomplete(&mut p, "monitor", &out);
    assert_eq!(s["ended_by"], "plant_left", "{}", s["reasons"]);
    assert!(
        detail.contains("the plant left the bus after t = "),
        "{detail}"
    );
    assert!(
        s["sim_time_s"].as_f64().unwrap() >= 1.0,
        "{}",
        s["sim_time_s"]
    );
    let died = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["kind"] == "process_died" && e["process"] == "plant");
    assert!(died, "{}", s["events"]);
}

#[test]
fn a_second_publisher_on_the_loops_topics_is_refused() {
    let domain = unique_domain("secondpub");
    let d = Domain::new(&domain).unwrap();
    let mut p = Processes::default();
    // A plant and a controller that wait for each other long enough to be forged against.
    for name in ["plant", "controller"] {
        p.spawn(
            name,
            std::process::Command::new(binary(name))
                .args(["--domain", &domain, "--no-idle-states"])
                .args(if name == "plant" {
                    &["--ready-timeout", "30"][..]
                } else {
                    &[]
                })
                .stdin(std::process::Stdio::null())
                .stderr(std::process::Stdio::null()),
        );
    }
    let forger = Bus::open(&d, "forger").unwrap();
    // Forge only once the owners publish (before, the forger would be the owner).
    let states = forger.polled_inbox::<StateSample>(Depth::Latest).unwrap();
    let commands = forger.polled_inbox::<CommandSample>(Depth::Latest).unwrap();
    let deadline = rt::now_ns() + 30_000_000_000;
    while states.publisher_count() < 1 || commands.publisher_count() < 1 {
        assert!(
            rt::now_ns() < deadline,
            "plant and controller never published"
        );
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    let refused = |r: Result<(), BusError>| match r {
        Err(BusError::TopicTaken { publishers, .. }) => publishers == 1,
        _ => false,
    };
    assert!(
        refused(forger.outbox::<StateSample>().map(drop)),
        "a second state publisher was admitted"
    );
    assert!(
        refused(forger.outbox::<CommandSample>().map(drop)),
        "a second command publisher was admitted"
    );
    assert_eq!(
        (states.publisher_count(), commands.publisher_count()),
        (1, 1)
    );
}

#[test]
fn a_flight_that_leaves_the_envelope_exits_non_zero_naming_it() {
    // A gust of up to 100 m/s² along x: no 30°-tilt position loop can hold against it, and the
    // vehicle is blown more than 20 m off its reference within the flight.
    let domain = unique_domain("envelope");
    let dir = tempfile::tempdir().unwrap();
    let gale = dir.path().join("gale.toml");
    let text =
        std::fs::read_to_string(quadloop_tests::workspace().join("scenarios/disturbance.toml"))
            .unwrap()
            .replace(
                "linear_m_s2 = [1.0, 1.0, 1.0]",
                "linear_m_s2 = [50.0, 0.0, 0.0]",
            );
    assert!(
        text.contains("[50.0, 0.0, 0.0]"),
        "the disturbance line moved"
    );
    std::fs::write(&gale, text).unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    let o = launch_flight(
        &mut p,
        &domain,
        &out,
        &[
            "--scenario",
            gale.to_str().unwrap(),
            "--duration",
            "5",
            "--lockstep",
        ],
    );
    let s = summary(&out);
    assert_eq!(s["reasons"][0]["kind"], "left_envelope", "{}", s["reasons"]);
    assert_eq!(o.status.code(), Some(6), "{}", stderr(&o));
    assert_eq!(s["verdict"], "corrupted");
}

#[test]
fn a_controller_stopped_mid_flight_says_so_and_the_launch_names_it() {
    // SIGTERM to the controller: it leaves the bus cleanly, but in the middle of the plant's
    // run, and its exit code (3) says so; the launch fails naming it rather than flying on.
    let domain = unique_domain("ctlstopped");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "10"], 1.0);
    signal(pid_of("controller", &domain), Signal::TERM);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the controller was stopped by a signal in the middle of the run"),
        "{}",
        stderr(&o)
    );
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        log.contains("(stopped by signal in the middle of a run)"),
        "{log}"
    );
}

#[test]
fn a_flight_cut_short_from_outside_the_launch_is_incomplete() {
    // SIGTERM to the plant (as a user's `kill` would send): it ends its run early and says so
    // in its END_OF_RUN; the monitor, and so the launch, call the flight incomplete.
    let domain = unique_domain("cutshort");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    launch_until(&mut p, &domain, &out, &["--duration", "10"], 1.0);
    signal(pid_of("plant", &domain), Signal::TERM);
    let (o, s) = launch_judged_plant_stopped(&mut p, &out);
    let stopped_at = s["sim_time_s"].as_f64().unwrap();
    assert!(
        (1.0..9.0).contains(&stopped_at),
        "stopped at {stopped_at} s"
    );
    assert!(stderr(&o).contains("Incomplete"), "{}", stderr(&o));
    // The plant said it was stopped; its exit code (3) did not stand in for the monitor's
    // verdict (9, above).
    let log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    assert!(
        log.contains("(stopped by signal before the end of its scenario)"),
        "{log}"
    );
}
