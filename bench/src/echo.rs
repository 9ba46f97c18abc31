//! The far side of the transport benchmark: a process of its own (the bench re-executed) that
//! answers every ping at once, and on the farewell prints the CPU time and wall time it spent
//! answering on stdout for the initiator to read.

use std::io::Read;

use bus::{CommandSample, Domain, StateSample};

use crate::error::BenchError;
use crate::link::{self, IceoryxLink, Link, SILENCE_NS, SocketLink, Transport};

pub struct EchoConfig {
    pub transport: Transport,
    /// The initiator's end: a domain for iceoryx2, an abstract socket name, or `host:port`.
    pub address: String,
    pub cpu: Option<usize>,
}

pub fn run(config: &EchoConfig) -> Result<(), BenchError> {
    // Holding /dev/cpu_dma_latency (system-wide, so for the initiator too) as plant and
    // controller do by default: an event wake-up is then what the pipeline pays for one.
    let (_rt, warnings) = rt::RtOptions {
        cpu: config.cpu,
        timer_slack_ns: Some(1),
        no_idle_states: true,
        ..rt::RtOptions::default()
    }
    .apply();
    for w in warnings {
        rt::say!("quadloop-bench echo: warning: {w}");
    }
    let t = config.transport;
    let report = match t.strategy() {
        Some(strategy) => {
            let domain = Domain::new(&config.address)?;
            serve(
                t,
                &IceoryxLink::<CommandSample, StateSample>::open(&domain, "echo", strategy)?,
            )?
        }
        None if t == Transport::UnixDatagram => {
            serve(t, &SocketLink::new(link::unix_echo(&config.address)?, t))?
        }
        None => serve(t, &SocketLink::new(link::udp_echo(&config.address)?, t))?,
    };
    rt::show!("{} {}\n", report.cpu_ns, report.wall_ns);
    Ok(())
}

/// What the echo spent from its announcement to the farewell.
#[derive(Debug, Clone, Copy)]
pub struct EchoReport {
    pub cpu_ns: u64,
    pub wall_ns: u64,
}

/// Announces itself and answers until the farewell.
fn serve(
    transport: Transport,
    link: &impl Link<CommandSample, StateSample>,
) -> Result<EchoReport, BenchError> {
    link.send(&link::ready())?;
    let (cpu_start, wall_start) = (rt::cpu_time_ns(), rt::now_ns());
    loop {
        let Some(state) = link.recv(rt::now_ns() + SILENCE_NS)? else {
            return Err(BenchError::Protocol {
                transport: transport.name(),
                detail: format!(
                    "echo: no ping for {} s; is the initiator gone?",
                    SILENCE_NS / 1_000_000_000
                ),
            });
        };
        if state.is_end_of_run() {
            return Ok(EchoReport {
                cpu_ns: rt::cpu_time_ns() - cpu_start,
                wall_ns: rt::now_ns() - wall_start,
            });
        }
        link.send(&CommandSample::answering(&state))?;
        link.tidy()?;
    }
}

/// What an echo printed.
pub fn read_report(
    transport: Transport,
    stdout: Option<impl Read>,
) -> Result<EchoReport, BenchError> {
    let mut text = String::new();
    if let Some(mut out) = stdout {
        out.read_to_string(&mut text)
            .map_err(BenchError::io("reading the echo's report"))?;
    }
    let mut fields = text.split_whitespace().map(str::parse::<u64>);
    match (fields.next(), fields.next(), fields.next()) {
        (Some(Ok(cpu_ns)), Some(Ok(wall_ns)), None) => Ok(EchoReport { cpu_ns, wall_ns }),
        _ => Err(BenchError::Protocol {
            transport: transport.name(),
            detail: format!(
                "the echo reported `{}`, expected its CPU and wall time",
                text.trim()
            ),
        }),
    }
}
