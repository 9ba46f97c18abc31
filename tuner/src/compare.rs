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

/// One figure of an episode.
type Figure = fn(&Evaluation) -> f64;

/// How far one of our figures is from the paper's: `|ln(ours / paper)|`, so that twice and half
/// are equally far (the figures span orders of magnitude).
fn log_distance(ours: f64, paper: f64) -> f64 {
    (ours / paper).ln().abs()
}

impl Comparison {
    fn astsmc(&self, scenario: &str) -> Option<&Evaluation> {
        self.runs
            .iter()
            .find(|(n, _)| n == scenario)?
            .1
            .iter()
            .find(|e| e.controller == ControllerKind::Astsmc)
    }

    /// The ASTSMC's `U1` (mean) and x, y ITAE on `mass` and `mass-inertial` beside Table VII:
    /// which reading of the paper's "+50 % mass" its figures fit.
    pub fn table_vii_fit(&self) -> Option<String> {
        let (heavy, sluggish) = (self.astsmc("mass")?, self.astsmc("mass-inertial")?);
        let paper = Paper::get().table_vii.astsmc;
        let rows: [(&str, Figure, f64); 3] = [
            (
                "U1 mean [N]",
                |e| e.result.control.channels()[0].mean,
                paper.u[0],
            ),
            ("ITAE x [m s²]", |e| e.result.itae.position[0], paper.x),
            ("ITAE y [m s²]", |e| e.result.itae.position[1], paper.y),
        ];
        let mut md = String::new();
        let _ = writeln!(
            md,
            "| ASTSMC figure | Table VII | `mass` (weighs 1.5 kg) | `mass-inertial` (weighs 1 kg, inertia 1.5 kg) | closer |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|---|");
        let (mut d_heavy, mut d_sluggish) = (0.0, 0.0);
        for (name, get, theirs) in rows {
            let (h, s) = (get(heavy), get(sluggish));
            let (dh, ds) = (log_distance(h, theirs), log_distance(s, theirs));
            d_heavy += dh;
            d_sluggish += ds;
            let _ = writeln!(
                md,
                "| {name} | {theirs} | {h:.4} (x{:.2}) | {s:.4} (x{:.2}) | {} |",
                h / theirs,
                s / theirs,
                if dh < ds { "`mass`" } else { "`mass-inertial`" }
            );
        }
        let _ = writeln!(
            md,
            "\nSummed |ln(ours / paper)| over the three: `mass` {d_heavy:.2}, `mass-inertial` \
             {d_sluggish:.2}: Table VII fits `{}` better.",
            if d_heavy < d_sluggish {
                "mass"
            } else {
                "mass-inertial"
            }
        );
        Some(md)
    }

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
            let trajectory = dir.join(format!("{name}-trajectory"));
            plots::render_3d(
                &report::trajectory_figure(&format!("{name}: trajectory"), &traces),
                &trajectory,
            )?;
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
        if let Some(fit) = self.table_vii_fit() {
            let _ = writeln!(
                md,
                "## Which vehicle Table VII was flown on\n\nThe paper says the mass grew by 50 %; \
                 `mass` reads it as a heavier vehicle, `mass-inertial` as 50 % more translational \
                 inertia with the weight unchanged.\n\n{fit}"
            );
        }
        for (name, _) in &self.runs {
            let _ = writeln!(
                md,
                "## {name}\n\n{}![{name} tracking]({name}-tracking.png)\n\n![{name} inputs]({name}-inputs.png)\n\n![{name} trajectory]({name}-trajectory.png)\n",
                match name.as_str() {
                    "mass" => "The paper's Figs. 7 (tracking) and 8 (inputs).\n\n",
                    "disturbance" => "The paper's Figs. 9 (tracking) and 10 (inputs).\n\n",
                    _ => "",
                }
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
