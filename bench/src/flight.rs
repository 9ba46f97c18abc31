//! One pipeline flight: monitor, controller and plant started as `scripts/launch.sh` starts
//! them, on a domain of their own, with the load beside them when the machine is to be loaded;
//! everything stopped, reaped and cleaned whatever happens.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use bus::Domain;
use monitor::Summary;
use serde::Serialize;

use crate::domain;
use crate::error::BenchError;
use crate::load::Load;
use crate::matrix::{CONTROLLER_CPU, PLANT_CPU, Settings};
use supervisor::Stop;
use supervisor::{Exit, Proc, Waited};

/// The plant gives up when its peers are not on the bus after this long (its `--ready-timeout`
/// default); a flight may take that long to start.
const READY_TIMEOUT_S: u64 = 10;
/// Controller and monitor finish on the plant's END_OF_RUN; this long after the plant, they are
/// declared stuck (the launch script's limit).
const FINISH_S: u64 = 10;

/// The workspace binaries next to the bench executable (cargo puts every binary of a profile in
/// one directory).
#[derive(Debug, Clone)]
pub struct Binaries {
    pub plant: PathBuf,
    pub controller: PathBuf,
    pub monitor: PathBuf,
}

impl Binaries {
    pub fn next_to_bench() -> Result<Binaries, BenchError> {
        let exe = std::env::current_exe().map_err(BenchError::io("locating the bench"))?;
        let dir = exe.parent().unwrap_or(Path::new("."));
        let find = |name: &str| {
            let path = dir.join(name);
            if path.is_file() {
                Ok(path)
            } else {
                Err(BenchError::MissingBinary { path })
            }
        };
        Ok(Binaries {
            plant: find("plant")?,
            controller: find("controller")?,
            monitor: find("monitor")?,
        })
    }
}

/// A process's CPU time over its lifetime (start to exit, as `wait4` reports it).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ProcessCpu {
    pub cpu_s: f64,
    pub wall_s: f64,
    /// Of one core: 1.0 is a core busy all the time.
    pub share: f64,
}

impl From<Exit> for ProcessCpu {
    fn from(e: Exit) -> Self {
        ProcessCpu {
            cpu_s: e.cpu_ns as f64 / 1e9,
            wall_s: e.wall_ns as f64 / 1e9,
            share: e.cpu_share(),
        }
    }
}

/// What each process of a completed flight cost.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FlightCpu {
    pub plant: ProcessCpu,
    pub controller: ProcessCpu,
    pub monitor: ProcessCpu,
}

/// How a flight keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// The 2 ms clock, for this long.
    RealTime { seconds: u64 },
    /// No clock: the scenario's whole episode as fast as the bus allows.
    Lockstep,
}

impl Mode {
    /// An upper bound of the flight itself, s.
    fn seconds(self) -> u64 {
        match self {
            Mode::RealTime { seconds } => seconds,
            Mode::Lockstep => 10,
        }
    }
}

/// One flight of the nominal scenario: the binaries that fly it, under `settings`, on `domain`
/// (`mode`: real time for some seconds, or the whole episode in lockstep), the processes'
/// files in `dir`.
#[derive(Debug, Clone, Copy)]
pub struct Flight<'a> {
    pub bins: &'a Binaries,
    pub settings: &'a Settings,
    pub domain: &'a Domain,
    pub dir: &'a Path,
    pub mode: Mode,
}

/// Flies `flight` and returns the monitor's summary and what each process cost.
pub fn fly(flight: &Flight, stop: &Stop) -> Result<(Summary, FlightCpu), BenchError> {
    let dir = flight.dir;
    std::fs::create_dir_all(dir).map_err(BenchError::io(format!("creating {}", dir.display())))?;
    domain::clean(flight.domain)?;
    let load_log = dir.join("stress-ng.log");
    // The load starts first and the flight right away: the plant's readiness wait (its peers on
    // the bus) takes longer than stress-ng needs to start its workers.
    let load = if flight.settings.loaded {
        Some(Load::start(flight.mode.seconds() + 5, &load_log)?)
    } else {
        None
    };
    let flown = fly_processes(flight, stop);
    let unloaded = load.map_or(Ok(()), |l| l.stop(&load_log));
    let cleaned = domain::clean(flight.domain);
    let cpu = flown?;
    unloaded?;
    cleaned?;
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path)
        .map_err(BenchError::io(format!("reading {}", path.display())))?;
    let summary = serde_json::from_str(&text).map_err(|e| BenchError::Parse {
        path,
        detail: e.to_string(),
    })?;
    Ok((summary, cpu))
}

fn fly_processes(flight: &Flight, stop: &Stop) -> Result<FlightCpu, BenchError> {
    let Flight {
        bins,
        settings,
        domain,
        dir,
        mode,
    } = *flight;
    let seconds = mode.seconds();
    let d = domain.name();
    let loop_args = settings.loop_args();
    let mut monitor = Command::new(&bins.monitor);
    monitor
        .args(["--domain", d, "--status-every", "0", "--out"])
        .arg(dir);
    let mut controller = Command::new(&bins.controller);
    controller
        .args([
            "--domain",
            d,
            "--controller",
            "astsmc",
            "--scenario",
            "nominal",
        ])
        .args(&loop_args)
        .args(cpu_args(settings.cpu(CONTROLLER_CPU)));
    let mut plant = Command::new(&bins.plant);
    plant
        .args(["--domain", d, "--scenario", "nominal", "--await-monitor"])
        .args(match mode {
            Mode::RealTime { seconds } => vec!["--duration".to_string(), seconds.to_string()],
            Mode::Lockstep => vec!["--lockstep".to_string()],
        })
        .args(&loop_args)
        .args(settings.plant_args())
        .args(cpu_args(settings.cpu(PLANT_CPU)));
    // In the launch script's order; the plant flies once iceoryx2 shows it the other two.
    let mut procs = Vec::new();
    for (name, command) in [
        ("monitor", &mut monitor),
        ("controller", &mut controller),
        ("plant", &mut plant),
    ] {
        let log = log_file(dir, &format!("{name}.log"))?;
        // The monitor prints its summary table on stdout; the launch script keeps it apart.
        let out = if name == "monitor" {
            log_file(dir, "monitor.out")?
        } else {
            log.try_clone()
                .map_err(BenchError::io(format!("opening {name}'s log")))?
        };
        command.stdin(Stdio::null()).stdout(out).stderr(log);
        procs.push(Proc::spawn(name, command)?);
    }
    let waited = supervise(&mut procs, dir, seconds, stop);
    supervisor::terminate_all(&mut procs)?;
    waited?;
    let exit = |i: usize| ProcessCpu::from(procs[i].exit().expect("reaped"));
    Ok(FlightCpu {
        monitor: exit(0),
        controller: exit(1),
        plant: exit(2),
    })
}

/// Waits until all three have finished; an error names the first that failed or got stuck.
fn supervise(procs: &mut [Proc], dir: &Path, seconds: u64, stop: &Stop) -> Result<(), BenchError> {
    let mut limit_s = seconds + READY_TIMEOUT_S + FINISH_S;
    let mut deadline = rt::now_ns() + limit_s * 1_000_000_000;
    loop {
        match supervisor::wait_any(procs, deadline, Some(stop))? {
            Waited::Stopped => return Err(BenchError::Interrupted),
            Waited::Deadline => {
                let stuck = procs.iter().find(|p| p.exit().is_none());
                return Err(BenchError::Timeout {
                    name: stuck.map_or("the flight", |p| p.name()).to_string(),
                    seconds: limit_s,
                });
            }
            Waited::Exited => {}
        }
        // The monitor's verdict codes (3 and up: a failsafe in a stall, say) judge the flight,
        // which was still measured; its summary says why.
        let failed = |p: &&Proc| {
            p.exit().is_some_and(|e| {
                let verdict = p.name() == "monitor" && e.code().is_some_and(|c| c >= 3);
                !(e.success() || verdict)
            })
        };
        if let Some(p) = procs.iter().find(failed) {
            let log = dir.join(format!("{}.log", p.name()));
            return Err(BenchError::Failed {
                name: p.name().to_string(),
                status: p.exit().expect("exited").describe(),
                hint: Some(format!("see {}", log.display())),
            });
        }
        if procs.iter().all(|p| p.exit().is_some()) {
            return Ok(());
        }
        if procs
            .iter()
            .any(|p| p.name() == "plant" && p.exit().is_some())
        {
            let finish = rt::now_ns() + FINISH_S * 1_000_000_000;
            if finish < deadline {
                deadline = finish;
                limit_s = FINISH_S;
            }
        }
    }
}

fn cpu_args(cpu: Option<usize>) -> Vec<String> {
    cpu.map(|c| vec!["--cpu".to_string(), c.to_string()])
        .unwrap_or_default()
}

fn log_file(dir: &Path, name: &str) -> Result<File, BenchError> {
    let path = dir.join(name);
    File::create(&path).map_err(BenchError::io(format!("creating {}", path.display())))
}
