//! `quadloop`: the launcher of the real-time pipeline (`scripts/launch.sh` calls it).

use std::path::PathBuf;
use std::process::ExitCode;

use bus::{DEFAULT_DOMAIN, Domain};
use clap::{Args, Parser, Subcommand};
use quadloop::{
    Hosts, LaunchConfig, READY_TIMEOUT_S, REMOTE_READY_TIMEOUT_S, Verdict, fresh_run_dir, launch,
    opt,
};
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
    /// astsmc, pid or bsmc [default: astsmc].
    #[arg(long, value_name = "KIND")]
    controller: Option<String>,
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
    /// Do not rehearse each period's round trip before its deadline (the plant's warm-up ping).
    #[arg(long)]
    no_warm_up: bool,
    /// A share of late periods (deadline misses and missed ticks, over the ticks flown) above this
    /// (0.01 is 1 %) makes the flight corrupted (exit code 8).
    #[arg(long, allow_negative_numbers = true)]
    max_miss_rate: Option<f64>,
    /// Flight log: mcap (flight.mcap, for Foxglove and PlotJuggler), csv (samples.csv), or both
    /// [default: mcap].
    #[arg(long, value_parser = ["mcap", "csv", "both"])]
    record: Option<String>,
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
    /// Which processes run on this host: all (one host, shared memory), plant (plant and
    /// monitor; the controller on another host, through a quadloop-bridge) or controller (the
    /// controller and its bridge, for a plant on another host). docs/distributed.md.
    #[arg(long, value_enum, default_value_t = Side::All)]
    side: Side,
    /// Two hosts: this side's bridge accepts the other side's on this Zenoh endpoint, e.g.
    /// tcp/10.0.0.2:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Two hosts: this side's bridge connects to the other side's at this endpoint (repeatable;
    /// retried until it answers).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Two hosts: the name both bridges share [default: the domain].
    #[arg(long)]
    link: Option<String>,
    /// Two hosts: a Zenoh JSON5 configuration for the bridge (TLS, access control).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Two hosts: the other bridge silent this long counts as gone, ms [default: the bridge's].
    #[arg(long, allow_negative_numbers = true)]
    lease_ms: Option<String>,
    /// Two hosts: pause between the bridge's connection attempts, ms [default: the bridge's].
    #[arg(long, allow_negative_numbers = true)]
    retry_ms: Option<String>,
    /// How long the plant waits for controller and monitor to be on the bus, s [default: 10, or
    /// 60 on the plant's side of two hosts, where the other side may start later].
    #[arg(long, allow_negative_numbers = true)]
    ready_timeout: Option<String>,
}

/// The controller a launch flies unless told otherwise.
const DEFAULT_CONTROLLER: &str = "astsmc";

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
            // The controller's side has no monitor: its report is the controller's closing line.
            let (report, last_line) = match config.hosts {
                Hosts::ControllerSide { .. } => ("controller.log", true),
                _ => ("summary.txt", false),
            };
            match std::fs::read_to_string(config.out_dir.join(report)) {
                Ok(text) if last_line => {
                    rt::show!("{}\n", text.lines().last().unwrap_or_default())
                }
                Ok(text) => rt::show!("{text}"),
                Err(e) => rt::say!("launch: no {report}: {e}"),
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

/// `--side`: which processes of the flight run on this host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Side {
    All,
    Plant,
    Controller,
}

impl Side {
    fn name(self) -> &'static str {
        match self {
            Side::All => "all",
            Side::Plant => "plant",
            Side::Controller => "controller",
        }
    }
}

/// Which processes run here, and the bridge's arguments on a side of two hosts; what does not
/// belong to this side is refused, naming the flag.
fn hosts(a: &LaunchArgs, rt_priority: Option<&str>) -> Result<Hosts, String> {
    let link_flags = [
        ("--listen", !a.listen.is_empty()),
        ("--connect", !a.connect.is_empty()),
        ("--link", a.link.is_some()),
        ("--zenoh-config", a.zenoh_config.is_some()),
        ("--lease-ms", a.lease_ms.is_some()),
        ("--retry-ms", a.retry_ms.is_some()),
    ];
    if a.side == Side::All {
        if let Some((flag, _)) = link_flags.iter().find(|(_, given)| *given) {
            return Err(format!(
                "{flag}: only for a flight over two hosts (--side plant or --side controller)"
            ));
        }
        return Ok(Hosts::One);
    }
    if a.listen.is_empty() && a.connect.is_empty() {
        return Err(format!(
            "--side {}: needs --connect ENDPOINT or --listen ENDPOINT (where the other host's \
             bridge is, or where this one accepts it)",
            a.side.name()
        ));
    }
    let (not_here, other) = if a.side == Side::Plant {
        (
            vec![
                ("--controller", a.controller.is_some()),
                ("--gains", a.gains.is_some()),
            ],
            "controller",
        )
    } else {
        (
            vec![
                ("--duration", a.duration.is_some()),
                ("--lockstep", a.lockstep),
                ("--max-miss-rate", a.max_miss_rate.is_some()),
                ("--foxglove", a.foxglove.is_some()),
                ("--command-budget-us", a.command_budget_us.is_some()),
                ("--ready-timeout", a.ready_timeout.is_some()),
                ("--record", a.record.is_some()),
            ],
            "plant",
        )
    };
    if let Some((flag, _)) = not_here.iter().find(|(_, given)| *given) {
        return Err(format!(
            "{flag}: belongs to the {other}'s side (this is --side {})",
            a.side.name()
        ));
    }
    let mut bridge = vec![opt("side", a.side.name())];
    bridge.extend(a.listen.iter().map(|e| opt("listen", e)));
    bridge.extend(a.connect.iter().map(|e| opt("connect", e)));
    if let Some(l) = &a.link {
        bridge.push(opt("link", l));
    }
    if let Some(f) = &a.zenoh_config {
        bridge.push(opt("zenoh-config", f.display()));
    }
    for (flag, value) in [("lease-ms", &a.lease_ms), ("retry-ms", &a.retry_ms)] {
        if let Some(v) = value {
            bridge.push(opt(flag, v));
        }
    }
    if let Some(p) = rt_priority {
        bridge.push(opt("rt-priority", p));
    }
    Ok(if a.side == Side::Plant {
        Hosts::PlantSide {
            bridge_args: bridge,
        }
    } else {
        Hosts::ControllerSide {
            bridge_args: bridge,
        }
    })
}

fn configure(a: LaunchArgs) -> Result<LaunchConfig, String> {
    let domain = Domain::new(&a.domain).map_err(|e| format!("--domain: {e}"))?;
    // Lockstep has no deadlines, and SCHED_FIFO spinning would starve the monitor of the CPUs.
    let rt_priority = a
        .rt_priority
        .clone()
        .or_else(|| a.lockstep.then(|| "0".to_string()));
    let hosts = hosts(&a, rt_priority.as_deref())?;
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
    let flight_s = flight_s
        .map(|s| s.duration_s)
        .filter(|_| !matches!(hosts, Hosts::ControllerSide { .. }));
    let description = format!(
        "{} on {}, wait {}{}{}",
        match hosts {
            Hosts::PlantSide { .. } => "a remote controller",
            _ => a.controller.as_deref().unwrap_or(DEFAULT_CONTROLLER),
        },
        a.scenario,
        a.wait,
        if a.lockstep { ", lockstep" } else { "" },
        match hosts {
            Hosts::One => "",
            Hosts::PlantSide { .. } => ", the plant's side",
            Hosts::ControllerSide { .. } => ", the controller's side (plant on another host)",
        }
    );
    let mut plant = vec![opt("scenario", &a.scenario), "--await-monitor".into()];
    if let Some(b) = &a.command_budget_us {
        plant.push(opt("command-budget-us", b));
    }
    if a.no_warm_up {
        plant.push("--no-warm-up".into());
    }
    let mut controller = vec![
        opt(
            "controller",
            a.controller.as_deref().unwrap_or(DEFAULT_CONTROLLER),
        ),
        opt("scenario", &a.scenario),
    ];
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
    // Always given, so that the launcher knows how long the plant may wait before it flies (a
    // value the plant refuses is named by its check).
    let ready_default = match hosts {
        Hosts::PlantSide { .. } => REMOTE_READY_TIMEOUT_S,
        _ => READY_TIMEOUT_S,
    };
    let ready_timeout = a.ready_timeout.clone().unwrap_or(ready_default.to_string());
    let ready_s = ready_timeout.parse().unwrap_or(ready_default);
    plant.push(opt("ready-timeout", ready_timeout));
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
    let mut monitor = vec![opt("record", a.record.as_deref().unwrap_or("mcap"))];
    if let Some(r) = a.max_miss_rate {
        monitor.push(opt("max-miss-rate", r));
    }
    if let Some(addr) = &a.foxglove {
        monitor.push(opt("foxglove", addr));
    }
    Ok(LaunchConfig {
        domain,
        hosts,
        description,
        bin_dir,
        out_dir,
        latest_link_in,
        flight_s,
        ready_s,
        plant_args: plant,
        controller_args: controller,
        monitor_args: monitor,
    })
}
