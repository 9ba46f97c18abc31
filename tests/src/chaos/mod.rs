//! Fault injection: real-time flights (and PSO runs) in which one process is killed with SIGKILL
//! (or frozen with SIGSTOP) at a random moment and brought back after a delay, judged on what
//! the rest of the system did meanwhile; and whole launches disturbed from outside (a second
//! launch, the launcher or the tuner killed, a neighbour domain, a forger on the loop's topics).
//! `quadloop-chaos` and `scripts/chaos.sh` run trials in series and print a table per fault;
//! the fault tests run single trials.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use bus::payload::mode;
use bus::{Bus, CommandSample, Depth, Domain, StateSample};
use serde::Serialize;
use supervisor::Signal;

use crate::{binary, processes_on};

mod flight;
mod judge;
mod launcher;
mod process;
mod report;
mod worker;

use flight::flight_trial;
use launcher::{launcher_trial, tuner_trial};
use process::Proc;
pub use report::table;
use worker::worker_trial;

/// The process a trial disturbs, or the disturbance of a whole launch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    Plant,
    Controller,
    Monitor,
    /// A `tuner worker` of a PSO run on the bus.
    Worker,
    /// Two launches on one domain, started 0-50 ms apart: one flies, the other is refused.
    DoubleLaunch,
    /// The launcher SIGKILLed mid-flight: its processes end within 1 s, the next launch cleans.
    LauncherKill,
    /// Two SIGINTs 30 ms apart to the launcher mid-flight: the teardown still completes.
    LauncherInterrupt,
    /// `tuner pso --workers 2` SIGKILLed: both workers end within 1 s.
    TunerKill,
    /// `tuner pso --via pipeline` SIGKILLed: its plant and controller end within 1 s.
    PipelineKill,
    /// A launch on `D` while `D_2` flies: `D_2`'s files and flight are untouched.
    Neighbour,
    /// A forger publishes an END_OF_RUN on the flight's state topic.
    ForgedEndOfRun,
    /// A forger publishes commands on the flight's command topic.
    SecondPublisher,
}

impl Target {
    /// The processes of a flight or a PSO run, one of which `--process random` disturbs.
    pub const ALL: [Target; 4] = [
        Target::Plant,
        Target::Controller,
        Target::Monitor,
        Target::Worker,
    ];

    /// Every fault the runner knows.
    pub const EVERY: [Target; 12] = [
        Target::Plant,
        Target::Controller,
        Target::Monitor,
        Target::Worker,
        Target::DoubleLaunch,
        Target::LauncherKill,
        Target::LauncherInterrupt,
        Target::TunerKill,
        Target::PipelineKill,
        Target::Neighbour,
        Target::ForgedEndOfRun,
        Target::SecondPublisher,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Target::Plant => "plant",
            Target::Controller => "controller",
            Target::Monitor => "monitor",
            Target::Worker => "worker",
            Target::DoubleLaunch => "double-launch",
            Target::LauncherKill => "launcher-kill",
            Target::LauncherInterrupt => "launcher-interrupt",
            Target::TunerKill => "tuner-kill",
            Target::PipelineKill => "pipeline-kill",
            Target::Neighbour => "neighbour",
            Target::ForgedEndOfRun => "forged-end-of-run",
            Target::SecondPublisher => "second-publisher",
        }
    }

    /// A fault on a whole launch (or tuner run), rather than on one process of a flight.
    pub fn is_launch_fault(self) -> bool {
        !Target::ALL.contains(&self)
    }

    /// Faults the system must refuse (`refused: K/N`) rather than recover from.
    pub fn must_be_refused(self) -> bool {
        matches!(
            self,
            Target::DoubleLaunch | Target::ForgedEndOfRun | Target::SecondPublisher
        )
    }
}

impl std::str::FromStr for Target {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Target::EVERY
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Target::EVERY.iter().map(|t| t.name()).collect();
                format!(
                    "unknown process `{s}`; expected {} or random",
                    names.join(", ")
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

/// The default of [`TrialConfig::recover_within_s`], s.
pub const RECOVER_WITHIN_S: f64 = 2.0;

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
    /// Double launch: the second launch starts this long after the first, s.
    pub stagger_s: f64,
    /// Tracking (position error under 0.1 m, NORMAL) must be back within this long of each
    /// restart or thaw, simulated s.
    pub recover_within_s: f64,
    pub domain: String,
    pub dir: PathBuf,
}

/// One check of a trial and what it found.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub name: &'static str,
    pub ok: bool,
    pub detail: String,
    /// Its outcome is the machine's as much as the code's (how many deadlines a loaded 2-vCPU
    /// guest misses in an outage): `quadloop-chaos` judges it (its figures are in
    /// docs/reliability.md); the suite, which must pass on a busy machine, reports it only.
    pub timing: bool,
}

impl Check {
    /// A check the suite judges.
    pub fn judged(name: &'static str, ok: bool, detail: String) -> Check {
        Check {
            name,
            ok,
            detail,
            timing: false,
        }
    }

    /// A [timing](Check::timing) check: judged by `quadloop-chaos`, reported by the suite.
    pub fn timing(name: &'static str, ok: bool, detail: String) -> Check {
        Check {
            timing: true,
            ..Check::judged(name, ok, detail)
        }
    }
}

/// What a trial measured.
#[derive(Debug, Clone, Serialize)]
pub struct TrialResult {
    pub target: Target,
    pub fault: Fault,
    pub domain: String,
    /// Simulated time of each fault (of flights: just after its signal was sent).
    pub fault_at_s: Vec<f64>,
    /// How long each flight's fault signal took to send, s: the fault lies up to that much
    /// before its `fault_at_s` (a runner preempted around `kill` on a loaded machine).
    pub fault_sending_s: Vec<f64>,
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
    /// Launch faults: what happened, in a few words ("refused", "flagged, exit 3", ...).
    pub outcome: String,
    /// Launch faults: the trial's measured figures by name (units in the name).
    pub figures: Vec<(String, f64)>,
    pub ok: bool,
}

/// The plant's default command timeout and the control period: the failsafe must take over
/// within the timeout plus two periods.
const COMMAND_TIMEOUT_S: f64 = 0.25;
const PERIOD_S: f64 = 0.002;
/// Position error under which tracking counts as recovered, m.
const RECOVERED_M: f64 = 0.1;

/// A trial of the fault tests, on a domain of its own named after `test` and with its files in a
/// temporary directory (both removed when it ends): one SIGKILL of `target` 2 s into a 6 s
/// flight, unless `settings` changes that. It fails the test unless every check passed (but the
/// [timing](Check::timing) checks, which it reports), the message `label`, the failed checks and the trial's
/// table.
pub fn passing_trial(
    test: &str,
    target: Target,
    label: &str,
    settings: impl FnOnce(TrialConfig) -> TrialConfig,
) -> TrialResult {
    let domain = crate::unique_domain(test);
    let dir = tempfile::tempdir().expect("a temporary directory");
    let config = settings(TrialConfig {
        target,
        fault: Fault::Kill,
        delay_s: 0.0,
        duration_s: 6.0,
        faults: 1,
        first_fault_s: 2.0,
        fault_every_s: 0.0,
        stagger_s: 0.0,
        recover_within_s: RECOVER_WITHIN_S,
        domain: domain.to_string(),
        dir: dir.path().join("trial"),
    });
    let r = run_trial(&config).expect("the trial runs");
    let (timing, failed): (Vec<&Check>, Vec<&Check>) =
        r.checks.iter().filter(|c| !c.ok).partition(|c| c.timing);
    for c in timing {
        eprintln!(
            "{label}: on this machine, {}: {} (judged by quadloop-chaos, not by the suite)",
            c.name, c.detail
        );
    }
    assert!(
        failed.is_empty(),
        "{label}: {failed:#?}\n{}",
        table(std::slice::from_ref(&r))
    );
    r
}

/// Runs one trial: a flight (or, for workers, a PSO run) with `config.faults` faults.
pub fn run_trial(config: &TrialConfig) -> std::io::Result<TrialResult> {
    std::fs::create_dir_all(&config.dir)?;
    let mut result = TrialResult {
        target: config.target,
        fault: config.fault,
        domain: config.domain.clone(),
        fault_at_s: Vec::new(),
        fault_sending_s: Vec::new(),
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
        outcome: String::new(),
        figures: Vec::new(),
        ok: false,
    };
    match config.target {
        Target::Worker => worker_trial(config, &mut result)?,
        Target::TunerKill | Target::PipelineKill => tuner_trial(config, &mut result)?,
        t if t.is_launch_fault() => launcher_trial(config, &mut result)?,
        _ => flight_trial(config, &mut result)?,
    }
    let domain = Domain::new(&config.domain).expect("a valid domain");
    let leftovers = bus::cleanup::remove_leftovers(&domain).map_err(std::io::Error::other)?;
    result.leaked_processes = processes_on(&config.domain);
    // What iceoryx2's own clean-up missed counts as leaked, though the runner removed it.
    result.leaked_files = [leftovers.stale_removed, leftovers.remaining_files].concat();
    let leaks = result.leaked_processes.len() + result.leaked_files.len();
    result.checks.push(Check::judged(
        "nothing left behind",
        leaks == 0,
        format!(
            "{} processes, {} files",
            result.leaked_processes.len(),
            result.leaked_files.len()
        ),
    ));
    let growth = files_grew(&result.shm_files_before_fault);
    result.checks.push(Check::judged(
        "shared memory does not grow",
        !growth,
        format!(
            "domain files before each fault: {:?}",
            result.shm_files_before_fault
        ),
    ));
    // The lock file of a launch's domain outlives it (removing a lock file is a race with the
    // next holder); the runner's domains are its own, so it removes theirs.
    if config.target.is_launch_fault() {
        for d in [
            config.domain.clone(),
            launcher::neighbour_of(&config.domain),
        ] {
            if let Ok(d) = Domain::new(&d) {
                let _ = std::fs::remove_file(supervisor::DomainLock::path(&d));
            }
        }
    }
    result.ok = result.checks.iter().all(|c| c.ok);
    Ok(result)
}

/// Whether the domain's file count, taken before each fault, grew: it stayed above its first
/// value over the last two faults. A file a process is creating or removing at the moment of a
/// count (a restarted worker's port) is one count's blip, [81, 81, 81, 82, 81]; what the faults
/// leave, even where it goes and comes back, persists to the end: the dead controllers' lane
/// files, [87, 89, 87, 89, 89].
fn files_grew(counts: &[usize]) -> bool {
    match counts {
        [first, later @ ..] if !later.is_empty() => later[later.len().saturating_sub(2)..]
            .iter()
            .all(|n| n > first),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::files_grew;

    #[test]
    fn a_blip_of_the_file_count_is_not_growth_and_what_stays_is() {
        assert!(!files_grew(&[81, 81, 81, 82, 81]));
        assert!(files_grew(&[87, 89, 87, 89, 89]));
        assert!(files_grew(&[81, 82, 83, 84, 85]));
        assert!(!files_grew(&[81, 81, 81, 81, 81]));
        assert!(files_grew(&[81, 90]));
        assert!(!files_grew(&[81]));
    }
}
