//! The pipeline benchmark: the real 2 ms loop flown under each setting, and in the same run the
//! floors to compare it with: cyclictest idle and loaded under each scheduling policy flown,
//! the iceoryx2 round trip between two processes (polling and event wake-ups), and the 10 s
//! episode in lockstep beside the same episode computed in process.

use std::path::Path;

use monitor::Summary;
use serde::Serialize;

use crate::cyclictest::{self, Wakeups};
use crate::domain;
use crate::error::BenchError;
use crate::flight::{self, Binaries, Flight, FlightCpu};
use crate::link::Transport;
use crate::load::{self, Load};
use crate::matrix::{self, Settings};
use crate::transport::{self, TransportConfig};
use monitor::Percentiles;
use supervisor::Stop;

#[derive(Debug, Clone, Copy, Serialize)]
pub struct PipelineConfig {
    /// Length of each flight and of each cyclictest run.
    pub seconds: u64,
    /// The reduced set of cases (`matrix::quick`) instead of the full matrix.
    pub quick: bool,
}

/// One flight: its figures, or why there are none.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Also the directory (under the run's) with the processes' own files.
    pub name: String,
    pub settings: Settings,
    pub domain: String,
    pub cpu: Option<FlightCpu>,
    pub summary: Option<Summary>,
    pub error: Option<String>,
}

/// cyclictest on one machine state under one scheduling policy.
#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    pub machine: &'static str,
    /// SCHED_FIFO priority, `None` for SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    pub wakeups: Wakeups,
}

impl Floor {
    pub fn policy(&self) -> String {
        policy_name(self.fifo_priority)
    }
}

pub fn policy_name(fifo_priority: Option<u8>) -> String {
    match fifo_priority {
        Some(p) => format!("SCHED_FIFO {p}"),
        None => "SCHED_OTHER".into(),
    }
}

/// The iceoryx2 round trip between two processes, measured in this run: what the pipeline's
/// round trip and its lockstep episode are set against.
#[derive(Debug, Clone, Serialize)]
pub struct TransportFloor {
    pub polling_ns: Percentiles,
    pub event_ns: Percentiles,
}

/// The 10 s nominal episode (5000 periods) flown in lockstep with the default settings.
#[derive(Debug, Clone, Serialize)]
pub struct Lockstep {
    /// Wall time from the first state to the last, as the monitor reports it, per flight.
    pub wall_s: Vec<f64>,
    pub median_wall_s: f64,
    /// CPU time of plant and controller per flight, over their whole lives (start-up, the
    /// readiness wait and the episode), and the lives' wall time.
    pub cpu_plant_s: Vec<f64>,
    pub cpu_controller_s: Vec<f64>,
    pub life_s: Vec<f64>,
    pub periods: u64,
    /// The same episode flown in process by `runner::fly` (plant steps, controller updates,
    /// metrics): the computing the pipeline cannot avoid, median of 21.
    pub compute_s: f64,
    /// `periods` x the polling round trip's p50 + `compute_s`.
    pub floor_s: f64,
    pub ratio: f64,
    pub errors: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct PipelineRun {
    pub config: PipelineConfig,
    pub load: &'static str,
    pub transport: TransportFloor,
    pub cyclictest: Vec<Floor>,
    pub cases: Vec<CaseResult>,
    pub lockstep: Option<Lockstep>,
}

impl PipelineRun {
    /// cyclictest under the policy `settings` flies with, on its machine state.
    pub fn floor(&self, settings: &Settings) -> Option<&Wakeups> {
        let priority = settings.policy.fifo_priority();
        self.cyclictest
            .iter()
            .find(|f| f.machine == settings.machine() && f.fifo_priority == priority)
            .map(|f| &f.wakeups)
    }

    pub fn case(&self, settings: &Settings) -> Option<&CaseResult> {
        self.cases.iter().find(|c| c.settings == *settings)
    }

    pub fn failures(&self) -> usize {
        self.cases.iter().filter(|c| c.error.is_some()).count()
    }
}

/// Runs cyclictest and then the flights, on the idle machine and then on the loaded one; the
/// files go to `dir`. A flight that fails is recorded and the others still fly; a signal stops
/// everything.
pub fn run(config: &PipelineConfig, dir: &Path, stop: &Stop) -> Result<PipelineRun, BenchError> {
    let bins = Binaries::next_to_bench()?;
    let settings = if config.quick {
        matrix::quick()
    } else {
        matrix::full()
    };
    rt::say!("pipeline: iceoryx2 round trip, polling and event wake-ups");
    let probe = TransportConfig {
        samples: 20_000,
        warmup: 1_000,
        period_ns: 0,
    };
    let polling = transport::measure_one(Transport::IceoryxPoll, &probe, stop)?;
    let event = transport::measure_one(
        Transport::IceoryxEvent,
        &TransportConfig {
            samples: 5_000,
            ..probe
        },
        stop,
    )?;
    rt::say!(
        "  polling p50 {:.2} µs, event p50 {:.1} µs",
        polling.round_trip_ns.p50 as f64 / 1e3,
        event.round_trip_ns.p50 as f64 / 1e3
    );
    let mut run = PipelineRun {
        config: *config,
        load: load::DESCRIPTION,
        transport: TransportFloor {
            polling_ns: polling.round_trip_ns,
            event_ns: event.round_trip_ns,
        },
        cyclictest: Vec::new(),
        cases: Vec::new(),
        lockstep: None,
    };
    let s = config.seconds;
    for loaded in [false, true] {
        let machine = Settings::default_on(loaded).machine();
        let mut priorities: Vec<Option<u8>> = settings
            .iter()
            .filter(|c| c.loaded == loaded)
            .map(|c| c.policy.fifo_priority())
            .collect();
        priorities.sort();
        priorities.dedup();
        for priority in priorities {
            let policy = policy_name(priority);
            rt::say!("pipeline: cyclictest on the {machine} machine, {policy}, {s} s");
            let log = dir.join("stress-ng-cyclictest.log");
            let load = if loaded {
                Some(Load::start(s + 5, &log)?)
            } else {
                None
            };
            let tag = priority.map_or("other".to_string(), |p| format!("fifo{p}"));
            let out = dir.join(format!("cyclictest-{machine}-{tag}.txt"));
            let measured = cyclictest::run(s, priority, &out, stop);
            let unloaded = load.map_or(Ok(()), |l| l.stop(&log));
            let wakeups = measured?;
            unloaded?;
            rt::say!(
                "  wake-up latency p50 {} µs, p99 {} µs, p99.9 {} µs, max {} µs; {:.3} % late by more than 1 ms",
                wakeups.p50_us,
                wakeups.p99_us,
                wakeups.p999_us,
                wakeups.max_us,
                100.0 * wakeups.late_share
            );
            run.cyclictest.push(Floor {
                machine,
                fifo_priority: priority,
                wakeups,
            });
        }
        for case in settings.iter().filter(|c| c.loaded == loaded) {
            let result = fly_case(&bins, case, run.cases.len(), settings.len(), dir, s, stop)?;
            run.cases.push(result);
        }
    }
    run.lockstep = Some(lockstep(&bins, dir, &run.transport, stop)?);
    Ok(run)
}

/// Lockstep flights of the default settings on the idle machine.
const LOCKSTEP_FLIGHTS: usize = 5;

fn lockstep(
    bins: &Binaries,
    dir: &Path,
    floor: &TransportFloor,
    stop: &Stop,
) -> Result<Lockstep, BenchError> {
    let scenario = scenario::Scenario::builtin("nominal").expect("a built-in scenario");
    let gains =
        controller::Gains::load(controller::ControllerKind::Astsmc, None).expect("built-in gains");
    let periods = scenario.steps();
    let mut compute: Vec<u64> = (0..21)
        .map(|_| {
            let start = rt::now_ns();
            std::hint::black_box(runner::fly(&scenario, &gains, &mut ()));
            rt::now_ns() - start
        })
        .collect();
    compute.sort_unstable();
    let compute_s = compute[compute.len() / 2] as f64 / 1e9;
    let mut l = Lockstep {
        wall_s: Vec::new(),
        median_wall_s: f64::NAN,
        cpu_plant_s: Vec::new(),
        cpu_controller_s: Vec::new(),
        life_s: Vec::new(),
        periods,
        compute_s,
        floor_s: periods as f64 * floor.polling_ns.p50 as f64 / 1e9 + compute_s,
        ratio: f64::NAN,
        errors: Vec::new(),
    };
    for i in 0..LOCKSTEP_FLIGHTS {
        let domain = domain::unique(&format!("l{i}"))?;
        let out = dir.join(format!("lockstep-{i}"));
        rt::say!(
            "pipeline: lockstep {}/{LOCKSTEP_FLIGHTS}, the 10 s episode on domain {domain}",
            i + 1
        );
        let lockstep = Flight {
            bins,
            settings: &Settings::DEFAULT,
            domain: &domain,
            dir: &out,
            mode: flight::Mode::Lockstep,
        };
        match flight::fly(&lockstep, stop) {
            Ok((summary, cpu)) => {
                rt::say!("  {:.1} ms", summary.wall_time_s * 1e3);
                l.wall_s.push(summary.wall_time_s);
                l.cpu_plant_s.push(cpu.plant.cpu_s);
                l.cpu_controller_s.push(cpu.controller.cpu_s);
                l.life_s.push(cpu.plant.wall_s);
            }
            Err(BenchError::Interrupted) => return Err(BenchError::Interrupted),
            Err(e) => {
                rt::say!("  failed: {e}");
                l.errors.push(e.to_string());
            }
        }
    }
    let mut sorted = l.wall_s.clone();
    sorted.sort_by(f64::total_cmp);
    if !sorted.is_empty() {
        l.median_wall_s = sorted[sorted.len() / 2];
        l.ratio = l.median_wall_s / l.floor_s;
    }
    Ok(l)
}

fn fly_case(
    bins: &Binaries,
    settings: &Settings,
    index: usize,
    total: usize,
    dir: &Path,
    seconds: u64,
    stop: &Stop,
) -> Result<CaseResult, BenchError> {
    let name = settings.name();
    let domain = domain::unique(&format!("c{index}"))?;
    rt::say!(
        "pipeline [{}/{total}] {name}: flying {seconds} s on domain {domain}",
        index + 1
    );
    let mut result = CaseResult {
        name: name.clone(),
        settings: *settings,
        domain: domain.name().to_string(),
        cpu: None,
        summary: None,
        error: None,
    };
    let case = Flight {
        bins,
        settings,
        domain: &domain,
        dir: &dir.join(&name),
        mode: flight::Mode::RealTime { seconds },
    };
    match flight::fly(&case, stop) {
        Ok((summary, cpu)) => {
            let us = |ns: u64| ns as f64 / 1e3;
            rt::say!(
                "  round trip p50 {:.1} µs p99 {:.1} µs, jitter p99.9 {:.1} µs, misses {:.3} %, CPU plant {:.1} % controller {:.1} %",
                us(summary.latency_ns.p50),
                us(summary.latency_ns.p99),
                us(summary.period_jitter_ns.p999),
                100.0 * summary.deadline_miss_rate,
                100.0 * cpu.plant.share,
                100.0 * cpu.controller.share
            );
            result.cpu = Some(cpu);
            result.summary = Some(summary);
        }
        Err(BenchError::Interrupted) => return Err(BenchError::Interrupted),
        Err(e) => {
            rt::say!("  failed: {e}");
            result.error = Some(e.to_string());
        }
    }
    Ok(result)
}
