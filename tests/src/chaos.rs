//! Fault injection: real-time flights (and PSO runs) in which one process is killed with SIGKILL
//! (or frozen with SIGSTOP) at a random moment and brought back after a delay, judged on what
//! the rest of the system did meanwhile. `quadloop-chaos` and `scripts/chaos.sh` run trials in
//! series and print a table per process; the fault tests run single trials.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use bus::payload::mode;
use bus::{Bus, CommandSample, Depth, Domain, StateSample};
use serde::Serialize;
use supervisor::Signal;

use crate::{binary, processes_on};

/// The process a trial disturbs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    Plant,
    Controller,
    Monitor,
    /// A `tuner worker` of a PSO run on the bus.
    Worker,
}

impl Target {
    pub const ALL: [Target; 4] = [
        Target::Plant,
        Target::Controller,
        Target::Monitor,
        Target::Worker,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Target::Plant => "plant",
            Target::Controller => "controller",
            Target::Monitor => "monitor",
            Target::Worker => "worker",
        }
    }
}

impl std::str::FromStr for Target {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Target::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown process `{s}`; expected plant, controller, monitor, worker or random"
                )
            })
    }
}

/// How the process is disturbed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Fault {
    /// SIGKILL, then the same command line is started again.
    Kill,
    /// SIGSTOP, then SIGCONT.
    Stop,
}

impl std::str::FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "KILL" | "kill" => Ok(Fault::Kill),
            "STOP" | "stop" => Ok(Fault::Stop),
            _ => Err(format!("unknown signal `{s}`; expected KILL or STOP")),
        }
    }
}

/// One trial's settings.
#[derive(Debug, Clone)]
pub struct TrialConfig {
    pub target: Target,
    pub fault: Fault,
    /// Time between the fault and the restart (or SIGCONT), s.
    pub delay_s: f64,
    /// Flight length, s.
    pub duration_s: f64,
    /// Faults in a row within the trial.
    pub faults: u32,
    /// Simulated time of the first fault (then one every `fault_every_s`).
    pub first_fault_s: f64,
    pub fault_every_s: f64,
    pub domain: String,
    pub dir: PathBuf,
}

/// One check of a trial and what it found.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub name: &'static str,
    pub ok: bool,
    pub detail: String,
}

/// What a trial measured.
#[derive(Debug, Clone, Serialize)]
pub struct TrialResult {
    pub target: Target,
    pub fault: Fault,
    pub domain: String,
    /// Simulated time of each fault.
    pub fault_at_s: Vec<f64>,
    /// From each fault to the failsafe taking over, s (controller trials).
    pub failsafe_after_s: Vec<f64>,
    /// From each restart (or SIGCONT) to the position error being under 10 cm again, s.
    pub recovered_after_s: Vec<f64>,
    /// Samples lost, as the monitor accounted them (`received + lost = published`).
    pub samples_lost: u64,
    /// `published - received - lost` over both topics: 0 when every sample is accounted for.
    pub samples_unaccounted: i64,
    pub restarts: u32,
    pub restarts_ok: u32,
    pub leaked_processes: Vec<String>,
    pub leaked_files: Vec<PathBuf>,
    /// Files of the domain in shared memory and iceoryx2's directory just before each fault,
    /// with every process up: they must not grow from one fault to the next.
    pub shm_files_before_fault: Vec<usize>,
    pub checks: Vec<Check>,
    pub ok: bool,
}

/// The plant's default command timeout and the control period: the failsafe must take over
/// within the timeout plus two periods.
const COMMAND_TIMEOUT_S: f64 = 0.25;
const PERIOD_S: f64 = 0.002;
/// Position error under which tracking counts as recovered, m.
const RECOVERED_M: f64 = 0.1;

/// A process of the flight and the command line that started it (and restarts it), supervised.
struct Proc {
    name: &'static str,
    args: Vec<String>,
    child: Option<supervisor::Proc>,
}

impl Proc {
    fn start(&mut self, dir: &Path) -> std::io::Result<()> {
        let log = File::options()
            .create(true)
            .append(true)
            .open(dir.join(format!("{}.log", self.name)))?;
        let bin = match self.name {
            "worker" | "tuner" => "tuner",
            n => n,
        };
        let mut command = Command::new(binary(bin));
        command
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        self.child =
            Some(supervisor::Proc::spawn(self.name, &mut command).map_err(std::io::Error::other)?);
        Ok(())
    }

    fn signal(&self, signal: Signal) {
        if let Some(c) = &self.child {
            c.signal(signal);
        }
    }

    /// Reaps the process if it has exited; its exit status then.
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        let child = self.child.as_mut()?;
        child.wait(0, None).ok()?;
        let status = child.exit()?.status();
        self.child = None;
        Some(status)
    }

    fn running(&self) -> bool {
        self.child.is_some()
    }

    /// SIGCONT (it may be stopped), then the supervisor's SIGTERM, grace period, SIGKILL.
    fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            child.signal(Signal::CONT);
            let _ = supervisor::terminate_all(std::slice::from_mut(&mut child));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The last things seen on the bus, and what the checks need from them.
#[derive(Default)]
struct Observed {
    last_state: Option<StateSample>,
    states_finite: bool,
    lowest_z_in_failsafe: f64,
    /// (sim time, mode) of each mode change.
    mode_changes: Vec<(f64, u32)>,
    /// Commands published after a plant fault and before its restart, other than the answer to
    /// the last state the plant published before it died (in flight when it was killed).
    commands_while_plant_gone: u64,
    /// (run, state seq) of the newest command.
    last_answered: Option<(u64, u64)>,
    /// Latest position error, from the newest state and its command.
    error_m: Option<f64>,
    /// Sim time the error went under [`RECOVERED_M`] after each restart.
    recovered_at_s: Vec<f64>,
    awaiting_recovery_since: Option<f64>,
    deadline_misses: u64,
}

/// Simulated time at wall-clock `now_ns`, from the newest state (sim time runs with wall time).
fn sim_time_at(state: &StateSample, now_ns: u64) -> f64 {
    state.header.sim_time_s + now_ns.saturating_sub(state.header.publish_stamp_ns) as f64 * 1e-9
}

/// Runs one trial: a flight (or, for workers, a PSO run) with `config.faults` faults.
pub fn run_trial(config: &TrialConfig) -> std::io::Result<TrialResult> {
    std::fs::create_dir_all(&config.dir)?;
    let mut result = TrialResult {
        target: config.target,
        fault: config.fault,
        domain: config.domain.clone(),
        fault_at_s: Vec::new(),
        failsafe_after_s: Vec::new(),
        recovered_after_s: Vec::new(),
        samples_lost: 0,
        samples_unaccounted: 0,
        restarts: 0,
        restarts_ok: 0,
        leaked_processes: Vec::new(),
        leaked_files: Vec::new(),
        shm_files_before_fault: Vec::new(),
        checks: Vec::new(),
        ok: false,
    };
    if config.target == Target::Worker {
        worker_trial(config, &mut result)?;
    } else {
        flight_trial(config, &mut result)?;
    }
    let domain = Domain::new(&config.domain).expect("a valid domain");
    let leftovers = bus::cleanup::remove_leftovers(&domain).map_err(std::io::Error::other)?;
    result.leaked_processes = processes_on(&config.domain);
    // What iceoryx2's own clean-up missed counts as leaked, though the runner removed it.
    result.leaked_files = [leftovers.stale_removed, leftovers.remaining_files].concat();
    let leaks = result.leaked_processes.len() + result.leaked_files.len();
    result.checks.push(Check {
        name: "nothing left behind",
        ok: leaks == 0,
        detail: format!(
            "{} processes, {} files",
            result.leaked_processes.len(),
            result.leaked_files.len()
        ),
    });
    let growth = result
        .shm_files_before_fault
        .windows(2)
        .any(|w| w[1] > w[0]);
    result.checks.push(Check {
        name: "shared memory does not grow",
        ok: !growth,
        detail: format!(
            "domain files before each fault: {:?}",
            result.shm_files_before_fault
        ),
    });
    result.ok = result.checks.iter().all(|c| c.ok);
    Ok(result)
}

fn flight_trial(config: &TrialConfig, result: &mut TrialResult) -> std::io::Result<()> {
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
            if config.target == Target::Plant {
                stale_run = Some(s.header.run_id);
            }
            result.fault_at_s.push(sim_time_at(&s, now));
            result
                .shm_files_before_fault
                .push(bus::cleanup::domain_files(&domain).len());
            misses_at_fault = seen.deadline_misses;
            match config.fault {
                Fault::Kill => procs[target].signal(Signal::KILL),
                Fault::Stop => procs[target].signal(Signal::STOP),
            }
            plant_down = config.target == Target::Plant;
            restart_at_ns = Some(now + (config.delay_s * 1e9) as u64);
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
                    procs[target].signal(Signal::CONT);
                    true
                }
            };
            if restarted {
                result.restarts_ok += 1;
            }
            plant_down = false;
            seen.awaiting_recovery_since = seen.last_state.map(|s| sim_time_at(&s, rt::now_ns()));
            if config.target == Target::Plant {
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
    result.checks.push(Check {
        name: "every process finished",
        ok: failures.is_empty() && !timed_out,
        detail: if timed_out {
            "the trial timed out".into()
        } else {
            failures.join("; ")
        },
    });
    result.checks.push(Check {
        name: "restarted",
        ok: result.restarts_ok == config.faults && result.restarts == config.faults,
        detail: format!(
            "{} of {} faults restarted",
            result.restarts_ok, config.faults
        ),
    });
    result.checks.push(Check {
        name: "no NaN",
        ok: seen.states_finite,
        detail: String::new(),
    });
    judge(config, &seen, &outage_misses, result);
    Ok(())
}

/// Drains the bus and updates what the checks need.
fn observe(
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
        let in_flight = Some(answers) == newest && seen.last_answered != Some(answers);
        if plant_down && !in_flight {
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

fn judge(config: &TrialConfig, seen: &Observed, outage_misses: &[u64], result: &mut TrialResult) {
    let summaries = read_summaries(&config.dir);
    let (mut lost, mut unaccounted) = (0u64, 0i64);
    for s in &summaries {
        for topic in ["state", "command"] {
            let t = &s[topic];
            let (p, r, l) = (
                t["published"].as_u64().unwrap_or(0),
                t["received"].as_u64().unwrap_or(0),
                t["lost"].as_u64().unwrap_or(0),
            );
            lost += l;
            unaccounted += p as i64 - r as i64 - l as i64;
        }
    }
    result.samples_lost = lost;
    result.samples_unaccounted = unaccounted;
    result.checks.push(Check {
        name: "every sample accounted for",
        ok: unaccounted == 0 && !summaries.is_empty(),
        detail: format!(
            "{} monitor summaries, {lost} lost, {unaccounted} unaccounted",
            summaries.len()
        ),
    });
    result.recovered_after_s = seen.recovered_at_s.clone();

    match config.target {
        Target::Controller => {
            let entries: Vec<f64> = seen
                .mode_changes
                .iter()
                .filter(|(_, m)| *m == mode::FAILSAFE)
                .map(|(t, _)| *t)
                .collect();
            result.failsafe_after_s = result
                .fault_at_s
                .iter()
                .map(|f| {
                    entries
                        .iter()
                        .find(|&&t| t >= f - PERIOD_S)
                        .map_or(f64::INFINITY, |t| t - f)
                })
                .collect();
            let bound = COMMAND_TIMEOUT_S + 2.0 * PERIOD_S;
            result.checks.push(Check {
                name: "failsafe within timeout + 2 periods",
                ok: result.failsafe_after_s.len() == config.faults as usize
                    && result.failsafe_after_s.iter().all(|&t| t <= bound),
                detail: format!("{:?} s (bound {bound} s)", result.failsafe_after_s),
            });
            result.checks.push(Check {
                name: "never below the ground",
                ok: seen.lowest_z_in_failsafe > -0.05,
                detail: format!("lowest z in failsafe {:.3} m", seen.lowest_z_in_failsafe),
            });
            let back = seen
                .mode_changes
                .iter()
                .filter(|(_, m)| *m == mode::NORMAL)
                .count();
            result.checks.push(Check {
                name: "normal again, tracking within 2 s",
                ok: back >= config.faults as usize
                    && seen.recovered_at_s.len() >= config.faults as usize
                    && seen.recovered_at_s.iter().all(|&t| t <= 2.0),
                detail: format!(
                    "{back} returns to normal, recovered after {:?} s",
                    seen.recovered_at_s
                ),
            });
        }
        Target::Plant => {
            let log =
                std::fs::read_to_string(config.dir.join("controller.log")).unwrap_or_default();
            let reported = log.matches("no fresh state").count();
            result.checks.push(Check {
                name: "controller silent while the plant is gone, and says so",
                ok: seen.commands_while_plant_gone == 0 && reported >= config.faults as usize,
                detail: format!(
                    "{} commands; {reported} stale-state reports for {} faults",
                    seen.commands_while_plant_gone, config.faults
                ),
            });
            let runs = summaries
                .last()
                .and_then(|s| s["runs"].as_u64())
                .unwrap_or(0);
            let ended = summaries
                .last()
                .and_then(|s| s["ended_by"].as_str().map(str::to_string))
                .unwrap_or_default();
            let final_error = summaries
                .last()
                .and_then(|s| s["final_position_error_m"].as_f64())
                .unwrap_or(f64::INFINITY);
            result.checks.push(Check {
                name: "the flight restarts cleanly",
                ok: runs == 1 + u64::from(config.faults)
                    && ended == "end_of_run"
                    && final_error < 0.05,
                detail: format!("{runs} runs, ended by {ended}, final error {final_error:.3} m"),
            });
        }
        Target::Monitor => {
            let extra = outage_misses.iter().sum::<u64>();
            let outage_periods = (config.delay_s / PERIOD_S) as u64 * u64::from(config.faults);
            result.checks.push(Check {
                name: "the loop does not notice the monitor's death",
                // A handful of misses per second is this VM's own rate; the monitor must add none.
                ok: extra as f64 <= 2.0 + 0.01 * outage_periods as f64,
                detail: format!(
                    "{extra} deadline misses in {outage_periods} periods without a monitor"
                ),
            });
            // A SIGKILLed monitor writes no summary, only its CSV so far; each new one writes its
            // files into the next `attach-<n>/`, so only the last monitor's summary exists.
            let killed = if config.fault == Fault::Kill {
                config.faults as usize
            } else {
                0
            };
            let killed_dirs: Vec<PathBuf> = std::iter::once(config.dir.clone())
                .chain((2..).map(|n| config.dir.join(format!("attach-{n}"))))
                .take(killed)
                .collect();
            let valid: Result<Vec<String>, String> = killed_dirs
                .iter()
                .map(|d| csv_valid(&d.join("samples.csv")))
                .collect();
            result.checks.push(Check {
                name: "the killed monitors' CSVs are valid",
                ok: valid.is_ok(),
                detail: valid.map(|v| v.join(", ")).unwrap_or_else(|e| e),
            });
            let last_dir = if killed == 0 {
                config.dir.clone()
            } else {
                config.dir.join(format!("attach-{}", killed + 1))
            };
            let attached = summaries.len() == 1
                && last_dir.join("summary.json").exists()
                && summaries[0]["state"]["received"].as_u64().unwrap_or(0) > 0;
            result.checks.push(Check {
                name: "a new monitor re-attaches",
                ok: attached,
                detail: format!(
                    "{} summaries, the last in {}",
                    summaries.len(),
                    last_dir.display()
                ),
            });
        }
        Target::Worker => {}
    }
}

/// Every line but the last complete, parsable and as wide as the header; the number of rows.
fn csv_valid(path: &Path) -> Result<String, String> {
    if std::fs::metadata(path).map_err(|e| e.to_string())?.len() == 0 {
        return Err("empty".into());
    }
    let rows = monitor::read_samples(path).map_err(|e| e.to_string())?;
    Ok(format!("{} complete rows", rows.len()))
}

/// The monitor's `summary.json`, then those of the monitors that re-attached.
fn read_summaries(dir: &Path) -> Vec<serde_json::Value> {
    let mut dirs = vec![dir.to_path_buf()];
    dirs.extend(
        (2..)
            .map(|n| dir.join(format!("attach-{n}")))
            .take_while(|d| d.exists()),
    );
    dirs.iter()
        .filter_map(|d| std::fs::read_to_string(d.join("summary.json")).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect()
}

/// A PSO run on two attached workers, one of which is disturbed; the result must equal an
/// undisturbed run's.
fn worker_trial(config: &TrialConfig, result: &mut TrialResult) -> std::io::Result<()> {
    let d = &config.domain;
    // Long enough that the run outlives every fault and restart (one worker does ~100
    // iterations of 6 particles per half second here, a fault and restart take ~1.1 s).
    let pso_iterations = (300 * (config.faults + 1)).to_string();
    let pso_args = [
        "pso",
        "--particles",
        "6",
        "--iterations",
        &pso_iterations,
        "--seed",
        "3",
        "--worker-timeout",
        "1",
    ];
    let reference = config.dir.join("reference");
    let status = Command::new(binary("tuner"))
        .args(pso_args)
        .args(["--out", &reference.display().to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()?;
    if !status.success() {
        return Err(std::io::Error::other("the reference PSO run failed"));
    }
    let strings = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut workers: Vec<Proc> = (0..2)
        .map(|id| Proc {
            name: "worker",
            args: strings(&["worker", "--domain", d, "--id", &id.to_string()]),
            child: None,
        })
        .collect();
    for w in &mut workers {
        w.start(&config.dir)?;
    }
    // The tuner attaches to the workers once they are on the bus.
    let domain = Domain::new(d).expect("a valid domain");
    let deadline = rt::now_ns() + 20_000_000_000;
    while bus::cleanup::alive_node_names(&domain)
        .map_err(std::io::Error::other)?
        .iter()
        .filter(|n| n.starts_with("worker-"))
        .count()
        < 2
    {
        if rt::now_ns() > deadline {
            return Err(std::io::Error::other("the workers did not come up"));
        }
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
    }
    let disturbed = config.dir.join("disturbed");
    let mut tuner = Proc {
        name: "tuner",
        args: [
            strings(&pso_args),
            strings(&[
                "--attach",
                "--domain",
                d,
                "--out",
                &disturbed.display().to_string(),
            ]),
        ]
        .concat(),
        child: None,
    };
    tuner.start(&config.dir)?;
    // The tuner's progress lines, read as they are appended (the log only grows).
    let mut log = File::open(config.dir.join("tuner.log"))?;
    let (mut tail, mut iterations) = (String::new(), 0);
    let mut faults_done = 0;
    let mut next_fault_ns = 0;
    let mut awaiting_worker = false;
    let mut restart_at: Option<u64> = None;
    let give_up = rt::now_ns() + 120_000_000_000;
    while (tuner.running() || restart_at.is_some()) && rt::now_ns() < give_up {
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
        use std::io::Read as _;
        let _ = log.read_to_string(&mut tail);
        // Whole lines only: a line being written is counted once it is complete.
        if let Some(end) = tail.rfind('\n') {
            iterations += tail[..end].matches("iteration ").count();
            tail.drain(..=end);
        }
        // A worker killed while it creates its node leaves files iceoryx2 cannot clean until the
        // domain is gone (see `bus::cleanup::remove_leftovers`), and its connections take a
        // moment to settle: the next fault comes half a second after the restarted worker is
        // on the bus, as in the flights.
        if awaiting_worker
            && bus::cleanup::alive_node_names(&domain)
                .map_err(std::io::Error::other)?
                .iter()
                .any(|n| n == "worker-0")
        {
            awaiting_worker = false;
            next_fault_ns = rt::now_ns() + 500_000_000;
        }
        if faults_done < config.faults
            && restart_at.is_none()
            && !awaiting_worker
            && iterations >= 3
            && rt::now_ns() >= next_fault_ns
        {
            result.fault_at_s.push(iterations as f64);
            result
                .shm_files_before_fault
                .push(bus::cleanup::domain_files(&domain).len());
            workers[0].signal(if config.fault == Fault::Kill {
                Signal::KILL
            } else {
                Signal::STOP
            });
            restart_at = Some(rt::now_ns() + (config.delay_s * 1e9) as u64);
            faults_done += 1;
        }
        if restart_at.is_some_and(|at| rt::now_ns() >= at) {
            restart_at = None;
            result.restarts += 1;
            awaiting_worker = true;
            let ok = match config.fault {
                Fault::Kill => {
                    workers[0].exited();
                    workers[0].start(&config.dir).is_ok()
                }
                Fault::Stop => {
                    workers[0].signal(Signal::CONT);
                    true
                }
            };
            result.restarts_ok += u32::from(ok);
        }
        tuner.exited();
    }
    let finished = !tuner.running();
    tuner.stop();
    for w in &mut workers {
        w.stop();
    }
    let same = finished
        && pso_result(&reference).is_some()
        && pso_result(&reference) == pso_result(&disturbed);
    result.checks.push(Check {
        name: "the PSO result is the undisturbed one",
        ok: same,
        detail: if finished {
            String::new()
        } else {
            "the tuner did not finish".into()
        },
    });
    result.checks.push(Check {
        name: "restarted",
        ok: result.restarts_ok == config.faults,
        detail: format!(
            "{} of {} faults restarted",
            result.restarts_ok, config.faults
        ),
    });
    result.samples_unaccounted = 0;
    Ok(())
}

fn pso_result(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("pso.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .map(|v| v["result"].clone())
}

/// `recovered: K/N` tables of a series of trials, per process.
pub fn table(results: &[TrialResult]) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| process | signal | trials | failsafe in time | recovery median / max [s] | samples lost | unaccounted | restarts ok | left behind | recovered |"
    );
    let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for target in Target::ALL {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if rs.is_empty() {
            continue;
        }
        let failsafe = if target == Target::Controller {
            let ok = rs
                .iter()
                .filter(|r| {
                    r.checks
                        .iter()
                        .any(|c| c.name.starts_with("failsafe") && c.ok)
                })
                .count();
            format!("{ok}/{}", rs.len())
        } else {
            "—".into()
        };
        let mut rec: Vec<f64> = rs
            .iter()
            .flat_map(|r| r.recovered_after_s.iter().copied())
            .collect();
        rec.sort_by(f64::total_cmp);
        let recovery = if rec.is_empty() {
            "—".into()
        } else {
            format!("{:.2} / {:.2}", rec[rec.len() / 2], rec[rec.len() - 1])
        };
        let _ = writeln!(
            out,
            "| {} | {:?} | {} | {failsafe} | {recovery} | {} | {} | {}/{} | {} | {}/{} |",
            target.name(),
            rs[0].fault,
            rs.len(),
            rs.iter().map(|r| r.samples_lost).sum::<u64>(),
            rs.iter().map(|r| r.samples_unaccounted).sum::<i64>(),
            rs.iter().map(|r| r.restarts_ok).sum::<u32>(),
            rs.iter().map(|r| r.restarts).sum::<u32>(),
            rs.iter()
                .map(|r| r.leaked_processes.len() + r.leaked_files.len())
                .sum::<usize>(),
            rs.iter().filter(|r| r.ok).count(),
            rs.len(),
        );
    }
    for target in Target::ALL {
        let rs: Vec<&TrialResult> = results.iter().filter(|r| r.target == target).collect();
        if !rs.is_empty() {
            let _ = writeln!(
                out,
                "\n{}: recovered: {}/{}",
                target.name(),
                rs.iter().filter(|r| r.ok).count(),
                rs.len()
            );
        }
    }
    out
}
