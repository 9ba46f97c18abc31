//! Trials on whole launches and tuner runs, disturbed from outside as a user (or a hostile
//! process of the same user) would: a second launch on the domain, the launcher killed or
//! interrupted twice, a launch beside a neighbour domain, a forger on the loop's topics, the
//! tuner killed under its workers or its pipeline. Judged on exit codes, `/proc`, the domain's
//! files and the run's `summary.json`.

use std::io;
use std::os::unix::fs::MetadataExt;

use super::*;
use crate::pids_with;

/// Every process a trial's launcher or tuner started must be gone this long after its parent
/// died (issue 10, item 4).
const ORPHAN_BOUND_NS: u64 = 1_000_000_000;
/// How long an orphan is watched for after the bound, to say how late it was.
const ORPHAN_WATCH_NS: u64 = 10_000_000_000;
/// From a launch's start to its exit, at most.
const LAUNCH_TIMEOUT_NS: u64 = 120_000_000_000;
/// The relaunch that shows a domain usable again flies this long, s.
const RELAUNCH_S: f64 = 2.0;
/// The launcher's exit code when interrupted.
const INTERRUPTED: i32 = 130;

/// The neighbour domain of `domain`: its name starts with `domain`'s.
pub(crate) fn neighbour_of(domain: &str) -> String {
    format!("{domain}_2")
}

/// A `quadloop launch` of the trial: its output directory `<dir>/run`, its stdout and stderr in
/// `<dir>/launch.out` and `<dir>/launch.err`.
struct Launch {
    proc: supervisor::Proc,
    dir: PathBuf,
}

impl Launch {
    fn start(domain: &str, dir: &Path, duration_s: f64) -> io::Result<Launch> {
        std::fs::create_dir_all(dir)?;
        let plant = binary("plant");
        let bin_dir = plant.parent().expect("a directory");
        let mut c = Command::new(binary("quadloop"));
        c.args(["launch", "--domain", domain, "--duration"])
            .arg(duration_s.to_string())
            .arg("--out")
            .arg(dir.join("run"))
            .arg("--bin-dir")
            .arg(bin_dir)
            .stdin(Stdio::null())
            .stdout(File::create(dir.join("launch.out"))?)
            .stderr(File::create(dir.join("launch.err"))?);
        let proc = supervisor::Proc::spawn("launch", &mut c).map_err(io::Error::other)?;
        Ok(Launch {
            proc,
            dir: dir.to_path_buf(),
        })
    }

    /// Waits for the launch to exit; `None` if it is still running after `timeout_ns` (it is
    /// stopped when dropped).
    fn finish(&mut self, timeout_ns: u64) -> io::Result<Option<supervisor::Exit>> {
        let waited = self
            .proc
            .wait(rt::now_ns() + timeout_ns, None)
            .map_err(io::Error::other)?;
        Ok((waited == supervisor::Waited::Exited)
            .then(|| self.proc.exit())
            .flatten())
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(self.dir.join("launch.err")).unwrap_or_default()
    }

    fn summary(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(self.dir.join("run/summary.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// An exit code for the tables: the code, or `sig N`, or `running` when it did not exit.
fn code_of(exit: Option<supervisor::Exit>) -> String {
    match exit {
        Some(e) => match (e.code(), e.signal()) {
            (Some(c), _) => c.to_string(),
            (_, Some(s)) => format!("sig {s}"),
            _ => "?".into(),
        },
        None => "running".into(),
    }
}

fn exit_code(exit: Option<supervisor::Exit>) -> Option<i32> {
    exit.and_then(|e| e.code())
}

/// The kinds of the monitor's reasons in a run's summary.
fn reasons(summary: Option<&serde_json::Value>) -> Vec<String> {
    summary
        .and_then(|s| s["reasons"].as_array().cloned())
        .unwrap_or_default()
        .iter()
        .filter_map(|r| r["kind"].as_str().map(str::to_string))
        .collect()
}

/// Waits until `parent`'s flight on `domain` has flown `sim_time_s` (states read off the bus by
/// an observer that leaves the bus again before returning); the newest state, or `None` if
/// `parent` exited first or it took longer than a minute.
fn await_flight(
    parent: &mut supervisor::Proc,
    domain: &str,
    sim_time_s: f64,
) -> io::Result<Option<StateSample>> {
    Ok(observe_flight(parent, domain, sim_time_s)?.map(|(state, _observer)| state))
}

/// A subscriber of a flight's states, on the flight's bus (the port dropped before the node).
struct Observer {
    _states: bus::Inbox<StateSample>,
    _bus: Bus,
}

/// [`await_flight`], the observer kept: its node's files stay until it is dropped (when it
/// leaves, the flight's publishers remove its connections a moment later).
fn observe_flight(
    parent: &mut supervisor::Proc,
    domain: &str,
    sim_time_s: f64,
) -> io::Result<Option<(StateSample, Observer)>> {
    let d = Domain::new(domain).map_err(io::Error::other)?;
    let deadline = rt::now_ns() + 60_000_000_000;
    let parent_alive = |p: &mut supervisor::Proc| -> io::Result<bool> {
        p.wait(0, None).map_err(io::Error::other)?;
        Ok(p.exit().is_none())
    };
    // The observer joins once the plant is on the bus (before, it could be first on the topics).
    loop {
        if !parent_alive(parent)? || rt::now_ns() > deadline {
            return Ok(None);
        }
        let alive = bus::cleanup::alive_node_names(&d).map_err(io::Error::other)?;
        if alive.iter().any(|n| n == "plant") {
            break;
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
    let bus = Bus::open(&d, "chaos").map_err(io::Error::other)?;
    let states = bus
        .polled_inbox::<StateSample>(Depth::Latest)
        .map_err(io::Error::other)?;
    loop {
        if !parent_alive(parent)? || rt::now_ns() > deadline {
            return Ok(None);
        }
        if let Some(s) = states.take().map_err(io::Error::other)?
            && s.header.sim_time_s >= sim_time_s
        {
            return Ok(Some((
                s,
                Observer {
                    _states: states,
                    _bus: bus,
                },
            )));
        }
        rt::sleep_until_ns(rt::now_ns() + 2_000_000);
    }
}

/// Pids of the processes called one of `names` (their `comm`) with `--domain domain`.
fn pids_on(domain: &str, names: &[&str]) -> Vec<u32> {
    pids_with(&["--domain", domain])
        .into_iter()
        .filter(|pid| {
            std::fs::read_to_string(format!("/proc/{pid}/comm"))
                .is_ok_and(|c| names.contains(&c.trim()))
        })
        .collect()
}

/// Whether `pid` has exited: no `/proc` entry, or a zombie awaiting its (new) parent's reaping.
fn gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // The state follows the command name, which is in parentheses and may hold spaces.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X'])),
    }
}

/// Polls `/proc` until every pid of `pids` is gone or [`ORPHAN_WATCH_NS`] passed since `since_ns`;
/// the time from `since_ns` to the last one gone (`None`: some never went).
fn await_gone(pids: &[u32], since_ns: u64) -> Option<u64> {
    loop {
        let now = rt::now_ns();
        if pids.iter().all(|&p| gone(p)) {
            return Some(now - since_ns);
        }
        if now > since_ns + ORPHAN_WATCH_NS {
            return None;
        }
        rt::sleep_until_ns(now + 1_000_000);
    }
}

fn check(result: &mut TrialResult, name: &'static str, ok: bool, detail: String) {
    result.checks.push(Check::judged(name, ok, detail));
}

/// The orphans check: every one of `pids` (there must be `expected`) gone within 1 s.
fn check_orphans(
    result: &mut TrialResult,
    pids: &[u32],
    expected: usize,
    since_ns: u64,
    what: &str,
) {
    let took = await_gone(pids, since_ns);
    if let Some(ns) = took {
        result
            .figures
            .push(("orphans_gone_ms".into(), ns as f64 * 1e-6));
    }
    check(
        result,
        "no orphans: every child gone within 1 s",
        pids.len() == expected && took.is_some_and(|ns| ns <= ORPHAN_BOUND_NS),
        format!(
            "{} of {expected} {what} found; {}",
            pids.len(),
            match took {
                Some(ns) => format!("all gone {:.1} ms after the kill", ns as f64 * 1e-6),
                None => format!(
                    "still running after 10 s: {:?}",
                    pids.iter().filter(|&&p| !gone(p)).collect::<Vec<_>>()
                ),
            }
        ),
    );
}

/// A short launch on `domain` flies cleanly (exit 0) and leaves none of its files: the domain
/// is usable again after the fault.
fn relaunch(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let mut again = Launch::start(&config.domain, &config.dir.join("relaunch"), RELAUNCH_S)?;
    let exit = again.finish(LAUNCH_TIMEOUT_NS)?;
    let left = bus::cleanup::domain_files(&Domain::new(&config.domain).map_err(io::Error::other)?);
    check(
        result,
        "a relaunch flies and cleans the domain",
        exit_code(exit) == Some(0) && left.is_empty(),
        format!(
            "relaunch exit {}, {} files of the domain after it{}",
            code_of(exit),
            left.len(),
            if exit_code(exit) == Some(0) {
                String::new()
            } else {
                format!(": {}", again.stderr().trim())
            }
        ),
    );
    Ok(())
}

/// A launch fault: [`Target::DoubleLaunch`], [`Target::LauncherKill`],
/// [`Target::LauncherInterrupt`], [`Target::Neighbour`], [`Target::ForgedEndOfRun`] or
/// [`Target::SecondPublisher`].
pub(super) fn launcher_trial(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    match config.target {
        Target::DoubleLaunch => double_launch(config, result),
        Target::LauncherKill => launcher_kill(config, result),
        Target::LauncherInterrupt => launcher_interrupt(config, result),
        Target::Neighbour => neighbour(config, result),
        Target::ForgedEndOfRun | Target::SecondPublisher => forger(config, result),
        t => unreachable!("{} is not a launch fault", t.name()),
    }
}

/// Two launches on one domain, `stagger_s` apart: exactly one flies (exit 0) and the other
/// exits 2 naming the flying one's pid.
fn double_launch(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    let first = Launch::start(d, &config.dir.join("first"), config.duration_s)?;
    rt::sleep_until_ns(rt::now_ns() + (config.stagger_s * 1e9) as u64);
    let second = Launch::start(d, &config.dir.join("second"), config.duration_s)?;
    result
        .figures
        .push(("stagger_ms".into(), config.stagger_s * 1e3));
    // Both waited on at once, so that each is reaped (and its wall time taken) as it exits.
    let mut launches = [first, second];
    let deadline = rt::now_ns() + LAUNCH_TIMEOUT_NS;
    let mut procs: Vec<&mut supervisor::Proc> = launches.iter_mut().map(|l| &mut l.proc).collect();
    while procs.iter().any(|p| p.exit().is_none()) && rt::now_ns() < deadline {
        for p in procs.iter_mut() {
            p.wait(rt::now_ns() + 5_000_000, None)
                .map_err(io::Error::other)?;
        }
    }
    let exits = [launches[0].proc.exit(), launches[1].proc.exit()];
    let [first, second] = &launches;
    let flew: Vec<usize> = (0..2).filter(|&i| exit_code(exits[i]) == Some(0)).collect();
    let refused: Vec<usize> = (0..2).filter(|&i| exit_code(exits[i]) == Some(2)).collect();
    let named = match (flew.as_slice(), refused.as_slice()) {
        ([f], [r]) => {
            let says = launches[*r].stderr();
            let pid = launches[*f].proc.pid();
            if let Some(e) = exits[*r] {
                result
                    .figures
                    .push(("refused_after_ms".into(), e.wall_ns as f64 * 1e-6));
            }
            result.outcome = format!(
                "{} flew, {} refused",
                ["first", "second"][*f],
                ["first", "second"][*r]
            );
            says.contains(&format!("(pid {pid})"))
                .then_some(())
                .ok_or_else(|| format!("the refusal does not name pid {pid}: {}", says.trim()))
        }
        _ => {
            result.outcome = format!("exits {} and {}", code_of(exits[0]), code_of(exits[1]));
            Err(format!(
                "first: {}; second: {}",
                first.stderr().trim(),
                second.stderr().trim()
            ))
        }
    };
    check(
        result,
        "one flies, the other exits 2 naming its pid",
        named.is_ok(),
        named.err().unwrap_or_else(|| result.outcome.clone()),
    );
    Ok(())
}

/// The launcher SIGKILLed mid-flight: plant, controller and monitor gone within 1 s; the
/// domain's lock released, and the next launch cleans what the killed one left.
fn launcher_kill(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    let mut launch = Launch::start(d, &config.dir.join("killed"), config.duration_s)?;
    let Some(state) = await_flight(&mut launch.proc, d, config.first_fault_s)? else {
        check(result, "the flight started", false, launch.stderr());
        return Ok(());
    };
    result.fault_at_s.push(state.header.sim_time_s);
    let children = pids_on(d, &["plant", "controller", "monitor"]);
    launch.proc.signal(Signal::KILL);
    let killed_ns = rt::now_ns();
    check_orphans(
        result,
        &children,
        3,
        killed_ns,
        "plant, controller, monitor",
    );
    let exit = launch.finish(LAUNCH_TIMEOUT_NS)?;
    let left = bus::cleanup::domain_files(&Domain::new(d).map_err(io::Error::other)?);
    result
        .figures
        .push(("files_left_by_the_kill".into(), left.len() as f64));
    result.outcome = format!(
        "launcher {}, {} files left, cleaned by the next launch",
        code_of(exit),
        left.len()
    );
    relaunch(config, result)
}

/// Two SIGINTs 30 ms apart to the launcher mid-flight: it still tears down completely (exit 130,
/// no process, no file of the domain), and the domain takes the next launch.
fn launcher_interrupt(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    let mut launch = Launch::start(d, &config.dir.join("interrupted"), config.duration_s)?;
    let Some(state) = await_flight(&mut launch.proc, d, config.first_fault_s)? else {
        check(result, "the flight started", false, launch.stderr());
        return Ok(());
    };
    result.fault_at_s.push(state.header.sim_time_s);
    let children = pids_on(d, &["plant", "controller", "monitor"]);
    launch.proc.signal(Signal::INT);
    let first_ns = rt::now_ns();
    // The fault is two signals 30 ms apart, the second inside the teardown the first started.
    rt::sleep_until_ns(first_ns + 30_000_000);
    launch.proc.signal(Signal::INT);
    let exit = launch.finish(LAUNCH_TIMEOUT_NS)?;
    let teardown_ms = (rt::now_ns() - first_ns) as f64 * 1e-6;
    result.figures.push(("teardown_ms".into(), teardown_ms));
    // Right at the launcher's exit, before anyone else cleans: nothing of the flight is left.
    let alive: Vec<u32> = children.iter().copied().filter(|&p| !gone(p)).collect();
    let files = bus::cleanup::domain_files(&Domain::new(d).map_err(io::Error::other)?);
    result.outcome = format!("exit {}", code_of(exit));
    check(
        result,
        "the teardown completes: exit 130, no process, no file",
        exit_code(exit) == Some(INTERRUPTED)
            && children.len() == 3
            && alive.is_empty()
            && files.is_empty(),
        format!(
            "exit {} after {teardown_ms:.0} ms; {} of 3 children found, {alive:?} alive; {} files: {:?}",
            code_of(exit),
            children.len(),
            files.len(),
            files.iter().take(3).collect::<Vec<_>>()
        ),
    );
    relaunch(config, result)
}

/// Identity of a file: a file removed (or replaced by another of the same name) is touched.
fn inode(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// A launch on the domain while its neighbour `<domain>_2` flies: none of the neighbour's
/// files removed or replaced, its flight clean (exit 0), both launches clean.
fn neighbour(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    let n = neighbour_of(d);
    let nd = Domain::new(&n).map_err(io::Error::other)?;
    let mut flying = Launch::start(&n, &config.dir.join("neighbour"), config.duration_s)?;
    // The observer stays on the neighbour's bus until the comparison is made: its leaving would
    // change the neighbour's files (its connections are removed) without the launch's doing.
    let Some((state, observer)) = observe_flight(&mut flying.proc, &n, config.first_fault_s)?
    else {
        check(
            result,
            "the neighbour's flight started",
            false,
            flying.stderr(),
        );
        return Ok(());
    };
    result.fault_at_s.push(state.header.sim_time_s);
    let before: Vec<(PathBuf, Option<(u64, u64)>)> = bus::cleanup::domain_files(&nd)
        .into_iter()
        .map(|f| {
            let id = inode(&f);
            (f, id)
        })
        .collect();
    let mut launch = Launch::start(d, &config.dir.join("launch"), RELAUNCH_S)?;
    let exit = launch.finish(LAUNCH_TIMEOUT_NS)?;
    flying.proc.wait(0, None).map_err(io::Error::other)?;
    let overlapped = flying.proc.exit().is_none();
    let touched: Vec<&PathBuf> = before
        .iter()
        .filter(|(f, id)| inode(f) != *id)
        .map(|(f, _)| f)
        .collect();
    drop(observer);
    result
        .figures
        .push(("neighbour_files".into(), before.len() as f64));
    result
        .figures
        .push(("neighbour_files_touched".into(), touched.len() as f64));
    check(
        result,
        "the launch flies cleanly beside its neighbour",
        exit_code(exit) == Some(0) && overlapped,
        format!(
            "exit {}; {}",
            code_of(exit),
            if overlapped {
                "the neighbour flew throughout".to_string()
            } else {
                format!("the neighbour had ended: {}", flying.stderr().trim())
            }
        ),
    );
    check(
        result,
        "none of the neighbour's files touched",
        !before.is_empty() && touched.is_empty(),
        format!(
            "{} of {} files removed or replaced: {touched:?}",
            touched.len(),
            before.len()
        ),
    );
    let flown = flying.finish(LAUNCH_TIMEOUT_NS)?;
    let summary = flying.summary();
    let verdict = summary
        .as_ref()
        .and_then(|s| s["verdict"].as_str().map(str::to_string))
        .unwrap_or_default();
    let error_m = summary
        .as_ref()
        .and_then(|s| s["final_position_error_m"].as_f64())
        .unwrap_or(f64::INFINITY);
    result.outcome = format!(
        "launch exit {}, neighbour exit {} ({verdict})",
        code_of(exit),
        code_of(flown)
    );
    let left = bus::cleanup::domain_files(&nd);
    let procs = processes_on(&n);
    check(
        result,
        "the neighbour's flight is clean and leaves nothing",
        exit_code(flown) == Some(0)
            && verdict == "clean"
            && error_m < 0.05
            && left.is_empty()
            && procs.is_empty(),
        format!(
            "exit {}, verdict {verdict} {:?}, final error {error_m:.3} m; {} files, {} processes left",
            code_of(flown),
            reasons(summary.as_ref()),
            left.len(),
            procs.len()
        ),
    );
    Ok(())
}

/// How long the second publisher forges commands when it is admitted, s.
const FORGE_S: f64 = 0.5;

/// A forger (a node of this process) on the flight's state topic (an END_OF_RUN) or command
/// topic (commands of its own): it must be refused, or else the launch must exit non-zero.
fn forger(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    let mut launch = Launch::start(d, &config.dir.join("forged"), config.duration_s)?;
    let Some(state) = await_flight(&mut launch.proc, d, config.first_fault_s)? else {
        check(result, "the flight started", false, launch.stderr());
        return Ok(());
    };
    result.fault_at_s.push(state.header.sim_time_s);
    let domain = Domain::new(d).map_err(io::Error::other)?;
    let bus = Bus::open(&domain, "forger").map_err(io::Error::other)?;
    let attempt: Result<u64, bus::BusError> = if config.target == Target::ForgedEndOfRun {
        bus.outbox::<StateSample>().and_then(|states| {
            let mut forged = state;
            forged.header.seq += 1;
            forged.header.tick += 1;
            forged.header.flags |= bus::payload::state_flags::END_OF_RUN;
            forged.header.publish_stamp_ns = rt::now_ns();
            states.send(&forged).map(|_| 1)
        })
    } else {
        bus.outbox::<CommandSample>().and_then(|commands| {
            let states = bus.polled_inbox::<StateSample>(Depth::Latest)?;
            let until = rt::now_ns() + (FORGE_S * 1e9) as u64;
            let mut sent = 0;
            while rt::now_ns() < until {
                if let Some(s) = states.take()? {
                    // Motors off, for every state: a vehicle flown by these falls.
                    let mut c = CommandSample::answering(&s);
                    c.header.publish_stamp_ns = rt::now_ns();
                    c.body.reference_position_m = s.body.position_m;
                    c.body.attitude_setpoint = [1.0, 0.0, 0.0, 0.0];
                    commands.send(&c)?;
                    sent += 1;
                }
                rt::sleep_until_ns(rt::now_ns() + 500_000);
            }
            Ok(sent)
        })
    };
    drop(bus);
    let exit = launch.finish(LAUNCH_TIMEOUT_NS)?;
    let summary = launch.summary();
    let why = reasons(summary.as_ref());
    let (ok, detail) = match &attempt {
        Err(bus::BusError::TopicTaken { publishers, .. }) => {
            result.outcome = format!("refused; launch exit {}", code_of(exit));
            // Refused, the forger changed nothing: the flight is clean.
            (
                exit_code(exit) == Some(0),
                format!(
                    "refused ({publishers} publisher already); launch exit {} {why:?}",
                    code_of(exit)
                ),
            )
        }
        Err(e) => {
            result.outcome = "error".into();
            (false, format!("the forger failed otherwise: {e}"))
        }
        Ok(sent) => {
            result.outcome = format!("admitted, flagged: exit {} {why:?}", code_of(exit));
            (
                exit_code(exit).is_some_and(|c| c != 0),
                format!(
                    "{sent} forged samples admitted; launch exit {} {why:?}",
                    code_of(exit)
                ),
            )
        }
    };
    check(
        result,
        "the forger is refused, or the launch exits non-zero",
        ok,
        detail,
    );
    Ok(())
}

/// `tuner pso` (over two workers, or through the pipeline's plant and controller) SIGKILLed once
/// it is under way: every process it started gone within 1 s; the files its SIGKILLed node
/// left are the next user's to clean, and they can be.
pub(super) fn tuner_trial(config: &TrialConfig, result: &mut TrialResult) -> io::Result<()> {
    let d = &config.domain;
    std::fs::create_dir_all(&config.dir)?;
    let log_path = config.dir.join("tuner.log");
    let log = File::create(&log_path)?;
    let mut c = Command::new(binary("tuner"));
    c.args(["pso", "--domain", d, "--seed", "3", "--out"])
        .arg(config.dir.join("pso"))
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    let pipeline = config.target == Target::PipelineKill;
    if pipeline {
        c.args([
            "--via",
            "pipeline",
            "--particles",
            "4",
            "--iterations",
            "1000",
        ]);
    } else {
        c.args([
            "--workers",
            "2",
            "--particles",
            "6",
            "--iterations",
            "100000",
        ]);
    }
    let mut tuner = supervisor::Proc::spawn("tuner", &mut c).map_err(io::Error::other)?;
    let (children, names) = if pipeline {
        // Mid-episode: the pipeline's plant has flown a second of the candidate.
        if await_flight(&mut tuner, d, 1.0)?.is_none() {
            let log = std::fs::read_to_string(&log_path).unwrap_or_default();
            check(result, "the pipeline flies", false, log);
            return Ok(());
        }
        (pids_on(d, &["plant", "controller"]), "plant, controller")
    } else {
        // Under way: the tuner has logged iterations, so both workers evaluate.
        let deadline = rt::now_ns() + 60_000_000_000;
        loop {
            let log = std::fs::read_to_string(&log_path).unwrap_or_default();
            if log.matches("iteration ").count() >= 3 {
                break;
            }
            tuner.wait(0, None).map_err(io::Error::other)?;
            if tuner.exit().is_some() || rt::now_ns() > deadline {
                check(result, "the PSO run is under way", false, log);
                return Ok(());
            }
            rt::sleep_until_ns(rt::now_ns() + 5_000_000);
        }
        (pids_with(&["worker", "--domain", d]), "workers")
    };
    tuner.signal(Signal::KILL);
    let killed_ns = rt::now_ns();
    check_orphans(result, &children, 2, killed_ns, names);
    let exit = tuner.wait(rt::now_ns() + 10_000_000_000, None);
    result.outcome = format!("tuner {}", code_of(exit.ok().and_then(|_| tuner.exit())));
    // What the SIGKILLed tuner's node left, the next user of the domain removes.
    let domain = Domain::new(d).map_err(io::Error::other)?;
    let cleaned = bus::cleanup::remove_leftovers(&domain).map_err(io::Error::other)?;
    result.figures.push((
        "files_left_by_the_kill".into(),
        (cleaned.stale_removed.len() + cleaned.remaining_files.len()) as f64,
    ));
    check(
        result,
        "the domain can be cleaned after the kill",
        cleaned.remaining_files.is_empty(),
        format!(
            "{} stale files removed, {} remain",
            cleaned.stale_removed.len(),
            cleaned.remaining_files.len()
        ),
    );
    Ok(())
}
