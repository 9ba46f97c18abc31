//! `tuner evaluate`: one controller, one scenario, with the figures, a CSV and plots.

use std::path::{Path, PathBuf};

use controller::{ControllerKind, Gains};
use flightlog::Record;
use metrics::{ChannelStats, Itae};
use scenario::Scenario;
use serde::Serialize;

use crate::{TunerError, report};
use runner::trace::Trace;
use runner::{EpisodeResult, Outcome, fly};

/// One flown episode with its trace.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub controller: ControllerKind,
    pub scenario: Scenario,
    pub gains: Gains,
    pub result: EpisodeResult,
    pub trace: Trace,
}

/// The machine-readable figures of an episode (`figures.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Figures {
    pub controller: String,
    pub scenario: String,
    #[serde(flatten)]
    pub outcome: Outcome,
    pub steps: u64,
    pub itae: Itae,
    pub itae_position_total: f64,
    pub itae_attitude_total: f64,
    /// `U1..U4`.
    pub inputs: [ChannelStats; 4],
    pub final_position_error_m: f64,
    pub max_position_error_m: f64,
}

impl Evaluation {
    pub fn figures(&self) -> Figures {
        let r = &self.result;
        Figures {
            controller: self.controller.to_string(),
            scenario: self.scenario.name.clone(),
            outcome: r.outcome,
            steps: r.steps,
            itae: r.itae,
            itae_position_total: r.itae.position_total(),
            itae_attitude_total: r.itae.attitude_total(),
            inputs: r.control.channels(),
            final_position_error_m: r.final_position_error_m,
            max_position_error_m: r.max_position_error_m,
        }
    }

    /// `<controller> on <scenario>`.
    pub fn label(&self) -> String {
        format!(
            "{} on {}",
            self.controller.name().to_uppercase(),
            self.scenario.name
        )
    }
}

/// Flies `gains` (which say the controller) on `scenario`, keeping every step.
pub fn evaluate(scenario: &Scenario, gains: &Gains) -> Evaluation {
    let mut trace = Trace::with_capacity(scenario.steps());
    let result = fly(scenario, gains, &mut trace);
    Evaluation {
        controller: gains.kind(),
        scenario: scenario.clone(),
        gains: *gains,
        result,
        trace,
    }
}

/// Writes the episode's flight log as `<stem>.mcap` and/or `<stem>.csv` (as `record` says).
pub(crate) fn write_log(
    e: &Evaluation,
    dir: &Path,
    stem: &str,
    record: Record,
) -> Result<Vec<PathBuf>, TunerError> {
    let mut written = Vec::new();
    if record.csv() {
        let csv = dir.join(format!("{stem}.csv"));
        e.trace.write_csv(&csv).map_err(TunerError::io(&csv))?;
        written.push(csv);
    }
    if record.mcap() {
        let mcap = dir.join(format!("{stem}.mcap"));
        let controller = e.controller.to_string();
        let metadata = [
            ("source", "tuner"),
            ("controller", controller.as_str()),
            ("scenario", e.scenario.name.as_str()),
        ];
        flightlog::McapLog::write_trace(&mcap, &e.trace, e.scenario.dt_s, &metadata)
            .map_err(|err| TunerError::io(&mcap)(std::io::Error::other(err)))?;
        written.push(mcap);
    }
    Ok(written)
}

/// Writes the flight log (`<stem>.mcap` and/or `<stem>.csv`), `<stem>-figures.json`, `<stem>-gains.toml` and the tracking, inputs and
/// (ASTSMC) adaptive-gain plots into `dir`; returns the paths written.
pub fn write_evaluation(
    e: &Evaluation,
    dir: &Path,
    record: Record,
) -> Result<Vec<PathBuf>, TunerError> {
    let stem = format!("{}-{}", e.controller, e.scenario.name);
    let mut written = write_log(e, dir, &stem, record)?;
    let json = dir.join(format!("{stem}-figures.json"));
    let text = serde_json::to_string_pretty(&e.figures()).expect("figures serialise");
    std::fs::write(&json, text).map_err(TunerError::io(&json))?;
    let gains = dir.join(format!("{stem}-gains.toml"));
    std::fs::write(&gains, e.gains.to_toml()).map_err(TunerError::io(&gains))?;

    let label = e.label();
    let runs = [(label.as_str(), &e.trace)];
    let mut figures = vec![
        (
            format!("{stem}-tracking"),
            report::tracking_figure(&format!("{label}: tracking"), &runs),
        ),
        (
            format!("{stem}-inputs"),
            report::inputs_figure(&format!("{label}: control inputs"), &runs),
        ),
    ];
    if let Some(f) = report::adaptive_figure(&format!("{label}: super-twisting"), &e.trace) {
        figures.push((format!("{stem}-adaptive"), f));
    }
    written.extend([json, gains]);
    written.extend(report::write_figures(dir, &figures)?);
    written.extend(plots::render_3d(
        &report::trajectory_figure(&format!("{label}: trajectory"), &runs),
        &dir.join(format!("{stem}-trajectory")),
    )?);
    Ok(written)
}
