//! PSO across evaluators: threads, worker processes (one killed mid-run) and the pipeline
//! processes all give the same result for a seed; tuned gains reach a flying controller.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::time::Duration;

use bus::payload::GainsSample;
use bus::{Bus, CommandSample, Depth, Domain, StateSample};
use quadloop_tests::{
    Processes, launch, leftovers, pids_with, processes_on, stderr, tuner, unique_domain,
};

const TIMEOUT: Duration = Duration::from_secs(120);

/// `pso.json`'s result and the convergence file of a run directory.
fn result(dir: &Path) -> (serde_json::Value, String) {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pso.json")).unwrap()).unwrap();
    (
        json["result"].clone(),
        std::fs::read_to_string(dir.join("convergence.csv")).unwrap(),
    )
}

fn pso(p: &mut Processes, name: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "pso",
        "--particles",
        "8",
        "--iterations",
        "6",
        "--seed",
        "11",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    p.spawn(name, &mut tuner(&args));
    p.output(name, TIMEOUT)
}

#[test]
fn workers_give_the_in_process_result_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("workers");
    let mut p = Processes::default();
    let o = pso(&mut p, "threads", &dir.path().join("threads"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pso(
        &mut p,
        "workers",
        &dir.path().join("workers"),
        &["--workers", "2", "--domain", &domain],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        result(&dir.path().join("threads")),
        result(&dir.path().join("workers"))
    );
    // Gains written by the tuner load back.
    let gains = std::fs::read_to_string(dir.path().join("workers/gains.toml")).unwrap();
    controller::Gains::from_toml(&gains, "gains.toml").unwrap();
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}

/// Reads the stderr of the `tuner` in `p` to its end; once a line says `iteration {at}/`, checks
/// that `workers` worker processes run for it on `domain` and hands the first one's pid to
/// `disturb`. Returns the tuner's exit status and its lines, once it ended and that worker was
/// continued (in case `disturb` froze it). Fails if the run never reached iteration `at`.
fn disturb_at_iteration(
    p: &mut Processes,
    domain: &str,
    at: u32,
    workers: usize,
    disturb: impl FnOnce(u32),
) -> (std::process::ExitStatus, Vec<String>) {
    let mark = format!("iteration {at}/");
    let mut lines = Vec::new();
    let mut disturb = Some(disturb);
    let mut victim = None;
    for line in BufReader::new(p.stderr("tuner")).lines() {
        let line = line.unwrap();
        if victim.is_none() && line.contains(&mark) {
            let found = pids_with(&["worker", domain]);
            assert_eq!(found.len(), workers, "workers running: {found:?}");
            (disturb.take().expect("once"))(found[0]);
            victim = Some(found[0]);
        }
        lines.push(line);
    }
    let status = p.wait("tuner", TIMEOUT);
    if let Some(v) = victim {
        // SAFETY: signalling a process this test started (through the tuner); it may be gone.
        unsafe { libc::kill(v as i32, libc::SIGCONT) };
    }
    assert!(
        victim.is_some(),
        "the run never reached iteration {at}: {}",
        lines.join("\n")
    );
    (status, lines)
}

/// `tuner pso` with `args` twice: undisturbed into `dir/reference`, then with two workers on
/// `domain` into `dir/disturbed`, sending `signal` to one of the workers once its log says
/// `iteration {at}/` (and SIGCONT once it ended, in case `signal` froze it).
struct Disturbed {
    reference: PathBuf,
    disturbed: PathBuf,
    status: std::process::ExitStatus,
    said: String,
    lines: Vec<String>,
}

fn disturb_a_worker(dir: &Path, domain: &str, args: &[&str], at: u32, signal: i32) -> Disturbed {
    let mut p = Processes::default();
    let reference = dir.join("reference");
    let mut undisturbed: Vec<&str> = args.to_vec();
    undisturbed.extend(["--out", reference.to_str().unwrap()]);
    p.spawn("reference", &mut tuner(&undisturbed));
    assert!(p.output("reference", TIMEOUT).status.success());

    let disturbed = dir.join("disturbed");
    let mut with_workers: Vec<&str> = args.to_vec();
    with_workers.extend([
        "--workers",
        "2",
        "--domain",
        domain,
        "--out",
        disturbed.to_str().unwrap(),
    ]);
    let mut group = Processes::default();
    group.spawn("tuner", &mut tuner(&with_workers));
    let (status, lines) = disturb_at_iteration(&mut group, domain, at, 2, |worker| {
        // SAFETY: signalling a process this test started (through the tuner).
        assert_eq!(unsafe { libc::kill(worker as i32, signal) }, 0);
    });
    let said = lines.join("\n");
    Disturbed {
        reference,
        disturbed,
        status,
        said,
        lines,
    }
}

#[test]
fn a_worker_killed_mid_run_costs_only_time() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("killworker");
    let args = [
        "pso",
        "--particles",
        "8",
        "--iterations",
        "12",
        "--seed",
        "5",
        "--worker-timeout",
        "2",
    ];
    // Mid-run: once the third iteration is done, SIGKILL one of the two workers.
    let d = disturb_a_worker(dir.path(), &domain, &args, 3, libc::SIGKILL);
    assert!(d.status.success(), "{}", d.said);
    assert!(
        d.lines.iter().any(|l| l.contains("were sent again")),
        "{}",
        d.said
    );
    assert_eq!(
        result(&d.reference),
        result(&d.disturbed),
        "the same seed gives the same result"
    );
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}

#[test]
fn the_pipeline_route_gives_the_in_process_fitness() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("psopipeline");
    let mut p = Processes::default();
    let small = [
        "--particles",
        "3",
        "--iterations",
        "2",
        "--scenario",
        "disturbance",
    ];
    let threads = dir.path().join("threads");
    let mut a = vec!["pso", "--seed", "2", "--out", threads.to_str().unwrap()];
    a.extend(small);
    p.spawn("threads", &mut tuner(&a));
    assert!(p.output("threads", TIMEOUT).status.success());
    let pipeline = dir.path().join("pipeline");
    let mut b = vec![
        "pso",
        "--seed",
        "2",
        "--via",
        "pipeline",
        "--domain",
        &domain,
        "--out",
        pipeline.to_str().unwrap(),
    ];
    b.extend(small);
    p.spawn("pipeline", &mut tuner(&b));
    let o = p.output("pipeline", TIMEOUT);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(result(&threads), result(&pipeline));
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}

/// Issue 10, item 8: a pipeline episode whose states were lost on the bus is an error, not a
/// score of the part that arrived. The tuner is stopped (SIGSTOP) for 150 ms at a time, longer
/// than a lockstep episode takes to fly (5000 states at tens of µs each), so the plant flies on
/// and overflows the tuner's 2048-state inbox; resumed, the tuner finds the gap.
#[test]
fn a_pipeline_episode_with_states_lost_on_the_bus_is_not_scored() {
    use rustix::process::{Pid, Signal, kill_process};
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("psogap");
    let mut p = Processes::default();
    let out = dir.path().join("pipeline");
    let pid = p.spawn(
        "pipeline",
        &mut tuner(&[
            "pso",
            "--seed",
            "3",
            "--via",
            "pipeline",
            "--domain",
            &domain,
            "--particles",
            "3",
            "--iterations",
            "200",
            "--out",
            out.to_str().unwrap(),
        ]),
    );
    let pid = Pid::from_raw(pid as i32).unwrap();
    let exited = || {
        std::fs::read_to_string(format!("/proc/{}/stat", pid.as_raw_nonzero())).map_or(
            true,
            |stat| {
                stat.rsplit(')')
                    .next()
                    .is_some_and(|rest| rest.trim_start().starts_with('Z'))
            },
        )
    };
    // The fault's own timing, not a wait for something to happen: up to 200 stops.
    for _ in 0..200 {
        if exited() {
            break;
        }
        let _ = kill_process(pid, Signal::STOP);
        std::thread::sleep(Duration::from_millis(150));
        let _ = kill_process(pid, Signal::CONT);
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = p.output("pipeline", TIMEOUT);
    let err = stderr(&o);
    assert!(!o.status.success(), "a gap must fail the run: {err}");
    assert!(err.contains("lost on the bus; not scored"), "{err}");
    assert!(
        !out.join("pso.json").exists(),
        "no result is written for a failed run"
    );
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}

/// Waits on the bus for a command satisfying `pred`.
fn await_command(
    commands: &bus::Inbox<CommandSample>,
    within: Duration,
    mut pred: impl FnMut(&CommandSample) -> bool,
) -> Option<CommandSample> {
    let deadline = rt::now_ns() + within.as_nanos() as u64;
    while rt::now_ns() < deadline {
        while let Some(c) = commands.take().unwrap() {
            if pred(&c) {
                return Some(c);
            }
        }
        commands.wait_readable(deadline).unwrap();
    }
    None
}

#[test]
fn tuned_gains_reach_a_flying_controller_and_bad_gains_never_do() {
    let dir = tempfile::tempdir().unwrap();
    let domain_name = unique_domain("livegains");
    let domain = Domain::new(&domain_name).unwrap();
    let out = dir.path().join("flight");
    let mut p = Processes::default();
    p.spawn(
        "launch",
        &mut launch(&[
            "--domain",
            &domain_name,
            "--duration",
            "8",
            "--out",
            out.to_str().unwrap(),
        ]),
    );
    let mut launch_log = BufReader::new(p.stderr("launch")).lines();
    // The script refuses a domain with live nodes: join the bus only once it has started flying.
    let started = launch_log
        .by_ref()
        .map_while(Result::ok)
        .any(|l| l.starts_with("launch: astsmc on nominal"));
    assert!(started, "the launch did not start");
    std::thread::spawn(move || launch_log.for_each(drop));

    // Watch the flight from the bus: wait for the first state, then follow the commands.
    let bus = Bus::open(&domain, "test").unwrap();
    let states = bus.inbox::<StateSample>(Depth::Latest).unwrap();
    let deadline = rt::now_ns() + 60_000_000_000;
    while states.take().unwrap().is_none() {
        assert!(rt::now_ns() < deadline, "the flight never started");
        states.wait_readable(deadline).unwrap();
    }
    let commands = bus.inbox::<CommandSample>(Depth::Every).unwrap();

    p.spawn(
        "pso",
        &mut tuner(&[
            "pso",
            "--target",
            "position",
            "--particles",
            "3",
            "--iterations",
            "2",
            "--publish",
            "--domain",
            &domain_name,
            "--out",
            dir.path().join("pso").to_str().unwrap(),
        ]),
    );
    let o = p.output("pso", TIMEOUT);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let id: u64 = text
        .lines()
        .find_map(|l| {
            l.strip_prefix(&format!(
                "published the tuned gains to the controller on `{domain_name}` as gains "
            ))
        })
        .expect("the tuner says which gains it published")
        .trim()
        .parse()
        .unwrap();
    let mut seen = 0;
    let swapped = await_command(&commands, Duration::from_secs(5), |c| {
        seen += 1;
        c.header.gains_id == id
    });
    assert!(
        swapped.is_some(),
        "the controller never flew gains {id} ({seen} commands seen): {}",
        std::fs::read_to_string(out.join("controller.log")).unwrap_or_default()
    );

    // Out-of-bound gains are refused, and the controller keeps flying the tuned ones.
    let mut values = controller::Gains::load(controller::ControllerKind::Astsmc, None)
        .unwrap()
        .to_values();
    values[0] = f64::NAN;
    let gains = bus.outbox::<GainsSample>().unwrap();
    gains
        .send(&GainsSample {
            id: id + 1,
            controller: 0,
            reserved: 0,
            values,
        })
        .unwrap();
    let mut later = 0;
    let wrong = await_command(&commands, Duration::from_millis(500), |c| {
        later += 1;
        c.header.gains_id != id
    });
    assert!(
        wrong.is_none() && later > 100,
        "commands after the bad gains: {later}, one with other gains: {wrong:?}"
    );
    drop((gains, commands, states, bus));

    assert!(p.wait("launch", TIMEOUT).success());
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        log.contains(&format!("flying gains {id} from the gains topic")),
        "{log}"
    );
    assert!(
        log.contains(&format!("rejected gains {}", id + 1)) && log.contains("must be finite"),
        "{log}"
    );
    assert_eq!(processes_on(&domain_name), Vec::<String>::new());
}

/// SIGTERM (the pipeline route) or SIGINT (worker processes) to `tuner pso` mid-run: it ends at
/// its next swarm, stops its processes, removes its domain's files and exits 130 saying so.
/// Before, SIGTERM killed it (143) and both left the domain's `global_mgmt` file behind.
#[test]
fn a_stopped_tuning_leaves_nothing_and_exits_130() {
    for (route, signal) in [
        (&["--via", "pipeline"][..], libc::SIGTERM),
        (&["--workers", "2"][..], libc::SIGINT),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let domain = unique_domain("stoptuning");
        let out = dir.path().join("pso");
        let mut args = vec![
            "pso",
            "--particles",
            "6",
            "--iterations",
            "500",
            "--domain",
            &domain,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(route);
        let mut p = Processes::default();
        let pid = p.spawn("tuner", &mut tuner(&args));
        let mut lines = Vec::new();
        let mut sent = false;
        for line in BufReader::new(p.stderr("tuner")).lines() {
            let line = line.unwrap();
            if !sent && line.contains("iteration 2/") {
                // SAFETY: signalling a process this test started.
                assert_eq!(unsafe { libc::kill(pid as i32, signal) }, 0);
                sent = true;
            }
            lines.push(line);
        }
        let status = p.wait("tuner", TIMEOUT);
        let said = lines.join("\n");
        assert!(sent, "{route:?}: never reached iteration 2: {said}");
        assert_eq!(status.code(), Some(130), "{route:?}: {said}");
        assert!(
            said.contains("stopped by a signal before the tuning's end"),
            "{route:?}: {said}"
        );
        assert!(!out.join("pso.json").exists(), "{route:?}");
        assert_eq!(processes_on(&domain), Vec::<String>::new(), "{route:?}");
        assert_eq!(
            leftovers(&domain),
            Vec::<std::path::PathBuf>::new(),
            "{route:?}"
        );
    }
}

/// A swarm waiting on its only worker, frozen (SIGSTOP), ends on one SIGINT: the wait looks at
/// the stop, and the tuner leaves through its teardown (the frozen worker killed after its grace
/// period), exit 130, nothing left. Before, the swarm resent to that worker for ever.
#[test]
fn a_tuning_stuck_on_a_frozen_worker_stops_on_one_signal() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("stuckswarm");
    let out = dir.path().join("pso");
    let args = [
        "pso",
        "--particles",
        "6",
        "--iterations",
        "500",
        "--workers",
        "1",
        "--worker-timeout",
        "1",
        "--domain",
        &domain,
        "--out",
        out.to_str().unwrap(),
    ];
    let mut p = Processes::default();
    let pid = p.spawn("tuner", &mut tuner(&args));
    let (status, lines) = disturb_at_iteration(&mut p, &domain, 2, 1, |worker| {
        // SAFETY: signalling processes this test started (the worker through the tuner).
        unsafe {
            assert_eq!(libc::kill(worker as i32, libc::SIGSTOP), 0);
            assert_eq!(libc::kill(pid as i32, libc::SIGINT), 0);
        }
    });
    let said = lines.join("\n");
    assert_eq!(status.code(), Some(130), "{status:?}: {said}");
    // The signal is acknowledged at once, with what a second one would do.
    assert!(
        said.contains("tuner: stopping: its processes are being stopped")
            && said.contains("stopped by a signal before the tuning's end"),
        "{said}"
    );
    assert!(!out.join("pso.json").exists());
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}

/// A worker frozen (SIGSTOP) for the rest of the run: once a candidate sent to it times out, it
/// gets none while the other answers, so only what it held is sent again, not its share of
/// every later swarm (which waited out the timeout each time: a hostile tester's 150-iteration
/// run did not finish in 120 s). The result is the undisturbed one.
#[test]
fn a_frozen_worker_is_left_out_until_it_answers() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("frozenworker");
    let particles = 8;
    let args = [
        "pso",
        "--particles",
        "8",
        "--iterations",
        "12",
        "--seed",
        "5",
        "--worker-timeout",
        "1",
    ];
    let d = disturb_a_worker(dir.path(), &domain, &args, 2, libc::SIGSTOP);
    let said = &d.said;
    assert!(d.status.success(), "{said}");
    let resent: u64 = d
        .lines
        .iter()
        .find_map(|l| {
            l.strip_prefix("pso: ")?
                .split(" candidates were sent again")
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("nothing was sent again: {said}"));
    assert!(
        (1..=particles).contains(&resent),
        "{resent} candidates sent again for a worker frozen over 10 swarms of {particles}: {said}"
    );
    assert_eq!(
        result(&d.reference),
        result(&d.disturbed),
        "the same result"
    );
    assert_eq!(processes_on(&domain), Vec::<String>::new());
    assert_eq!(leftovers(&domain), Vec::<std::path::PathBuf>::new());
}
