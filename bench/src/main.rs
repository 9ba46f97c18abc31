//! `quadloop-bench`: latency benchmarks of quadloop's transports and of its real-time pipeline,
//! with the machine's own floor (cyclictest) measured in the same run.

mod cyclictest;
mod domain;
mod echo;
mod error;
mod flight;
mod link;
mod load;
mod machine;
mod matrix;
mod output;
mod pipeline;
mod plot;
mod report;
mod transport;
mod wire;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, value_parser};

use crate::error::BenchError;
use crate::link::Transport;
use crate::machine::Machine;
use crate::pipeline::PipelineConfig;
use crate::transport::TransportConfig;
use supervisor::Stop;

/// Latency benchmarks for quadloop: its transports side by side, its 2 ms pipeline under each
/// setting, and cyclictest's floor on the same machine.
///
/// Every figure goes to OUT (default runs/<UTC timestamp>-bench/) as JSON, markdown,
/// .hgrm files and charts; the tables are printed on stdout, progress on stderr. Ctrl-C stops
/// and reaps every process the bench started and cleans its iceoryx2 domains. Exit code: 0 when
/// done, 2 for bad arguments, 1 when something failed, 130 when interrupted.
#[derive(Parser)]
#[command(name = "quadloop-bench", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The same state/command ping-pong between two processes over iceoryx2 (polling, then
    /// event wake-ups), Unix datagram sockets and UDP on loopback: round-trip percentiles, CPU
    /// time of each side, ratios against iceoryx2.
    Transport(TransportCmd),
    /// The real 2 ms pipeline (plant, controller, monitor) under a matrix of wait strategy,
    /// pinning, timer slack, scheduling policy and machine load, beside cyclictest idle and
    /// loaded under each policy, the iceoryx2 round trip, and the lockstep episode.
    /// Needs the release binaries of plant, controller and monitor next to this one, and
    /// cyclictest and stress-ng (scripts/setup.sh --bench).
    Pipeline(PipelineCmd),
    /// Both benchmarks, then a combined report (report.md, report.json).
    All(AllCmd),
    /// The far side of `transport`; the bench starts it itself.
    #[command(hide = true)]
    Echo(EchoCmd),
}

#[derive(Args)]
struct TransportArgs {
    /// Round trips recorded per transport.
    #[arg(long, default_value_t = 20_000, value_parser = value_parser!(u64).range(1..=100_000_000))]
    samples: u64,
    /// Round trips before those, not recorded.
    #[arg(long, default_value_t = 1000, value_parser = value_parser!(u64).range(0..=100_000_000))]
    warmup: u64,
    /// Time between pings, µs; 0 sends the next ping as soon as the answer is in.
    #[arg(long, default_value_t = 0, value_parser = value_parser!(u64).range(0..=1_000_000))]
    period_us: u64,
}

#[derive(Args)]
struct PipelineArgs {
    /// Length of each flight and of each cyclictest run, s.
    #[arg(long, default_value_t = 20, value_parser = value_parser!(u64).range(1..=3600))]
    duration: u64,
    /// Fly 9 cases (the default settings idle and loaded, each beside SCHED_OTHER and without
    /// the warm-up ping, with idle states allowed, and the event and spin waits) instead of the
    /// full matrix of 51.
    #[arg(long)]
    quick: bool,
}

#[derive(Args)]
struct OutArgs {
    /// Output directory [default: runs/<UTC timestamp>-bench/].
    #[arg(long, value_parser = output::out_dir)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct TransportCmd {
    #[command(flatten)]
    transport: TransportArgs,
    #[command(flatten)]
    out: OutArgs,
}

#[derive(Args)]
struct PipelineCmd {
    #[command(flatten)]
    pipeline: PipelineArgs,
    #[command(flatten)]
    out: OutArgs,
}

#[derive(Args)]
struct AllCmd {
    #[command(flatten)]
    transport: TransportArgs,
    #[command(flatten)]
    pipeline: PipelineArgs,
    #[command(flatten)]
    out: OutArgs,
}

#[derive(Args)]
struct EchoCmd {
    #[arg(long)]
    transport: Transport,
    /// The initiator's end: an iceoryx2 domain, an abstract socket name, or host:port.
    #[arg(long)]
    address: String,
    #[arg(long)]
    cpu: Option<usize>,
}

impl TransportArgs {
    fn config(&self) -> TransportConfig {
        TransportConfig {
            samples: self.samples,
            warmup: self.warmup,
            period_ns: self.period_us * 1000,
        }
    }
}

impl PipelineArgs {
    fn config(&self) -> PipelineConfig {
        PipelineConfig {
            seconds: self.duration,
            quick: self.quick,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Cmd::Echo(e) = &cli.command {
        let config = echo::EchoConfig {
            transport: e.transport,
            address: e.address.clone(),
            cpu: e.cpu,
        };
        return match echo::run(&config) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                rt::say!("quadloop-bench echo: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let stop = match Stop::install() {
        Ok(s) => s,
        Err(e) => {
            rt::say!("quadloop-bench: cannot handle signals: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result = match &cli.command {
        Cmd::Transport(c) => run_transport(&c.transport, &c.out, &stop),
        Cmd::Pipeline(c) => run_pipeline(&c.pipeline, &c.out, &stop),
        Cmd::All(c) => run_all(c, &stop),
        Cmd::Echo(_) => unreachable!("handled above"),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(_) if stop.is_set() => {
            rt::say!(
                "quadloop-bench: interrupted; every process it started is stopped and its domains cleaned"
            );
            ExitCode::from(130)
        }
        Err(e) => {
            rt::say!("quadloop-bench: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn run_transport(args: &TransportArgs, out: &OutArgs, stop: &Stop) -> Result<(), BenchError> {
    let dir = output::run_dir(out.out.as_deref())?;
    let machine = Machine::describe();
    let config = args.config();
    let results = transport::run(&config, stop)?;
    let report = report::transport(&dir, &machine, &command_line(), &config, &results)?;
    rt::show!("{}", report.markdown);
    rt::say!("quadloop-bench: wrote {}", dir.display());
    Ok(())
}

fn run_pipeline(args: &PipelineArgs, out: &OutArgs, stop: &Stop) -> Result<(), BenchError> {
    let dir = output::run_dir(out.out.as_deref())?;
    let machine = Machine::describe();
    let run = pipeline::run(&args.config(), &dir, stop)?;
    let report = report::pipeline(&dir, &machine, &command_line(), &run)?;
    rt::show!("{}", report.markdown);
    rt::say!("quadloop-bench: wrote {}", dir.display());
    failures(&run, &dir)
}

fn run_all(c: &AllCmd, stop: &Stop) -> Result<(), BenchError> {
    let dir = output::run_dir(c.out.out.as_deref())?;
    let machine = Machine::describe();
    let command = command_line();
    let config = c.transport.config();
    let results = transport::run(&config, stop)?;
    let transport = report::transport(&dir, &machine, &command, &config, &results)?;
    let run = pipeline::run(&c.pipeline.config(), &dir, stop)?;
    let pipeline = report::pipeline(&dir, &machine, &command, &run)?;
    report::combined(&dir, &machine, &transport, &pipeline)?;
    rt::show!("{}\n{}", transport.markdown, pipeline.markdown);
    rt::say!("quadloop-bench: wrote {}", dir.display());
    failures(&run, &dir)
}

fn failures(run: &pipeline::PipelineRun, dir: &std::path::Path) -> Result<(), BenchError> {
    match run.failures() {
        0 => Ok(()),
        failed => Err(BenchError::CasesFailed {
            failed,
            total: run.cases.len(),
            report: dir.join("pipeline.md"),
        }),
    }
}

/// How this benchmark was invoked, for the reports.
fn command_line() -> String {
    std::iter::once("quadloop-bench".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}
