//! What the monitor leaves in its output directory.

use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::Path;

use plots::{Axis, Figure, LineStyle, Panel, Series};

use crate::{Histograms, LatencyHistogram, MonitorError, Summary, io_error};

/// The columns the time plots need, in this order (`samples.csv`'s names).
pub const PLOT_COLUMNS: [&str; 9] = [
    "t_s",
    "period_ns",
    "wake_latency_ns",
    "x_m",
    "y_m",
    "z_m",
    "x_ref_m",
    "y_ref_m",
    "z_ref_m",
];

/// Writes `summary.json`, `summary.txt`, the `.hgrm` files and the plots, with the time plots'
/// columns read from `dir/samples.csv`.
pub fn write_all(
    dir: &Path,
    summary: &Summary,
    histograms: &Histograms,
) -> Result<(), MonitorError> {
    let csv = dir.join("samples.csv");
    let samples = crate::read_samples(&csv).map_err(|e| io_error(&csv)(e.into()))?;
    let column = |f: fn(&runner::FlightRecord) -> f64| samples.iter().map(f).collect::<Vec<_>>();
    let columns = [
        column(|r| r.t_s),
        column(|r| r.period_ns.unwrap_or(0) as f64),
        column(|r| r.wake_latency_ns.unwrap_or(0) as f64),
        column(|r| r.x_m),
        column(|r| r.y_m),
        column(|r| r.z_m),
        column(|r| r.x_ref_m),
        column(|r| r.y_ref_m),
        column(|r| r.z_ref_m),
    ];
    write_all_with(dir, summary, histograms, &columns)
}

/// [`write_all`] with the time plots' columns ([`PLOT_COLUMNS`]) given.
pub fn write_all_with(
    dir: &Path,
    summary: &Summary,
    histograms: &Histograms,
    columns: &[Vec<f64>],
) -> Result<(), MonitorError> {
    let json = dir.join("summary.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(summary).expect("summary serialises"),
    )
    .map_err(io_error(&json))?;
    let txt = dir.join("summary.txt");
    std::fs::write(&txt, summary_table(summary)).map_err(io_error(&txt))?;
    for (name, h) in [
        ("latency", &histograms.latency),
        ("period_jitter", &histograms.period_jitter),
        ("wake_latency", &histograms.wake_latency),
        ("controller_compute", &histograms.compute),
        ("controller_response", &histograms.response),
    ] {
        let path = dir.join(format!("{name}.hgrm"));
        let file = std::fs::File::create(&path).map_err(io_error(&path))?;
        let mut w = BufWriter::new(file);
        h.write_hgrm(&mut w)
            .and_then(|()| w.flush())
            .map_err(io_error(&path))?;
    }
    write_plots(dir, histograms, columns)
}

/// The table the launch script prints at the end of a flight.
pub fn summary_table(s: &Summary) -> String {
    let mut out = String::new();
    let us = |ns: u64| ns as f64 / 1000.0;
    let _ = writeln!(
        out,
        "quadloop flight on `{}` ({}, ended by {}): {} ticks, {:.3} s simulated in {:.3} s",
        s.domain, s.mode, s.ended_by, s.ticks, s.sim_time_s, s.wall_time_s
    );
    let mut table = plots::Table::numeric("[µs]", &["p50", "p90", "p99", "p99.9", "max"]);
    for (name, p) in [
        ("round trip (latency)", &s.latency_ns),
        ("period jitter", &s.period_jitter_ns),
        ("plant wake latency", &s.wake_latency_ns),
        ("controller response", &s.controller_response_ns),
        ("controller compute", &s.controller_compute_ns),
    ] {
        let mut cells = vec![name.to_string()];
        cells.extend([p.p50, p.p90, p.p99, p.p999, p.max].map(|v| format!("{:.1}", us(v))));
        table.row(cells);
    }
    out.push_str(&table.text());
    let _ = writeln!(
        out,
        "deadline misses {}, missed ticks {} ({:.3} % of periods late), samples published {} received {} lost {}",
        s.deadline_misses,
        s.missed_ticks,
        100.0 * s.deadline_miss_rate,
        s.published,
        s.received,
        s.lost
    );
    let _ = writeln!(
        out,
        "heap allocations in the loops: plant {}, controller {} (iceoryx2 takes one per sample it loans)",
        s.plant_heap_allocations, s.controller_heap_allocations
    );
    let i = &s.itae.itae;
    let _ = writeln!(
        out,
        "ITAE x {:.4} y {:.4} z {:.4} (total {:.4} m s²), attitude {:.4} s², yaw {:.4} rad s²; final position error {:.4} m",
        i.position[0],
        i.position[1],
        i.position[2],
        s.itae.position_total,
        s.itae.attitude_total,
        i.yaw,
        s.final_position_error_m
    );
    out
}

fn curve(label: &str, h: &LatencyHistogram, color: usize) -> Option<Series> {
    (!h.is_empty()).then(|| Series {
        label: label.into(),
        points: h.percentile_curve(),
        style: LineStyle::solid(color),
    })
}

/// Ticks of a percentile axis: 1/(1-q) at 0, 90, 99, ... %.
pub fn percentile_ticks() -> Vec<(f64, String)> {
    ["0%", "90%", "99%", "99.9%", "99.99%", "99.999%"]
        .iter()
        .enumerate()
        .map(|(i, l)| (10f64.powi(i as i32), l.to_string()))
        .collect()
}

fn write_plots(dir: &Path, h: &Histograms, columns: &[Vec<f64>]) -> Result<(), MonitorError> {
    let series: Vec<Series> = [
        curve("round trip", &h.latency, 1),
        curve("period jitter", &h.period_jitter, 2),
        curve("plant wake latency", &h.wake_latency, 3),
        curve("controller response", &h.response, 4),
        curve("controller compute", &h.compute, 5),
    ]
    .into_iter()
    .flatten()
    .collect();
    let mut panel = Panel::over_time("latency by percentile", "latency [µs]", series);
    panel.x_label = "percentile".into();
    panel.x_axis = Axis::Log;
    panel.y_axis = Axis::Log;
    panel.x_ticks = percentile_ticks();
    let mut figure = Figure::new("quadloop loop latency", 1, vec![panel]);
    figure.panel_size = (960, 540);
    plots::render(&figure, &dir.join("latency-percentiles"))?;

    let t = &columns[0];
    let pick = |c: usize, scale: f64, offset: f64| -> Vec<(f64, f64)> {
        t.iter()
            .zip(&columns[c])
            .map(|(t, v)| (*t, v * scale + offset))
            .collect()
    };
    let period_s = h.period.percentiles().p50 as f64;
    let mut jitter = pick(1, 1e-3, -period_s * 1e-3);
    jitter.retain(|(_, v)| *v > -period_s * 1e-3);
    let jitter_figure = Figure::new(
        "quadloop period jitter over time",
        1,
        vec![
            Panel::over_time(
                "period minus its median",
                "[µs]",
                vec![Series {
                    label: "period - median".into(),
                    points: jitter,
                    style: LineStyle::solid(2),
                }],
            ),
            Panel::over_time(
                "plant wake latency",
                "[µs]",
                vec![Series {
                    label: "wake latency".into(),
                    points: pick(2, 1e-3, 0.0),
                    style: LineStyle::solid(3),
                }],
            ),
        ],
    );
    plots::render(&jitter_figure, &dir.join("jitter"))?;

    let panels = (0..3)
        .map(|i| {
            let axis = ["x", "y", "z"][i];
            Panel::over_time(
                &format!("{axis} position"),
                &format!("{axis} [m]"),
                vec![
                    Series {
                        label: "reference".into(),
                        points: pick(6 + i, 1.0, 0.0),
                        style: LineStyle::REFERENCE,
                    },
                    Series {
                        label: "actual".into(),
                        points: pick(3 + i, 1.0, 0.0),
                        style: LineStyle::solid(1),
                    },
                ],
            )
        })
        .collect();
    plots::render(
        &Figure::new("quadloop tracking", 3, panels),
        &dir.join("tracking"),
    )?;
    Ok(())
}
