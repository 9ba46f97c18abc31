//! Figures and tables of episodes: what `tuner evaluate` and `tuner compare` show and write.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use controller::ControllerKind;
use plant::attitude;
use plots::{Figure, LineStyle, Panel, PlotError, Series};

use runner::trace::{Trace, TraceRow};
use runner::{EpisodeResult, Outcome};

const AXES: [&str; 3] = ["x", "y", "z"];
const CHANNELS: [&str; 6] = ["x", "y", "z", "q1", "q2", "q3"];
const INPUTS: [(&str, &str); 4] = [
    ("U1 thrust", "N"),
    ("U2 roll torque", "N m"),
    ("U3 pitch torque", "N m"),
    ("U4 yaw torque", "N m"),
];

fn series(label: &str, trace: &Trace, style: LineStyle, f: impl Fn(&TraceRow) -> f64) -> Series {
    Series {
        label: label.into(),
        points: trace.series(f),
        style,
    }
}

fn yaw(row: &TraceRow) -> f64 {
    attitude::euler_rad(&row.state.attitude).z
}

/// x, y, z and yaw of each run against the reference of the first (Figs. 7 and 9).
pub fn tracking_figure(title: &str, runs: &[(&str, &Trace)]) -> Figure {
    let reference = runs[0].1;
    let mut panels: Vec<Panel> = (0..3)
        .map(|i| {
            let mut s = vec![series("reference", reference, LineStyle::REFERENCE, |r| {
                r.reference_m[i]
            })];
            s.extend(runs.iter().enumerate().map(|(c, (label, trace))| {
                series(label, trace, LineStyle::solid(c + 1), |r| {
                    r.state.position_m[i]
                })
            }));
            Panel::over_time(
                &format!("{} position", AXES[i]),
                &format!("{} [m]", AXES[i]),
                s,
            )
        })
        .collect();
    let mut s = vec![series("reference", reference, LineStyle::REFERENCE, |r| {
        r.reference_yaw_rad
    })];
    s.extend(
        runs.iter()
            .enumerate()
            .map(|(c, (label, trace))| series(label, trace, LineStyle::solid(c + 1), yaw)),
    );
    panels.push(Panel::over_time("yaw", "ψ [rad]", s));
    // The distance to the reference on a log axis: its final value is readable, where the
    // position panels show centimetres as a line on the reference.
    let errors = runs
        .iter()
        .enumerate()
        .map(|(c, (label, trace))| {
            series(label, trace, LineStyle::solid(c + 1), |r| {
                (r.reference_m - r.state.position_m).norm()
            })
        })
        .collect();
    let mut convergence = Panel::over_time("position error |p_d - p|", "error [m]", errors);
    convergence.y_axis = plots::Axis::Log;
    panels.push(convergence);
    Figure::new(title, 2, panels)
}

/// The flown trajectories in space against the first run's reference.
pub fn trajectory_figure(title: &str, runs: &[(&str, &Trace)]) -> plots::Figure3d {
    let reference = runs[0].1;
    let point = |p: &nalgebra::Vector3<f64>| (p.x, p.y, p.z);
    let mut series = vec![plots::Series3d {
        label: "reference".into(),
        points: reference
            .rows
            .iter()
            .map(|r| point(&r.reference_m))
            .collect(),
        style: LineStyle::REFERENCE,
    }];
    series.extend(runs.iter().enumerate().map(|(c, (label, trace))| {
        plots::Series3d {
            label: (*label).into(),
            points: trace
                .rows
                .iter()
                .map(|r| point(&r.state.position_m))
                .collect(),
            style: LineStyle::solid(c + 1),
        }
    }));
    plots::Figure3d::new(title, series)
}

/// `U1..U4` of each run (Figs. 8 and 10).
pub fn inputs_figure(title: &str, runs: &[(&str, &Trace)]) -> Figure {
    let panels = INPUTS
        .iter()
        .enumerate()
        .map(|(i, (name, unit))| {
            let s = runs
                .iter()
                .enumerate()
                .map(|(c, (label, trace))| {
                    series(label, trace, LineStyle::solid(c + 1), |r| r.command[i])
                })
                .collect();
            Panel::over_time(name, &format!("{name} [{unit}]"), s)
        })
        .collect();
    Figure::new(title, 2, panels)
}

/// Sliding variables and adaptive gains of an ASTSMC run, per channel.
pub fn adaptive_figure(title: &str, trace: &Trace) -> Option<Figure> {
    trace.rows.first()?.telemetry?;
    let panel = |name: &str, pick: fn(&controller::Telemetry) -> [f64; 6]| {
        let s = CHANNELS
            .iter()
            .enumerate()
            .map(|(c, ch)| {
                series(ch, trace, LineStyle::solid(c + 1), |r| {
                    r.telemetry.map_or(f64::NAN, |t| pick(&t)[c])
                })
            })
            .collect();
        Panel::over_time(name, name, s)
    };
    Some(Figure::new(
        title,
        3,
        vec![
            panel("sliding variable σ", |t| t.sigma),
            panel("super-twisting gain α", |t| t.alpha),
            panel("super-twisting gain β", |t| t.beta),
        ],
    ))
}

/// Renders `figures` as `dir/<stem>.png` and `.svg`.
pub fn write_figures(dir: &Path, figures: &[(String, Figure)]) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
    for (stem, figure) in figures {
        written.extend(plots::render(figure, &dir.join(stem))?);
    }
    Ok(written)
}

/// How an episode ended, in words.
pub fn outcome_text(result: &EpisodeResult) -> String {
    match result.outcome {
        Outcome::Completed => "completed".into(),
        Outcome::Diverged { at_s, reason } => format!("FAILED: {reason:?} at t = {at_s:.3} s"),
    }
}

/// The figures of one episode as a plain-text table for the terminal.
pub fn episode_table(result: &EpisodeResult) -> String {
    let mut out = String::new();
    let i = &result.itae;
    let _ = writeln!(
        out,
        "ITAE (eq. 35, 36)        x          y          z    |    q1         q2         q3    |   yaw"
    );
    let _ = writeln!(
        out,
        "                 {:>10.4} {:>10.4} {:>10.4}  | {:>9.4} {:>10.4} {:>10.4} | {:>8.4}",
        i.position[0],
        i.position[1],
        i.position[2],
        i.attitude[0],
        i.attitude[1],
        i.attitude[2],
        i.yaw
    );
    let _ = writeln!(
        out,
        "                 position total {:.4} m s²   attitude total {:.4} s²",
        i.position_total(),
        i.attitude_total()
    );
    let mut inputs = plots::Table::numeric("input", &["peak", "mean", "rms", "total variation"]);
    for (c, (name, unit)) in result.control.channels().iter().zip(INPUTS) {
        inputs.row([
            format!("{name} [{unit}]"),
            format!("{:.4}", c.peak),
            format!("{:.4}", c.mean),
            format!("{:.4}", c.rms),
            format!("{:.3}", c.total_variation),
        ]);
    }
    out.push_str(&inputs.text());
    let _ = writeln!(
        out,
        "position error   final {:.4} m, max {:.4} m",
        result.final_position_error_m, result.max_position_error_m
    );
    out
}

/// One markdown table: for each scenario and figure, our value beside the paper's.
pub fn comparison_markdown(
    rows: &[(String, Vec<(ControllerKind, EpisodeResult)>)],
    paper: &crate::paper::Paper,
) -> String {
    let kinds = [
        ControllerKind::Astsmc,
        ControllerKind::Bsmc,
        ControllerKind::Pid,
    ];
    use plots::Align::{Left, Right};
    let mut md = plots::Table::new(&[
        ("scenario", Left),
        ("figure", Left),
        ("ASTSMC (ours)", Right),
        ("ASTSMC (paper)", Right),
        ("BSMC (ours)", Right),
        ("BSMC (paper)", Right),
        ("PID (ours)", Right),
        ("PID (paper)", Right),
    ]);
    for (scenario, results) in rows {
        let table = paper.table_for(scenario);
        let get = |k: ControllerKind| results.iter().find(|(kind, _)| *kind == k).map(|(_, r)| r);
        let mut line =
            |name: &str,
             ours: &dyn Fn(&EpisodeResult) -> String,
             theirs: &dyn Fn(&crate::paper::PaperColumn) -> String| {
                let mut cells = vec![scenario.clone(), name.to_string()];
                for k in kinds {
                    cells.push(get(k).map_or("—".into(), ours));
                    cells.push(table.map_or("—".into(), |t| theirs(t.column(k))));
                }
                md.row(cells);
            };
        line("outcome", &|r| outcome_text(r), &|_| "completed".into());
        for (a, name) in AXES.iter().enumerate() {
            line(
                &format!("ITAE {name} [m s²]"),
                &|r| format!("{:.4}", r.itae.position[a]),
                &|c| format!("{}", [c.x, c.y, c.z][a]),
            );
        }
        line(
            "ITAE yaw [rad s²]",
            &|r| format!("{:.4}", r.itae.yaw),
            &|c| format!("{}", c.yaw),
        );
        line(
            "ITAE attitude q1+q2+q3 [s²]",
            &|r| format!("{:.4}", r.itae.attitude_total()),
            &|_| "—".into(),
        );
        for (u, (name, unit)) in INPUTS.iter().enumerate() {
            line(
                &format!("{name} peak / mean / RMS [{unit}]"),
                &|r| {
                    let c = r.control.channels()[u];
                    format!("{:.4} / {:.4} / {:.4}", c.peak, c.mean, c.rms)
                },
                &|c| format!("{}", c.u[u]),
            );
        }
        line(
            "U2..U4 total variation [N m]",
            &|r| {
                let c = r.control.channels();
                format!(
                    "{:.2} / {:.2} / {:.2}",
                    c[1].total_variation, c[2].total_variation, c[3].total_variation
                )
            },
            &|_| "—".into(),
        );
    }
    md.markdown()
}
