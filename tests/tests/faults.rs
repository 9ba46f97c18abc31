//! Fault injection end to end: real flights (and a PSO run) with a process killed or frozen and
//! brought back, bad samples on the bus, and the domain's files kept to their owner. Each trial
//! runs on its own domain; `quadloop_tests::chaos` starts, signals and always reaps the
//! processes and judges what the rest of the system did meanwhile.

use std::path::PathBuf;
use std::time::Duration;

use bus::payload::mode;
use bus::{Bus, CommandSample, Depth, Domain, StateSample};
use quadloop_tests::chaos::{
    Fault, RECOVER_WITHIN_S, Target, TrialConfig, TrialResult, passing_trial,
};
use quadloop_tests::{Processes, binary, controller_on, unique_domain};

const DELAY_S: f64 = 0.5;
const PERIOD_S: f64 = 0.002;
/// The plant's default `--command-timeout-ms`.
const COMMAND_TIMEOUT_S: f64 = 0.25;

/// A trial with `faults` faults, the first 2 s into the flight, then one every 2.5 s: the restart
/// 0.5 s after a fault and the whole recovery window before the next (with 1.5 s, a recovery of
/// 1.01 s on a loaded machine was cut short by the next kill).
fn trial(name: &str, target: Target, fault: Fault, faults: u32) -> TrialResult {
    let label = format!("{} {:?} x{faults}", target.name(), fault);
    let every_s = DELAY_S + RECOVER_WITHIN_S;
    let r = passing_trial(name, target, &label, |one_kill| TrialConfig {
        fault,
        delay_s: DELAY_S,
        duration_s: 6.0 + every_s * f64::from(faults - 1),
        faults,
        fault_every_s: every_s,
        ..one_kill
    });
    assert_eq!(
        r.fault_at_s.len(),
        faults as usize,
        "every fault was injected"
    );
    r
}

#[test]
fn killed_controller_hands_over_to_the_failsafe_and_tracking_recovers() {
    let r = trial("killctl", Target::Controller, Fault::Kill, 1);
    // The failsafe takes over once the command timeout has passed, not before, not much later.
    let bound = COMMAND_TIMEOUT_S + 2.0 * PERIOD_S;
    assert!(
        r.failsafe_after_s.iter().all(|&t| t <= bound),
        "{:?}",
        r.failsafe_after_s
    );
    // Back under 10 cm within 2 s of the restart.
    assert!(
        r.recovered_after_s.len() == 1 && r.recovered_after_s[0] <= 2.0,
        "{:?}",
        r.recovered_after_s
    );
}

#[test]
fn frozen_controller_is_a_dead_one_until_it_thaws() {
    let r = trial("stopctl", Target::Controller, Fault::Stop, 1);
    assert_eq!(r.restarts_ok, 1);
}

#[test]
fn killed_plant_silences_the_controller_and_the_flight_restarts_cleanly() {
    let r = trial("killplant", Target::Plant, Fault::Kill, 1);
    assert_eq!(r.samples_unaccounted, 0);
}

#[test]
fn frozen_plant_flies_its_stall_on_the_failsafe_reports_it_and_tracks_again() {
    // A hold of one second, four command timeouts: the failsafe must fly most of it.
    let r = passing_trial("stallplant", Target::Plant, "plant Stop x1", |one_kill| {
        TrialConfig {
            fault: Fault::Stop,
            delay_s: 1.0,
            fault_every_s: 2.0,
            ..one_kill
        }
    });
    let bound = COMMAND_TIMEOUT_S + 2.0 * PERIOD_S + 0.01;
    assert!(
        r.failsafe_after_s.len() == 1 && r.failsafe_after_s[0] <= bound,
        "{:?}",
        r.failsafe_after_s
    );
}

#[test]
fn killed_monitor_leaves_a_valid_csv_and_a_new_one_attaches() {
    trial("killmon", Target::Monitor, Fault::Kill, 1);
}

#[test]
fn killed_worker_does_not_change_the_pso_result() {
    trial("killworker", Target::Worker, Fault::Kill, 1);
}

#[test]
fn five_controller_kills_in_a_row() {
    let r = trial("five_ctl", Target::Controller, Fault::Kill, 5);
    assert_eq!(r.recovered_after_s.len(), 5);
}

#[test]
fn five_plant_kills_in_a_row() {
    trial("five_plant", Target::Plant, Fault::Kill, 5);
}

#[test]
fn five_monitor_kills_in_a_row() {
    trial("five_mon", Target::Monitor, Fault::Kill, 5);
}

#[test]
fn five_worker_kills_in_a_row() {
    trial("five_worker", Target::Worker, Fault::Kill, 5);
}

/// A state as a plant publishes it: hovering at the origin at `tick`.
fn state_at(run_id: u64, tick: u64) -> StateSample {
    let mut s = StateSample::default();
    s.header.seq = tick;
    s.header.run_id = run_id;
    s.header.tick = tick;
    s.header.dt_s = PERIOD_S;
    s.header.sim_time_s = tick as f64 * PERIOD_S;
    s.header.publish_stamp_ns = rt::now_ns();
    s.body.attitude = [1.0, 0.0, 0.0, 0.0];
    s
}

/// Waits (on the inbox's event, up to `timeout`) for the first sample `accept` takes.
fn next_command(
    inbox: &bus::Inbox<CommandSample>,
    timeout: Duration,
    mut accept: impl FnMut(&CommandSample) -> bool,
) -> Option<CommandSample> {
    let deadline = rt::now_ns() + timeout.as_nanos() as u64;
    loop {
        while let Some(c) = inbox.take().unwrap() {
            if accept(&c) {
                return Some(c);
            }
        }
        if rt::now_ns() > deadline {
            return None;
        }
        inbox.wait_readable(deadline).unwrap();
    }
}

/// Polls `ready` (a count iceoryx2 keeps without an event) until it holds or 20 s pass.
fn await_condition(what: &str, mut ready: impl FnMut() -> bool) {
    let deadline = rt::now_ns() + 20_000_000_000;
    while !ready() {
        assert!(rt::now_ns() < deadline, "{what} after 20 s");
        rt::sleep_until_ns(rt::now_ns() + 1_000_000);
    }
}

#[test]
fn the_controller_refuses_a_non_finite_state_and_says_so() {
    let domain = unique_domain("nanstate");
    let dir = tempfile::tempdir().unwrap();
    let log_path = dir.path().join("controller.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let mut p = Processes::default();
    p.spawn("controller", controller_on(&domain).stderr(log));
    let d = Domain::new(&domain).unwrap();
    let bus = Bus::open(&d, "plant").unwrap();
    let states = bus.outbox::<StateSample>().unwrap();
    let commands = bus.inbox::<CommandSample>(Depth::Every).unwrap();
    await_condition("the controller subscribes", || {
        states.subscriber_count() >= 1 && commands.publisher_count() >= 1
    });

    let run = 7;
    let mut bad = state_at(run, 1);
    bad.body.position_m[1] = f64::NAN;
    states.send(&bad).unwrap();
    // Latest-value topic: the next state would replace the bad one unread, so it waits until
    // the controller has said it refuses it.
    let refused = || {
        std::fs::read_to_string(&log_path)
            .unwrap_or_default()
            .contains("non-finite")
    };
    await_condition("the controller says nothing of the NaN state", refused);
    states.send(&state_at(run, 2)).unwrap();
    // The finite state is answered, the bad one never was.
    let mut answered = Vec::new();
    let reply = next_command(&commands, Duration::from_secs(10), |c| {
        answered.push(c.header.state_tick);
        c.header.state_tick == 2
    });
    assert!(reply.is_some(), "the finite state got no command");
    assert!(
        !answered.contains(&1),
        "the NaN state was answered: {answered:?}"
    );
    assert!(reply.unwrap().is_finite());
}

#[test]
fn non_finite_commands_are_missing_ones_and_the_failsafe_takes_over() {
    let domain = unique_domain("nancmd");
    let mut p = Processes::default();
    p.spawn(
        "plant",
        std::process::Command::new(binary("plant"))
            .args(["--domain", &domain, "--duration", "3", "--no-idle-states"])
            .stdin(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let d = Domain::new(&domain).unwrap();
    // The test is the controller: it answers every state, with NaN from 1 s on.
    let bus = Bus::open(&d, "controller").unwrap();
    let states = bus.inbox::<StateSample>(Depth::Every).unwrap();
    let commands = bus.outbox::<CommandSample>().unwrap();
    let hover_n = scenario::Scenario::builtin("nominal")
        .unwrap()
        .vehicle
        .mass_kg
        * 9.81;
    const NAN_FROM_S: f64 = 1.0;
    let mut failsafe_at = None;
    let mut finite = true;
    let deadline = rt::now_ns() + 60_000_000_000;
    'flight: loop {
        assert!(rt::now_ns() < deadline, "the plant did not finish");
        states.wait_readable(rt::now_ns() + 100_000_000).unwrap();
        while let Some(s) = states.take().unwrap() {
            if s.is_end_of_run() {
                break 'flight;
            }
            finite &= s.is_finite();
            if s.header.mode == mode::FAILSAFE && failsafe_at.is_none() {
                failsafe_at = Some(s.header.mode_since_tick as f64 * s.header.dt_s);
            }
            let mut c = CommandSample::answering(&s);
            c.header.publish_stamp_ns = rt::now_ns();
            c.body.u = if s.header.sim_time_s < NAN_FROM_S {
                [hover_n, 0.0, 0.0, 0.0]
            } else {
                [f64::NAN, 0.0, 0.0, 0.0]
            };
            c.body.reference_position_m = s.body.position_m;
            c.body.attitude_setpoint = [1.0, 0.0, 0.0, 0.0];
            commands.send(&c).unwrap();
        }
    }
    p.wait("plant", Duration::from_secs(30));
    assert!(finite, "a NaN command reached the plant's state");
    let at = failsafe_at.expect("the failsafe took over");
    assert!(
        (NAN_FROM_S + COMMAND_TIMEOUT_S - PERIOD_S
            ..=NAN_FROM_S + COMMAND_TIMEOUT_S + 2.0 * PERIOD_S)
            .contains(&at),
        "failsafe at {at} s, NaN commands from {NAN_FROM_S} s"
    );
}

#[test]
fn every_file_of_a_domain_is_its_owners_alone() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let domain = unique_domain("owneronly");
    let d = Domain::new(&domain).unwrap();
    let bus = Bus::open(&d, "controller").unwrap();
    let _states = bus.inbox::<StateSample>(Depth::Latest).unwrap();
    let _commands = bus.outbox::<CommandSample>().unwrap();
    let files: Vec<PathBuf> = bus::cleanup::domain_files(&d);
    assert!(files.iter().any(|f| f.starts_with("/dev/shm")), "{files:?}");
    // SAFETY: reading our own user id.
    let uid = unsafe { libc::getuid() };
    let open: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let m = std::fs::metadata(f).ok()?;
            let bits = m.permissions().mode() & 0o777;
            (bits & 0o077 != 0 || m.uid() != uid).then(|| format!("{:o} {}", bits, f.display()))
        })
        .collect();
    assert!(open.is_empty(), "readable or writable by others: {open:#?}");
}

/// Bad settings stop `quadloop-chaos` before any trial: exit 2, the field named.
#[test]
fn the_chaos_runner_refuses_bad_settings_naming_the_field() {
    for (args, field) in [
        (&["--recover-within-s", "0"][..], "--recover-within-s"),
        (&["--recover-within-s", "nan"][..], "--recover-within-s"),
        (&["--recover-within-s", "1e308"][..], "--recover-within-s"),
        (
            &["--recover-within-s", "9", "--duration", "8"][..],
            "--recover-within-s",
        ),
        (&["--hold-ms", "500"][..], "--hold-ms"),
        (&["--duration", "1"][..], "--duration"),
    ] {
        let o = std::process::Command::new(binary("quadloop-chaos"))
            .args(args)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&format!("{field} must be")), "{args:?}: {err}");
        assert!(!err.contains("chaos: trial"), "{args:?}: {err}");
    }
}

/// The kinds of half-made service a kill at iceoryx2's service creation leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum HalfMade {
    /// A static configuration not written yet (0600).
    Unwritten,
    /// A dynamic segment not initialised yet (no owner read bit).
    Uninitialised,
}

/// The domain's half-made files of each kind, told by their modes alone.
fn half_made(domain: &str) -> Vec<(HalfMade, PathBuf)> {
    use std::os::unix::fs::PermissionsExt;
    quadloop_tests::leftovers(domain)
        .into_iter()
        .filter_map(|f| {
            let mode = std::fs::metadata(&f).ok()?.permissions().mode() & 0o777;
            let kind = match f.extension()?.to_str()? {
                "service" if mode == 0o600 => HalfMade::Unwritten,
                "dynamic" if mode & 0o400 == 0 => HalfMade::Uninitialised,
                _ => return None,
            };
            Some((kind, f))
        })
        .collect()
}

/// Whether every thread of `pid` is stopped (SIGSTOP taken).
fn all_threads_stopped(pid: u32) -> bool {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return false;
    };
    tasks.flatten().all(|t| {
        std::fs::read_to_string(t.path().join("stat")).is_ok_and(|stat| {
            stat.rsplit_once(')')
                .is_some_and(|(_, rest)| rest.trim_start().starts_with(['T', 't']))
        })
    })
}

/// A plant killed while iceoryx2 made one of its topics leaves the topic half made for good
/// (iceoryx2 #1584): its static configuration unwritten, or its dynamic segment uninitialised.
/// Plants are frozen at random moments of their start until each kind is seen; while the
/// creator is frozen, and so alive, its service is not taken; once it is killed, the service is
/// abandoned: the next plant started by hand on the domain removes an unwritten one itself, the
/// test an uninitialised one, and the next plant comes up (then says its controller is missing).
/// Before, the next plant retried the first kind for 51 s and failed `HangsInCreation`, and, as
/// root, waited on an empty segment of the second for ever.
#[test]
fn a_plant_killed_while_making_its_topics_does_not_hold_up_the_next() {
    use rand::{Rng, SeedableRng};
    use rustix::process::Signal;
    let domain = unique_domain("halfmade");
    let d = Domain::new(&domain).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let plant = |ready_timeout_s: &str, stderr: std::process::Stdio| {
        let mut c = std::process::Command::new(binary("plant"));
        c.args(["--domain", &domain, "--ready-timeout", ready_timeout_s])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(stderr);
        c
    };
    let mut wanted = vec![HalfMade::Unwritten, HalfMade::Uninitialised];
    let (mut starts, mut freezes) = (0, 0);
    let deadline = rt::now_ns() + 120_000_000_000;
    while !wanted.is_empty() {
        assert!(
            rt::now_ns() < deadline,
            "{freezes} freezes over {starts} plant starts in 120 s never caught {wanted:?}"
        );
        starts += 1;
        let mut first =
            supervisor::Proc::spawn("plant", &mut plant("5", std::process::Stdio::null())).unwrap();
        let started = rt::now_ns();
        // Its start is stepped through: frozen at a random moment, looked at, thawed. The
        // moments are the fault drawn, not waits for anything.
        while rt::now_ns() < started + 300_000_000 {
            std::thread::sleep(Duration::from_micros(rng.random_range(0..200)));
            first.signal(Signal::STOP);
            let frozen_by = rt::now_ns() + 5_000_000_000;
            while !all_threads_stopped(first.pid()) {
                assert!(rt::now_ns() < frozen_by, "the plant did not stop in 5 s");
                std::hint::spin_loop();
            }
            freezes += 1;
            let seen = half_made(&domain);
            let Some(&(kind, _)) = seen.iter().find(|(k, _)| wanted.contains(k)) else {
                first.signal(Signal::CONT);
                continue;
            };
            assert_eq!(
                bus::half_made::remove_abandoned(&d).unwrap(),
                0,
                "a frozen creator's {kind:?} service was taken: {seen:?}"
            );
            assert_eq!(half_made(&domain), seen, "while its creator is frozen");
            first.signal(Signal::KILL);
            first.reap().unwrap();
            if kind == HalfMade::Uninitialised {
                // iceoryx2's own clean-up of the dead node, in the next plant's node creation,
                // removes such a service unless the segment is empty and the opener root (then it
                // waits for ever): the healing is shown here, whatever the segment's size.
                let healed = bus::half_made::remove_abandoned(&d).unwrap();
                let now = half_made(&domain);
                assert!(
                    healed >= 1 && seen.iter().all(|f| !now.contains(f)),
                    "healed {healed}, left {now:?} of {seen:?}"
                );
            }
            let mut p = Processes::default();
            p.spawn("next plant", &mut plant("1", std::process::Stdio::piped()));
            let o = p.output("next plant", Duration::from_secs(30));
            let err = String::from_utf8_lossy(&o.stderr);
            let left = format!("start {starts} left {seen:?}");
            assert_eq!(o.status.code(), Some(1), "{left}: {err}");
            assert!(
                err.contains("not ready after") && err.contains("is the controller running"),
                "{left}: {err}"
            );
            let now = half_made(&domain);
            assert!(
                seen.iter().all(|f| !now.contains(f)),
                "{left}: still {now:?}"
            );
            wanted.retain(|&k| k != kind);
            break;
        }
        first.reap().unwrap();
        bus::cleanup::remove_leftovers(&d).unwrap();
    }
}
