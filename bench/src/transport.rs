//! The transport benchmark: the same state/command ping-pong between two processes over each
//! transport, measured by the same code on the initiating side.

use std::process::{Command, Stdio};

use bus::{CommandSample, Domain, StateSample, WaitStrategy};
use monitor::{LatencyHistogram, Percentiles};
use serde::Serialize;

use crate::domain;
use crate::echo;
use crate::error::BenchError;
use crate::link::{self, IceoryxLink, Link, SILENCE_NS, SocketLink, Transport};
use supervisor::Stop;
use supervisor::{Proc, Waited};

/// The initiator runs on this CPU, the echo on the next: each side has a core of its own, as the
/// pipeline's plant and controller do.
pub const INITIATOR_CPU: usize = 0;
pub const ECHO_CPU: usize = 1;

#[derive(Debug, Clone, Copy, Serialize)]
pub struct TransportConfig {
    /// Round trips recorded per transport.
    pub samples: u64,
    /// Round trips before those, not recorded (page faults, caches, first connections).
    pub warmup: u64,
    /// Pause between pings (absolute deadlines); 0 for back to back.
    pub period_ns: u64,
}

/// What one transport measured. CPU and wall times cover the whole exchange, warm-up included,
/// on each side; a share is a side's CPU time over its own wall time (1.0: one core busy).
#[derive(Debug, Clone, Serialize)]
pub struct TransportResult {
    pub name: &'static str,
    /// The iceoryx2 domain used (iceoryx2 transports only).
    pub domain: Option<String>,
    pub round_trip_ns: Percentiles,
    pub round_trips: u64,
    pub wall_ns: u64,
    pub initiator_cpu_ns: u64,
    pub echo_cpu_ns: u64,
    pub echo_wall_ns: u64,
    pub initiator_cpu_share: f64,
    pub echo_cpu_share: f64,
    /// Both sides together.
    pub cpu_per_round_trip_ns: f64,
    #[serde(skip)]
    pub histogram: LatencyHistogram,
}

/// Measures every transport in turn.
pub fn run(config: &TransportConfig, stop: &Stop) -> Result<Vec<TransportResult>, BenchError> {
    let mut results = Vec::new();
    for (i, t) in Transport::ALL.into_iter().enumerate() {
        rt::say!(
            "transport {}/{}: {} — {} round trips after {} warm-up, {}",
            i + 1,
            Transport::ALL.len(),
            t.name(),
            config.samples,
            config.warmup,
            pacing(config.period_ns)
        );
        // A thread of its own, so that pinning it and lowering its timer slack leave the rest
        // of the bench (and what it starts later) alone.
        let result = measure_one(t, config, stop)?;
        let p = &result.round_trip_ns;
        rt::say!(
            "  round trip p50 {:.2} µs, p99 {:.2} µs, max {:.1} µs; CPU initiator {:.0} %, echo {:.0} %",
            p.p50 as f64 / 1e3,
            p.p99 as f64 / 1e3,
            p.max as f64 / 1e3,
            100.0 * result.initiator_cpu_share,
            100.0 * result.echo_cpu_share
        );
        results.push(result);
    }
    Ok(results)
}

/// Measures one transport, in a thread of its own (see [`run`]).
pub fn measure_one(
    t: Transport,
    config: &TransportConfig,
    stop: &Stop,
) -> Result<TransportResult, BenchError> {
    std::thread::scope(|s| {
        s.spawn(|| measure(t, config, stop))
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    })
}

fn measure(
    t: Transport,
    config: &TransportConfig,
    stop: &Stop,
) -> Result<TransportResult, BenchError> {
    match t.strategy() {
        Some(strategy) => {
            let domain = domain::unique("t")?;
            let measured = measure_iceoryx(t, strategy, &domain, config, stop);
            let cleaned = domain::clean(&domain);
            let mut result = measured?;
            cleaned?;
            result.domain = Some(domain.name().to_string());
            Ok(result)
        }
        None if t == Transport::UnixDatagram => {
            let (socket, name) = link::unix_initiator()?;
            let mut echo = start_echo(t, &name)?;
            link::unix_accept(&socket)?;
            exchange(t, &SocketLink::new(socket, t), &mut echo, config, stop)
        }
        None => {
            let (socket, addr) = link::udp_initiator()?;
            let mut echo = start_echo(t, &addr.to_string())?;
            link::udp_accept(&socket)?;
            exchange(t, &SocketLink::new(socket, t), &mut echo, config, stop)
        }
    }
}

/// Returns with both ends closed and the echo reaped, whatever happened, so that the domain
/// can be cleaned.
fn measure_iceoryx(
    t: Transport,
    strategy: WaitStrategy,
    domain: &Domain,
    config: &TransportConfig,
    stop: &Stop,
) -> Result<TransportResult, BenchError> {
    let link = IceoryxLink::<StateSample, CommandSample>::open(domain, "initiator", strategy)?;
    let mut echo = start_echo(t, domain.name())?;
    link::expect_ready(t, link.recv(rt::now_ns() + SILENCE_NS)?)?;
    exchange(t, &link, &mut echo, config, stop)
}

/// Starts the bench itself as the echo side of `t`, answering at `address`, and then pins this
/// thread and lowers its timer slack (in that order: a child inherits its parent's CPU mask,
/// and the echo must be free to move to its own CPU).
fn start_echo(t: Transport, address: &str) -> Result<Proc, BenchError> {
    let exe = std::env::current_exe().map_err(BenchError::io("locating the bench executable"))?;
    let echo = Proc::spawn(
        "the echo process",
        Command::new(exe)
            .args(["echo", "--transport", t.name(), "--address", address])
            .args(["--cpu", &ECHO_CPU.to_string()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped()),
    )?;
    // Thread settings only: the thread ends with this transport's measurement.
    let (_, warnings) = rt::RtOptions {
        cpu: Some(INITIATOR_CPU),
        timer_slack_ns: Some(1),
        ..rt::RtOptions::default()
    }
    .apply();
    for w in warnings {
        rt::say!("quadloop-bench: warning: {w}");
    }
    Ok(echo)
}

/// The measured ping-pong, then the farewell and the echo's CPU report.
fn exchange(
    t: Transport,
    link: &impl Link<StateSample, CommandSample>,
    echo: &mut Proc,
    config: &TransportConfig,
    stop: &Stop,
) -> Result<TransportResult, BenchError> {
    let mut histogram = LatencyHistogram::default();
    let (cpu_start, wall_start) = (rt::cpu_time_ns(), rt::now_ns());
    let mut next_ns = wall_start;
    for seq in 0..config.warmup + config.samples {
        if stop.is_set() {
            return Err(BenchError::Interrupted);
        }
        if config.period_ns > 0 {
            // After a stall, start again from now rather than catch up back to back.
            next_ns = (next_ns + config.period_ns).max(rt::now_ns());
            rt::sleep_until_ns(next_ns);
        }
        let sent = rt::now_ns();
        link.send(&link::ping(seq, sent))?;
        match link.recv(sent + SILENCE_NS)? {
            Some(c) if c.header.state_seq == seq => {}
            Some(c) => {
                return Err(BenchError::Protocol {
                    transport: t.name(),
                    detail: format!(
                        "an answer to {} while waiting for {seq}",
                        c.header.state_seq
                    ),
                });
            }
            None => {
                return Err(BenchError::Protocol {
                    transport: t.name(),
                    detail: format!(
                        "no answer to ping {seq} within {} s",
                        SILENCE_NS / 1_000_000_000
                    ),
                });
            }
        }
        let round_trip = rt::now_ns() - sent;
        if seq >= config.warmup {
            histogram.record(round_trip);
        }
        link.tidy()?;
    }
    let (cpu_ns, wall_ns) = (rt::cpu_time_ns() - cpu_start, rt::now_ns() - wall_start);
    link.send(&link::farewell())?;
    match echo.wait(rt::now_ns() + SILENCE_NS, Some(stop))? {
        Waited::Exited => {}
        Waited::Deadline => {
            return Err(BenchError::Timeout {
                name: echo.name().to_string(),
                seconds: SILENCE_NS / 1_000_000_000,
            });
        }
        Waited::Stopped => return Err(BenchError::Interrupted),
    }
    let exit = echo.exit().expect("reaped by the wait");
    if !exit.success() {
        return Err(BenchError::Failed {
            name: echo.name().to_string(),
            status: exit.describe(),
            hint: None,
        });
    }
    let echo_side = echo::read_report(t, echo.take_stdout())?;
    let round_trips = config.warmup + config.samples;
    let share = |cpu: u64, wall: u64| cpu as f64 / wall.max(1) as f64;
    Ok(TransportResult {
        name: t.name(),
        domain: None,
        round_trip_ns: histogram.percentiles(),
        round_trips,
        wall_ns,
        initiator_cpu_ns: cpu_ns,
        echo_cpu_ns: echo_side.cpu_ns,
        echo_wall_ns: echo_side.wall_ns,
        initiator_cpu_share: share(cpu_ns, wall_ns),
        echo_cpu_share: share(echo_side.cpu_ns, echo_side.wall_ns),
        cpu_per_round_trip_ns: (cpu_ns + echo_side.cpu_ns) as f64 / round_trips as f64,
        histogram,
    })
}

/// How round trips are paced, in words: "back to back" or "one every N µs".
pub fn pacing(period_ns: u64) -> String {
    if period_ns == 0 {
        "back to back".to_string()
    } else {
        format!("one every {} µs", period_ns / 1000)
    }
}
