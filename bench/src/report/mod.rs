//! What a benchmark leaves behind: JSON with every figure, a markdown report with the tables and
//! the verdict on each target, `.hgrm` files and charts.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;
use serde_json::json;

use crate::error::BenchError;
use crate::machine::Machine;
use crate::output;

mod format;
mod pipeline;
mod transport;

pub use pipeline::pipeline;
pub use transport::transport;

/// A target and whether this run met it.
#[derive(Debug, Clone, Serialize)]
pub struct Target {
    pub target: String,
    pub measured: String,
    pub met: bool,
}

/// A written report: its markdown, its JSON, its targets.
pub struct Report {
    pub markdown: String,
    pub json: serde_json::Value,
    pub targets: Vec<Target>,
}

/// What a figure of `monitor::LatencyHistogram` means, for the reports.
const RESOLUTION: &str = "Figures are `monitor::LatencyHistogram` values: HdrHistogram in ns, \
    1 ns to 10 s with 3 significant digits, so each is within 0.1 % of what was measured (a \
    2.05 µs figure lies between 2.048 and 2.050 µs).";

/// Writes `report.md` and `report.json`: both parts and every target.
pub fn combined(
    dir: &Path,
    machine: &Machine,
    transport: &Report,
    pipeline: &Report,
) -> Result<(), BenchError> {
    let targets: Vec<Target> = transport
        .targets
        .iter()
        .chain(&pipeline.targets)
        .cloned()
        .collect();
    let mut md = format!("# quadloop latency benchmark\n\n{}\n\n", machine.summary());
    targets_md(&mut md, &targets);
    md.push('\n');
    md.push_str(&transport.markdown);
    md.push('\n');
    md.push_str(&pipeline.markdown);
    output::write(dir, "report.md", &md)?;
    write_json(
        dir,
        "report.json",
        &json!({
            "schema": "quadloop.bench.report.v1",
            "machine": machine,
            "targets": targets,
            "transport": transport.json,
            "pipeline": pipeline.json,
        }),
    )
}

fn targets_md(md: &mut String, targets: &[Target]) {
    if targets.is_empty() {
        return;
    }
    let _ = writeln!(md, "| target | measured | met |\n|---|---|---|");
    for t in targets {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            t.target,
            t.measured,
            if t.met { "yes" } else { "**no**" }
        );
    }
}

fn write_json(dir: &Path, name: &str, value: &serde_json::Value) -> Result<(), BenchError> {
    output::write(
        dir,
        name,
        &serde_json::to_string_pretty(value).expect("JSON values serialise"),
    )
}
