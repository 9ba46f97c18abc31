//! `tuner compare`: the three controllers on the paper's three scenarios, beside Tables VII-VIII.

use std::fmt::Write as _;
use std::path::Path;

use controller::{ControllerKind, Gains};
use flightlog::Record;
use scenario::{BUILTIN_NAMES, Scenario};

use crate::evaluate::{Evaluation, evaluate};
use crate::paper::Paper;
use crate::{TunerError, report};

/// The order of the paper's tables.
const ORDER: [ControllerKind; 3] = [
    ControllerKind::Astsmc,
    ControllerKind::Bsmc,
    ControllerKind::Pid,
];

/// All nine episodes, per scenario.
pub struct Comparison {
    pub runs: Vec<(String, Vec<Evaluation>)>,
}

/// Flies every controller (ASTSMC with `astsmc`, the others with their defaults) on every
/// built-in scenario.
pub fn compare(astsmc: &Gains) -> Result<Comparison, TunerError> {
    let mut runs = Vec::new();
    for name in BUILTIN_NAMES {
        let scenario = Scenario::builtin(name)?;
        let mut evaluations = Vec::new();
        for kind in ORDER {
            let gains = if kind == ControllerKind::Astsmc {
                *astsmc
            } else {
                Gains::load(kind, None)?
            };
            evaluations.push(evaluate(&scenario, &gains));
        }
        runs.push((name.to_string(), evaluations));
    }
    Ok(Comparison { runs })
}

impl Comparison {
    /// The table of our figures beside the paper's.
    pub fn table(&self) -> String {
        let rows: Vec<_> = self
            .runs
            .iter()
            .map(|(name, evals)| {
                (
                    name.clone(),
                    evals.iter().map(|e| (e.controller, e.result)).collect(),
                )
            })
            .collect();
        report::comparison_markdown(&rows, &Paper::get())
    }

    /// Writes `compare.md`, the per-scenario overlay plots and each episode's flight log
    /// (`.mcap` and/or `.csv`, as `record` says) into `dir`.
    pub fn write(
        &self,
        dir: &Path,
        astsmc_gains_label: &str,
        record: Record,
    ) -> Result<String, TunerError> {
        let mut figures = Vec::new();
        for (name, evals) in &self.runs {
            let labels: Vec<String> = evals
                .iter()
                .map(|e| e.controller.name().to_uppercase())
                .collect();
            let traces: Vec<_> = labels
                .iter()
                .map(String::as_str)
                .zip(evals.iter().map(|e| &e.trace))
                .collect();
            figures.push((
                format!("{name}-tracking"),
                report::tracking_figure(&format!("{name}: tracking"), &traces),
            ));
            figures.push((
                format!("{name}-inputs"),
                report::inputs_figure(&format!("{name}: control inputs"), &traces),
            ));
            for e in evals {
                crate::evaluate::write_log(e, dir, &format!("{}-{}", e.controller, name), record)?;
                if let Some(f) =
                    report::adaptive_figure(&format!("{}: ASTSMC super-twisting", name), &e.trace)
                {
                    figures.push((format!("{name}-astsmc-adaptive"), f));
                }
            }
        }
        report::write_figures(dir, &figures)?;

        let mut md = String::new();
        let _ = writeln!(
            md,
            "# quadloop compare: our figures beside the paper's Tables VII and VIII\n"
        );
        let _ = writeln!(
            md,
            "Helix `xd = 1 - cos t, yd = sin t, zd = t, ψd = 0`, 10 s at dt = 2 ms, RK4. ASTSMC gains: \
             {astsmc_gains_label}; BSMC and PID: quadloop's defaults (`gains/`). ITAE is eq. 35/36 over \
             the 10 s horizon. The paper gives one unnamed figure per input; we give peak, mean and RMS. \
             `nominal` has no table in the paper. Why our figures differ is explained in `docs/model.md`.\n"
        );
        md.push_str(&self.table());
        let _ = writeln!(md);
        for (name, _) in &self.runs {
            let _ = writeln!(
                md,
                "## {name}\n\n![{name} tracking]({name}-tracking.png)\n\n![{name} inputs]({name}-inputs.png)\n"
            );
            if self.runs.iter().any(|(n, e)| {
                n == name
                    && e.iter()
                        .any(|e| e.trace.rows.first().is_some_and(|r| r.telemetry.is_some()))
            }) {
                let _ = writeln!(
                    md,
                    "![{name} ASTSMC adaptive gains]({name}-astsmc-adaptive.png)\n"
                );
            }
        }
        let path = dir.join("compare.md");
        std::fs::write(&path, &md).map_err(TunerError::io(&path))?;
        Ok(md)
    }
}
