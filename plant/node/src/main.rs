//! `plant`: the quadrotor model as a real-time process on the bus.

use std::process::ExitCode;
use std::time::Duration;

use bus::{DEFAULT_DOMAIN, Domain, WaitArgs};
use clap::Parser;
use plant_node::{self as node, PlantConfig};
use rt::RtArgs;
use scenario::Scenario;

#[global_allocator]
static ALLOCATOR: rt::CountingAllocator = rt::CountingAllocator;

/// The quadrotor plant: publishes its state every period and flies the controller's commands.
///
/// Exit code: 0 when it flew its scenario to its end (a serving plant: when it was stopped
/// between episodes), 3 when a signal stopped it before the end of the scenario or episode it
/// was flying, 2 for bad input, 1 for an error (the bus, peers not ready or a signal while
/// waiting for them, a lockstep stall).
#[derive(Parser)]
#[command(name = "plant", version)]
struct Cli {
    /// The launch's name; processes talk only within their domain.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// nominal, mass, disturbance, or a scenario TOML file.
    #[arg(long, default_value = "nominal")]
    scenario: String,
    /// Fly this long instead of the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// No wall clock: publish, wait for the command, step, as fast as the bus allows.
    #[arg(long)]
    lockstep: bool,
    /// Fly the scenario once for each episode request on the bus (implies --lockstep), until
    /// stopped: the PSO's pipeline route.
    #[arg(long)]
    serve: bool,
    /// How long after a state its command may arrive before the last one is held, µs (less
    /// than the period) [default: half the period, 1000 at the paper's 2 ms].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    command_budget_us: Option<u64>,
    /// Without a fresh command for this long, the failsafe (hover, then land) flies, ms.
    #[arg(long, default_value_t = 250, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    command_timeout_ms: u64,
    /// Consecutive fresh commands from a live controller that end the failsafe.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    recovery_commands: u32,
    /// Time over which the vehicle is blended back from the failsafe to the controller, ms.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    handover_ms: u64,
    /// Also wait for the monitor before flying, so that it sees every sample.
    #[arg(long)]
    await_monitor: bool,
    /// Give up if the controller (and monitor) are not on the bus after this long, s.
    #[arg(long, default_value_t = 10.0)]
    ready_timeout: f64,
    /// Wake up to this long before each deadline and spin to it, µs (the lead is learnt from
    /// how late the plant's wake-ups are, up to this; at most 1000); 0 sleeps to the deadline
    /// itself.
    #[arg(long, default_value_t = 150, value_parser = clap::value_parser!(u64).range(0..=bus::MAX_LEAD_US))]
    wake_lead_us: u64,
    /// Do not rehearse each period's round trip in the lead before its deadline (the warm-up
    /// ping, docs/pipeline.md): the loop's path then starts each period cold.
    #[arg(long)]
    no_warm_up: bool,
    /// Check the arguments and the scenario, then exit without flying.
    #[arg(long)]
    check: bool,
    #[command(flatten)]
    rt: RtArgs,
    #[command(flatten)]
    wait: WaitArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    rt::loop_process_main(
        "plant",
        configure(&cli),
        cli.check,
        |config| {
            let mut options = cli.rt.options();
            // Lockstep has no deadlines, and SCHED_FIFO spinning would starve its observers (the
            // monitor, the tuner) of the CPUs: unless a priority is given, it runs on SCHED_OTHER.
            if config.lockstep && options.scheduling == rt::Scheduling::Auto {
                options.scheduling = rt::Scheduling::Other;
            }
            options
        },
        |config, stop| {
            node::run(config, stop).map(|r| rt::Closing {
                line: summary(config, &r),
                code: if r.stopped_early {
                    rt::EXIT_STOPPED_MID_RUN
                } else {
                    0
                },
            })
        },
    )
}

/// The plant's last line: what it flew and how the loop kept time.
fn summary(config: &PlantConfig, r: &node::PlantReport) -> String {
    format!(
        "{}{} ticks, {} states published, {} deadline misses, {} missed ticks, {} stalls (longest {:.1} ms, flown by the watchdog), {} warm-up pings answered of {}, {} allocations in the loop, peak RSS {:.1} MB{}",
        if config.serve {
            format!("{} episodes, ", r.episodes)
        } else {
            String::new()
        },
        r.ticks,
        r.published,
        r.deadline_misses,
        r.missed_ticks,
        r.stalls,
        r.longest_stall_ns as f64 / 1e6,
        r.warm_up_answers,
        r.warm_up_pings,
        r.loop_allocations,
        rt::peak_rss_bytes().unwrap_or(0) as f64 / 1e6,
        if r.stopped_early && config.serve {
            " (stopped by signal in the middle of an episode)"
        } else if r.stopped_early {
            " (stopped by signal before the end of its scenario)"
        } else {
            ""
        }
    )
}

fn configure(cli: &Cli) -> Result<PlantConfig, String> {
    let domain = Domain::new(&cli.domain).map_err(|e| format!("--domain: {e}"))?;
    let mut scenario = Scenario::load(&cli.scenario).map_err(|e| e.to_string())?;
    if let Some(d) = cli.duration {
        scenario = scenario.with_duration(d).map_err(|e| e.to_string())?;
    }
    // At most a day, the longest flight: `Duration` would overflow on absurd values.
    if !(cli.ready_timeout > 0.0 && cli.ready_timeout <= 86_400.0) {
        return Err(format!(
            "--ready-timeout must be within (0, 86400] s, got {}",
            cli.ready_timeout
        ));
    }
    let period_us = (scenario.dt_s * 1e6).round() as u64;
    let command_budget_us = cli.command_budget_us.unwrap_or((period_us / 2).max(1));
    if command_budget_us >= period_us {
        return Err(format!(
            "--command-budget-us must be within 1..{period_us} (the period), got {}",
            command_budget_us
        ));
    }
    if cli.command_timeout_ms * 1000 <= command_budget_us {
        return Err(format!(
            "--command-timeout-ms must exceed the command budget ({} µs), got {} ms",
            command_budget_us, cli.command_timeout_ms
        ));
    }
    Ok(PlantConfig {
        domain,
        scenario,
        lockstep: cli.lockstep || cli.serve,
        serve: cli.serve,
        command_budget_ns: command_budget_us * 1000,
        command_timeout_ns: cli.command_timeout_ms * 1_000_000,
        recovery_commands: cli.recovery_commands,
        handover_periods: ((cli.handover_ms * 1000) / period_us).max(1) as u32,
        lockstep_timeout_ns: 5_000_000_000,
        waiter: cli.wait.waiter(),
        wake_lead_ns: cli.wake_lead_us * 1000,
        warm_up: !cli.no_warm_up,
        await_monitor: cli.await_monitor,
        ready_timeout: Duration::from_secs_f64(cli.ready_timeout),
    })
}
