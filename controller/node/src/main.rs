//! `controller`: a controller as a process on the bus.

use std::process::ExitCode;

use bus::{DEFAULT_DOMAIN, Domain, WaitArgs};
use clap::Parser;
use controller::{ControllerKind, Gains};
use controller_node::{self as node, ControllerConfig};
use rt::RtArgs;
use scenario::Scenario;

#[global_allocator]
static ALLOCATOR: rt::CountingAllocator = rt::CountingAllocator;

/// Answers every plant state on the bus with a command (U1..U4).
///
/// Exit code: 0 when the plant's run ended (END_OF_RUN) or the controller was stopped between
/// runs, 3 when a signal stopped it in the middle of a run it was flying, 2 for bad input, 1 for
/// an error.
#[derive(Parser)]
#[command(name = "controller", version)]
struct Cli {
    /// The launch's name; processes talk only within their domain.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// astsmc, pid or bsmc.
    #[arg(long, default_value = "astsmc", value_parser = parse_controller)]
    controller: ControllerKind,
    /// A gains TOML file, `default`, or `paper` (the paper's ASTSMC gains).
    #[arg(long)]
    gains: Option<String>,
    /// The scenario whose nominal vehicle and reference the controller uses: nominal, mass,
    /// disturbance, or a TOML file (the same as the plant's).
    #[arg(long, default_value = "nominal")]
    scenario: String,
    /// Check the arguments, gains and scenario, then exit.
    #[arg(long)]
    check: bool,
    #[command(flatten)]
    rt: RtArgs,
    #[command(flatten)]
    wait: WaitArgs,
}

fn parse_controller(s: &str) -> Result<ControllerKind, String> {
    s.parse().map_err(|e: scenario::ConfigError| e.to_string())
}

fn configure(cli: &Cli) -> Result<ControllerConfig, String> {
    Ok(ControllerConfig {
        domain: Domain::new(&cli.domain).map_err(|e| format!("--domain: {e}"))?,
        gains: Gains::load(cli.controller, cli.gains.as_deref())
            .map_err(|e| format!("--gains: {e}"))?,
        scenario: Scenario::load(&cli.scenario).map_err(|e| format!("--scenario: {e}"))?,
        waiter: cli.wait.waiter(),
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    rt::loop_process_main(
        "controller",
        configure(&cli),
        cli.check,
        |_| cli.rt.options(),
        |config, stop| {
            node::run(config, stop).map(|r| rt::Closing {
                code: if r.stopped_mid_run {
                    rt::EXIT_STOPPED_MID_RUN
                } else {
                    0
                },
                line: format!(
                    "{} commands over {} run(s), {} warm-up pings answered, {} allocations in the loop, peak RSS {:.1} MB{}",
                    r.commands,
                    r.runs,
                    r.warm_up_answers,
                    r.loop_allocations,
                    rt::peak_rss_bytes().unwrap_or(0) as f64 / 1e6,
                    if r.stopped_mid_run {
                        " (stopped by signal in the middle of a run)"
                    } else if r.ended {
                        ""
                    } else {
                        " (stopped by signal)"
                    }
                ),
            })
        },
    )
}
