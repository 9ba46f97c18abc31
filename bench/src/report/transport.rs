//! The transport benchmark's report: the round trips side by side and over the references'.

use std::fmt::Write as _;
use std::io::{BufWriter, Write as _};
use std::path::Path;

use serde::Serialize;
use serde_json::json;

use super::format::{percent, times, us};
use super::{RESOLUTION, Report, Target, targets_md, write_json};
use crate::error::BenchError;
use crate::machine::Machine;
use crate::output;
use crate::plot;
use crate::transport::{ECHO_CPU, INITIATOR_CPU, TransportConfig, TransportResult};

/// The transports the others are set against.
const REFERENCES: [&str; 2] = ["iceoryx2-poll", "iceoryx2-event"];

/// A transport's round-trip percentiles over a reference transport's.
#[derive(Debug, Clone, Serialize)]
struct Ratio {
    transport: &'static str,
    against: &'static str,
    p50: f64,
    p90: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

impl Ratio {
    fn of(r: &TransportResult, reference: &TransportResult) -> Ratio {
        let (a, b) = (&r.round_trip_ns, &reference.round_trip_ns);
        let q = |x: u64, y: u64| x as f64 / y.max(1) as f64;
        Ratio {
            transport: r.name,
            against: reference.name,
            p50: q(a.p50, b.p50),
            p90: q(a.p90, b.p90),
            p99: q(a.p99, b.p99),
            p999: q(a.p999, b.p999),
            max: q(a.max, b.max),
        }
    }
}

/// Writes `transport.json`, `transport.md`, `transport-<name>.hgrm` and the percentile chart.
pub fn transport(
    dir: &Path,
    machine: &Machine,
    command: &str,
    config: &TransportConfig,
    results: &[TransportResult],
) -> Result<Report, BenchError> {
    for r in results {
        let path = dir.join(format!("transport-{}.hgrm", r.name));
        let io = || BenchError::io(format!("writing {}", path.display()));
        let file = std::fs::File::create(&path).map_err(io())?;
        let mut w = BufWriter::new(file);
        r.histogram
            .write_hgrm(&mut w)
            .and_then(|()| w.flush())
            .map_err(io())?;
    }
    plot::percentiles(
        "quadloop transports: state/command round trip between two processes",
        results
            .iter()
            .map(|r| (r.name.to_string(), r.histogram.percentile_curve()))
            .collect(),
        &dir.join("transport-percentiles"),
    )?;

    let ratios: Vec<Ratio> = REFERENCES
        .iter()
        .filter_map(|reference| results.iter().find(|r| r.name == *reference))
        .flat_map(|reference| results.iter().map(move |r| Ratio::of(r, reference)))
        .collect();
    let targets = transport_targets(results);

    let mut md = String::new();
    let _ = writeln!(md, "## Transport round trip\n");
    let _ = writeln!(
        md,
        "`{command}` on {}.\n\n{} round trips per transport after {} warm-up ones, {}; the \
         initiator on CPU {INITIATOR_CPU}, the echo (a second process) on CPU {ECHO_CPU}, timer \
         slack 1 ns on both. Out: a `StateSample` ({} B), back: a `CommandSample` ({} B), the \
         same bytes on every transport. Round trip measured by the initiator, from before the \
         send to the answer in hand. CPU: each side's CPU time over its wall time during the \
         exchange (warm-up included), as a share of one core, and both sides' together per round \
         trip.\n",
        machine.summary(),
        config.samples,
        config.warmup,
        crate::transport::pacing(config.period_ns),
        size_of::<bus::StateSample>(),
        size_of::<bus::CommandSample>(),
    );
    let _ = writeln!(
        md,
        "| transport | p50 | p90 | p99 | p99.9 | max | CPU initiator | CPU echo | CPU per round trip |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in results {
        let p = &r.round_trip_ns;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            us(p.p50),
            us(p.p90),
            us(p.p99),
            us(p.p999),
            us(p.max),
            percent(r.initiator_cpu_share),
            percent(r.echo_cpu_share),
            us(r.cpu_per_round_trip_ns as u64)
        );
    }
    for reference in REFERENCES {
        let _ = writeln!(
            md,
            "\nRound trip against {reference} (how many times longer):\n\n\
             | transport | p50 | p90 | p99 | p99.9 | max |\n|---|---:|---:|---:|---:|---:|"
        );
        for r in ratios.iter().filter(|r| r.against == reference) {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                r.transport,
                times(Some(r.p50)),
                times(Some(r.p90)),
                times(Some(r.p99)),
                times(Some(r.p999)),
                times(Some(r.max))
            );
        }
    }
    let _ = writeln!(
        md,
        "\n{RESOLUTION}\n\n![round trip by percentile](transport-percentiles.png)\n"
    );
    targets_md(&mut md, &targets);

    let value = json!({
        "schema": "quadloop.bench.transport.v1",
        "machine": machine,
        "command": command,
        "config": config,
        "initiator_cpu": INITIATOR_CPU,
        "echo_cpu": ECHO_CPU,
        "payload_bytes": {
            "state": size_of::<bus::StateSample>(),
            "command": size_of::<bus::CommandSample>(),
        },
        "transports": results,
        "ratios": ratios,
        "targets": targets,
    });
    write_json(dir, "transport.json", &value)?;
    output::write(dir, "transport.md", &md)?;
    Ok(Report {
        markdown: md,
        json: value,
        targets,
    })
}

fn transport_targets(results: &[TransportResult]) -> Vec<Target> {
    let p50 = |name: &str| {
        results
            .iter()
            .find(|r| r.name == name)
            .map(|r| r.round_trip_ns.p50)
    };
    let (Some(poll), Some(unix)) = (p50("iceoryx2-poll"), p50("unix-datagram")) else {
        return Vec::new();
    };
    let ratio = unix as f64 / poll.max(1) as f64;
    vec![Target {
        target: "iceoryx2 polling round-trip p50 at least 20× lower than Unix datagram sockets"
            .into(),
        measured: format!("{} vs {}: {}", us(poll), us(unix), times(Some(ratio))),
        met: ratio >= 20.0,
    }]
}
