//! The pipeline benchmark: the real 2 ms loop flown under each setting, and cyclictest on the
//! same machine in the same run, idle and loaded, as the floor to compare it with.

use std::path::Path;

use monitor::Summary;
use serde::Serialize;

use crate::cyclictest::{self, Wakeups};
use crate::domain;
use crate::error::BenchError;
use crate::flight::{self, Binaries, FlightCpu};
use crate::load::{self, Load};
use crate::matrix::{self, Settings};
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

/// cyclictest on one machine state.
#[derive(Debug, Clone, Serialize)]
pub struct Floor {
    pub machine: &'static str,
    pub wakeups: Wakeups,
}

#[derive(Debug, Clone, Serialize)]
pub struct PipelineRun {
    pub config: PipelineConfig,
    pub load: &'static str,
    pub cyclictest: Vec<Floor>,
    pub cases: Vec<CaseResult>,
}

impl PipelineRun {
    pub fn floor(&self, machine: &str) -> Option<&Wakeups> {
        self.cyclictest
            .iter()
            .find(|f| f.machine == machine)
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
    let mut run = PipelineRun {
        config: *config,
        load: load::DESCRIPTION,
        cyclictest: Vec::new(),
        cases: Vec::new(),
    };
    let s = config.seconds;
    for loaded in [false, true] {
        let machine = Settings::default_on(loaded).machine();
        eprintln!("pipeline: cyclictest on the {machine} machine, {s} s");
        let log = dir.join("stress-ng-cyclictest.log");
        let load = if loaded {
            Some(Load::start(s + 5, &log)?)
        } else {
            None
        };
        let measured = cyclictest::run(s, &dir.join(format!("cyclictest-{machine}.txt")), stop);
        let unloaded = load.map_or(Ok(()), |l| l.stop(&log));
        let wakeups = measured?;
        unloaded?;
        eprintln!(
            "  wake-up latency p50 {} µs, p99.9 {} µs, max {} µs; {:.3} % late by more than 1 ms",
            wakeups.p50_us,
            wakeups.p999_us,
            wakeups.max_us,
            100.0 * wakeups.late_share
        );
        run.cyclictest.push(Floor { machine, wakeups });
        for case in settings.iter().filter(|c| c.loaded == loaded) {
            let result = fly_case(&bins, case, run.cases.len(), settings.len(), dir, s, stop)?;
            run.cases.push(result);
        }
    }
    Ok(run)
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
    eprintln!(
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
    match flight::fly(bins, settings, &domain, &dir.join(&name), seconds, stop) {
        Ok((summary, cpu)) => {
            let us = |ns: u64| ns as f64 / 1e3;
            eprintln!(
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
            eprintln!("  failed: {e}");
            result.error = Some(e.to_string());
        }
    }
    Ok(result)
}
