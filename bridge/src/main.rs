//! `quadloop-bridge`: relays a domain's topics to a quadloop host elsewhere, over Zenoh.

use std::path::PathBuf;
use std::process::ExitCode;

use bridge::{BridgeConfig, LinkConfig, Side};
use bus::{DEFAULT_DOMAIN, Domain};
use clap::Parser;
use rt::RtArgs;

/// Relays this host's half of a domain to the other half, over Zenoh (TCP, explicit endpoints,
/// no discovery). See docs/distributed.md.
#[derive(Parser)]
#[command(name = "quadloop-bridge", version)]
struct Cli {
    /// Which processes run on this host: plant (relays states out, commands in; stands in for
    /// the remote controller), controller (the reverse), tuner (jobs and candidates out,
    /// fitness in; stands in for the remote workers) or workers (the reverse).
    #[arg(long)]
    side: String,
    /// This host's iceoryx2 domain.
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// The name both bridges share [default: the domain].
    #[arg(long)]
    link: Option<String>,
    /// Accept the other bridge on this endpoint, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Connect to the other bridge at this endpoint (repeatable; retried while unreachable).
    #[arg(long)]
    connect: Vec<String>,
    /// The other bridge silent this long counts as gone, ms.
    #[arg(long, default_value_t = bridge::link::DEFAULT_LEASE_MS)]
    lease_ms: u64,
    /// Pause between connection attempts, ms.
    #[arg(long, default_value_t = bridge::link::DEFAULT_RETRY_MS)]
    retry_ms: u64,
    /// A Zenoh JSON5 configuration to start from (TLS, access control); the flags above win,
    /// and multicast scouting stays off.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Check the arguments, then exit.
    #[arg(long)]
    check: bool,
    #[command(flatten)]
    rt: RtArgs,
}

fn configure(cli: &Cli) -> Result<BridgeConfig, bridge::BridgeError> {
    let invalid =
        |field: &'static str| move |reason: String| bridge::BridgeError::Config { field, reason };
    let side = Side::parse(&cli.side).ok_or_else(|| {
        invalid("--side")(format!(
            "`{}`: expected plant, controller, tuner or workers",
            cli.side
        ))
    })?;
    let domain = Domain::new(&cli.domain).map_err(|e| invalid("--domain")(e.to_string()))?;
    let mut link = LinkConfig::new(cli.link.as_deref().unwrap_or(domain.name()));
    link.listen = cli.listen.clone();
    link.connect = cli.connect.clone();
    link.lease_ms = cli.lease_ms;
    link.retry_ms = cli.retry_ms;
    link.zenoh_config = cli.zenoh_config.clone();
    link.validate()?;
    link.zenoh()?;
    Ok(BridgeConfig { domain, side, link })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    rt::loop_process_main(
        "quadloop-bridge",
        configure(&cli),
        cli.check,
        |_| cli.rt.options(),
        |config, stop| bridge::run(config, stop).map(|report| report.to_string().into()),
    )
}
