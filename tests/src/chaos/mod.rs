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

mod flight;
mod judge;
mod process;
mod report;
mod worker;

use flight::flight_trial;
use process::Proc;
pub use report::table;
use worker::worker_trial;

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
