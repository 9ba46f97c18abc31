//! `quadloop`: the launcher of the real-time pipeline (`scripts/launch.sh` calls it).

use std::path::PathBuf;
use std::process::ExitCode;

use bus::{DEFAULT_DOMAIN, Domain};
use clap::{Args, Parser, Subcommand};
use quadloop::{LaunchConfig, Verdict, fresh_run_dir, launch, opt};
use scenario::Scenario;
use supervisor::Stop;

#[derive(Parser)]
#[command(name = "quadloop", version, about = "quadloop's real-time pipeline")]
struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Subcommand)]
enum Commands {
    /// Flies a scenario (the paper's 10 s helix by default) through plant, controller and
    /// monitor processes and prints the monitor's summary. Exit code: 0 for a clean flight, 2
    /// for bad input (the field is named) or a domain in use, 130 when interrupted, the
    /// monitor's code when it judged the flight corrupted (docs/reliability.md), 1 when a
    /// process failed (it is named).
    Launch(LaunchArgs),
}

#[derive(Args)]
struct LaunchArgs {
    /// astsmc, pid or bsmc.
    #[arg(long, default_value = "astsmc")]
    controller: String,
    /// nominal, mass, disturbance, or a scenario TOML file.
    #[arg(long, default_value = "nominal")]
    scenario: String,
    /// Controller gains: a TOML file, or `paper` (default: the shipped gains).
    #[arg(long)]
    gains: Option<String>,
    /// Fly this many seconds instead of the scenario's duration.
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<String>,
    /// No wall clock: as fast as the bus allows.
    #[arg(long)]
    lockstep: bool,
    /// The iceoryx2 domain; launches on different domains never see each other, and one
    /// domain takes one launch at a time.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// Output directory [default: <runs>/<timestamp>/, with <runs>/latest pointing there].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where default output directories go.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// How plant and controller wait for samples: predictive, event or spin.
    #[arg(long, default_value = "predictive")]
    wait: String,
    /// Do not pin the plant to CPU 0 and the controller to CPU 1.
    #[arg(long)]
    no_pin: bool,
    /// Scheduling of plant and controller: auto (SCHED_FIFO where permitted, the processes'
    /// default), 0 (SCHED_OTHER) or a SCHED_FIFO priority 1..99.
    #[arg(long)]
    rt_priority: Option<String>,
    /// Do not hold /dev/cpu_dma_latency at 0 during the flight.
    #[arg(long)]
    allow_idle_states: bool,
    /// A deadline miss rate above this (0.01 is 1 %) makes the flight corrupted (exit code 8).
    #[arg(long, allow_negative_numbers = true)]
    max_miss_rate: Option<f64>,
    /// Flight log: mcap (flight.mcap, for Foxglove and PlotJuggler), csv (samples.csv), or both.
    #[arg(long, default_value = "mcap", value_parser = ["mcap", "csv", "both"])]
    record: String,
    /// Serve the flight live over Foxglove's WebSocket protocol on ADDR (host:port).
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_name = "ADDR")]
    foxglove: Option<String>,
    /// How long the plant waits for each command, µs [default: half the period].
    #[arg(long, allow_negative_numbers = true)]
    command_budget_us: Option<String>,
    /// Where plant, controller and monitor are [default: beside this binary, or
    /// $QUADLOOP_BIN_DIR].
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

fn main() -> ExitCode {
    let Commands::Launch(args) = Cli::parse().command;
    let stop = match Stop::install() {
        Ok(s) => s,
        Err(e) => {
            rt::say!("launch: cannot handle signals: {e}");
            return ExitCode::FAILURE;
        }
    };
    let config = match configure(args) {
        Ok(c) => c,
        Err(e) => {
            rt::say!("launch: {e}");
            return ExitCode::from(2);
        }
    };
    match launch(&config, &stop) {
        Ok(Verdict::Clean) => {
            match std::fs::read_to_string(config.out_dir.join("summary.txt")) {
                Ok(summary) => rt::show!("{summary}"),
                Err(e) => rt::say!("launch: no summary.txt: {e}"),
            }
            ExitCode::SUCCESS
        }
        Ok(v) => {
            if v == Verdict::Interrupted {
                rt::say!("launch: interrupted");
                if config.latest_link_in.is_some() {
                    // Interrupted during the checks: the default directory is still empty.
                    let _ = std::fs::remove_dir(&config.out_dir);
                }
            }
            ExitCode::from(v.exit_code())
        }
        Err(e) => {
            rt::say!("launch: {e}");
            if config.latest_link_in.is_some() {
                // The default directory made for a flight that never started (only if empty).
                let _ = std::fs::remove_dir(&config.out_dir);
            }
            ExitCode::from(e.exit_code())
        }
    }
}

fn configure(a: LaunchArgs) -> Result<LaunchConfig, String> {
    let domain = Domain::new(&a.domain).map_err(|e| format!("--domain: {e}"))?;
    if let Some(r) = a.max_miss_rate
        && !(0.0..=1.0).contains(&r)
    {
        return Err(format!("--max-miss-rate must be within 0..=1, got {r}"));
    }
    let bin_dir = match a
        .bin_dir
        .or_else(|| std::env::var_os("QUADLOOP_BIN_DIR").map(PathBuf::from))
    {
        Some(d) => d,
        None => std::env::current_exe()
            .ok()
            .and_then(|p| p.parent().map(PathBuf::from))
            .ok_or("cannot find the directory of this binary; give --bin-dir")?,
    };
    let (out_dir, latest_link_in) = match a.out {
        Some(out) => (out, None),
        None => {
            let stamp = chrono::Utc::now().format("%Y%m%d-%H%M%S").to_string();
            let dir = fresh_run_dir(&a.runs, &stamp)
                .map_err(|e| format!("--runs {}: {e}", a.runs.display()))?;
            (dir, Some(a.runs.clone()))
        }
    };
    // The flight's length bounds how long the plant may take; a scenario or duration the
    // plant will refuse leaves it unbounded here (the plant's check names the field).
    let flight_s = Scenario::load(&a.scenario)
        .ok()
        .and_then(|s| match &a.duration {
            Some(d) => d.parse().ok().and_then(|d| s.with_duration(d).ok()),
            None => Some(s),
        });
    let flight_s = flight_s.map(|s| s.duration_s);
    let description = format!(
        "{} on {}, wait {}{}",
        a.controller,
        a.scenario,
        a.wait,
        if a.lockstep { ", lockstep" } else { "" }
    );
    let mut plant = vec![opt("scenario", &a.scenario), "--await-monitor".into()];
    if let Some(b) = &a.command_budget_us {
        plant.push(opt("command-budget-us", b));
    }
    let mut controller = vec![
        opt("controller", &a.controller),
        opt("scenario", &a.scenario),
    ];
    // Lockstep has no deadlines, and SCHED_FIFO spinning would starve the monitor of the CPUs.
    let rt_priority = a
        .rt_priority
        .clone()
        .or_else(|| a.lockstep.then(|| "0".to_string()));
    for args in [&mut plant, &mut controller] {
        args.push(opt("wait", &a.wait));
        if let Some(p) = &rt_priority {
            args.push(opt("rt-priority", p));
        }
        if !a.allow_idle_states {
            args.push("--no-idle-states".into());
        }
    }
    if let Some(d) = &a.duration {
        plant.push(opt("duration", d));
    }
    if a.lockstep {
        plant.push("--lockstep".into());
    }
    if let Some(g) = &a.gains {
        controller.push(opt("gains", g));
    }
    let two_cpus = std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2);
    if !a.no_pin && two_cpus {
        plant.push(opt("cpu", 0));
        controller.push(opt("cpu", 1));
    }
    let mut monitor = vec![opt("record", &a.record)];
    if let Some(r) = a.max_miss_rate {
        monitor.push(opt("max-miss-rate", r));
    }
    if let Some(addr) = &a.foxglove {
        monitor.push(opt("foxglove", addr));
    }
    Ok(LaunchConfig {
        domain,
        description,
        bin_dir,
        out_dir,
        latest_link_in,
        flight_s,
        plant_args: plant,
        controller_args: controller,
        monitor_args: monitor,
    })
}
