//! `monitor`: watches a domain's loop and reports latency, jitter, losses and tracking.

use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use bus::{DEFAULT_DOMAIN, Domain};
use clap::Parser;
use monitor_node::{self as node, MonitorConfig};

/// Watches the plant-controller loop on a domain from off its path; writes summary.json,
/// latency.hgrm, samples.csv and plots when the flight ends or on SIGINT/SIGTERM.
#[derive(Parser)]
#[command(name = "monitor", version)]
struct Cli {
    /// The launch's name; processes talk only within their domain.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// Output directory [default: runs/<timestamp>-monitor/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds between status lines; 0 for none.
    #[arg(long, default_value_t = 1.0)]
    status_every: f64,
    /// Faults are injected on purpose (the chaos runner): a failsafe or a restarted process does
    /// not make the flight corrupted, and a plant that leaves the bus is waited for (without it,
    /// the watch ends `incomplete`, `plant_left`).
    #[arg(long)]
    expect_faults: bool,
    /// A share of late periods (deadline misses and missed ticks, over the ticks flown) above this
    /// (0.01 is 1 %) makes the flight corrupted (exit code 8).
    #[arg(long)]
    max_miss_rate: Option<f64>,
    /// Flight log: mcap (flight.mcap, for Foxglove and PlotJuggler), csv (samples.csv), or both.
    #[arg(long, default_value = "mcap")]
    record: flightlog::Record,
    /// Serve the flight live over Foxglove's WebSocket protocol on ADDR (host:port).
    #[arg(long, num_args = 0..=1, default_missing_value = flightlog::DEFAULT_LIVE_ADDR, value_name = "ADDR")]
    foxglove: Option<String>,
    /// Do not watch: remove what dead processes of the domain left in shared memory, report
    /// what remains (exit code 1 if anything does), and exit.
    #[arg(long)]
    cleanup: bool,
    /// Check the arguments and exit (0 if they are good, 2 naming the bad one).
    #[arg(long)]
    check: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let domain = match Domain::new(&cli.domain) {
        Ok(d) => d,
        Err(e) => {
            rt::say!("monitor: --domain: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.cleanup {
        return cleanup(&domain);
    }
    if !(cli.status_every >= 0.0 && cli.status_every <= 86_400.0) {
        rt::say!(
            "monitor: --status-every must be within [0, 86400] s, got {}",
            cli.status_every
        );
        return ExitCode::from(2);
    }
    let out_dir = cli.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-monitor",
            chrono::Utc::now().format("%Y%m%d-%H%M%S")
        ))
    });
    if let Some(r) = cli.max_miss_rate
        && !(0.0..=1.0).contains(&r)
    {
        rt::say!("monitor: --max-miss-rate must be within 0..=1, got {r}");
        return ExitCode::from(2);
    }
    if let Some(addr) = &cli.foxglove
        && let Err(e) = addr.to_socket_addrs()
    {
        rt::say!("monitor: --foxglove {addr}: {e}");
        return ExitCode::from(2);
    }
    if cli.check {
        return ExitCode::SUCCESS;
    }
    let stop = rt::stop_on_signals();
    let config = MonitorConfig {
        expect_faults: cli.expect_faults,
        max_miss_rate: cli.max_miss_rate,
        domain,
        out_dir,
        status_every: (cli.status_every > 0.0).then(|| Duration::from_secs_f64(cli.status_every)),
        record: cli.record,
        foxglove: cli.foxglove,
    };
    match node::run(&config, &stop) {
        Ok(finished) => {
            rt::show!("{}", monitor::report::summary_table(&finished.summary));
            rt::say!(
                "monitor: wrote {}, peak RSS {:.1} MB",
                finished.dir.display(),
                rt::peak_rss_bytes().unwrap_or(0) as f64 / 1e6
            );
            let reasons = &finished.summary.reasons;
            for r in reasons {
                rt::say!("monitor: corrupted flight: {:?}: {}", r.kind, r.detail);
            }
            reasons
                .first()
                .map_or(ExitCode::SUCCESS, |r| ExitCode::from(r.kind.exit_code()))
        }
        Err(e) => {
            rt::say!("monitor: {e}");
            ExitCode::FAILURE
        }
    }
}

fn cleanup(domain: &Domain) -> ExitCode {
    match bus::cleanup::remove_leftovers(domain) {
        Ok(left) if left.alive_nodes == 0 && left.remaining_files.is_empty() => ExitCode::SUCCESS,
        Ok(left) => {
            if left.alive_nodes > 0 {
                rt::say!(
                    "monitor: {} node(s) of domain `{domain}` are still alive; nothing removed",
                    left.alive_nodes
                );
            }
            for f in &left.remaining_files {
                rt::say!("monitor: left behind: {}", f.display());
            }
            ExitCode::FAILURE
        }
        Err(e) => {
            rt::say!("monitor: {e}");
            ExitCode::FAILURE
        }
    }
}
