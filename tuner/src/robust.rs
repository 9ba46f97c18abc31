//! `tuner robust`: does tuning generalise? The paper's single-scenario tuning, tuning on the
//! paper's three scenarios at once and tuning on Monte-Carlo draws, each scored beside the
//! defaults on held-out draws that no tuning flew (the distribution's held-out stream).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use controller::gains::AstsmcGains;
use plots::{Axis, Figure, LineStyle, Panel, Series};
use rayon::prelude::*;
use scenario::{MonteCarlo, Stream};
use serde::Serialize;

use crate::TunerError;
use crate::evaluators::InProcess;
use crate::fitness::{Objective, Problem};
use crate::pso::PsoConfig;
use crate::scenarios::{Aggregate, ScenarioSet};
use crate::tune::{self, Tuning};
use runner::fly;

/// What `tuner robust` runs.
#[derive(Debug, Clone, Serialize)]
pub struct RobustConfig {
    pub pso: PsoConfig,
    pub objective: Objective,
    pub aggregate: Aggregate,
    /// The distribution (`monte-carlo` or a path).
    pub distribution: String,
    /// Monte-Carlo draws the third tuning flies per evaluation.
    pub draws: u32,
    /// Held-out draws every gain set is scored on.
    pub held_out: u32,
    /// Seed of both streams of draws.
    pub draw_seed: u64,
}

/// One gain set on the held-out draws.
#[derive(Debug, Clone, Serialize)]
pub struct Scored {
    pub label: String,
    /// What it was tuned on (empty for the defaults).
    pub tuned_on: String,
    pub tuning_objective: Option<f64>,
    pub gains: AstsmcGains,
    /// The objective on each held-out draw, in draw order.
    pub held_out: Vec<f64>,
    pub diverged: usize,
}

impl Scored {
    fn sorted(&self) -> Vec<f64> {
        let mut v = self.held_out.clone();
        v.sort_by(f64::total_cmp);
        v
    }

    pub fn mean(&self) -> f64 {
        self.held_out.iter().sum::<f64>() / self.held_out.len() as f64
    }

    pub fn median(&self) -> f64 {
        let v = self.sorted();
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    }

    pub fn worst(&self) -> f64 {
        self.held_out.iter().copied().fold(f64::MIN, f64::max)
    }

    /// Held-out draws on which these gains beat `other`'s.
    pub fn wins_over(&self, other: &Scored) -> usize {
        self.held_out
            .iter()
            .zip(&other.held_out)
            .filter(|(a, b)| a < b)
            .count()
    }
}

/// The whole study.
#[derive(Debug, Clone, Serialize)]
pub struct Study {
    pub config: RobustConfig,
    pub scored: Vec<Scored>,
    #[serde(skip)]
    pub tunings: Vec<Tuning>,
}

/// Tunes on `nominal`, on `nominal,mass,disturbance` and on `config.draws` draws, from `base`,
/// and scores the defaults and the three results on the held-out draws.
pub fn study(config: &RobustConfig, base: &AstsmcGains) -> Result<Study, TunerError> {
    let sets = [
        (
            "paper-style (nominal)",
            ScenarioSet::listed(&["nominal".into()], config.aggregate)?,
        ),
        (
            "paper's three scenarios",
            ScenarioSet::listed(
                &["nominal".into(), "mass".into(), "disturbance".into()],
                config.aggregate,
            )?,
        ),
        (
            "Monte-Carlo",
            ScenarioSet::monte_carlo(
                &config.distribution,
                config.draws,
                config.draw_seed,
                config.aggregate,
            )?,
        ),
    ];
    let mc = MonteCarlo::load(&config.distribution)?;
    let held_out = mc.draws(config.draw_seed, Stream::HeldOut, config.held_out);
    let score = |gains: &AstsmcGains| -> Vec<f64> {
        held_out
            .par_iter()
            .map(|s| {
                config
                    .objective
                    .of(&fly(s, &controller::Gains::Astsmc(*gains), &mut ()))
            })
            .collect()
    };
    let diverged = |gains: &AstsmcGains| {
        held_out
            .par_iter()
            .filter(|s| fly(s, &controller::Gains::Astsmc(*gains), &mut ()).failed())
            .count()
    };
    let mut scored = vec![Scored {
        label: "default".into(),
        tuned_on: String::new(),
        tuning_objective: None,
        gains: *base,
        held_out: score(base),
        diverged: diverged(base),
    }];
    let mut tunings = Vec::new();
    for (label, set) in sets {
        let problem = Problem {
            scenarios: set,
            base: *base,
            objective: config.objective,
        };
        let Ok(tuning) = tune::run(
            &config.pso,
            &problem,
            "in-process",
            &mut InProcess { problem: &problem },
            label,
        );
        let gains = config
            .objective
            .target
            .apply(base, &tuning.result.best_position);
        rt::say!(
            "robust: {label}: tuned on {} to {:.5} in {:.1} s",
            problem.scenarios,
            tuning.result.best_fitness,
            tuning.wall_time_s
        );
        scored.push(Scored {
            label: label.into(),
            tuned_on: problem.scenarios.to_string(),
            tuning_objective: Some(tuning.result.best_fitness),
            gains,
            held_out: score(&gains),
            diverged: diverged(&gains),
        });
        tunings.push(tuning);
    }
    Ok(Study {
        config: config.clone(),
        scored,
        tunings,
    })
}

impl Study {
    /// The held-out table (markdown).
    pub fn table(&self) -> String {
        let default = &self.scored[0];
        let mut md = String::new();
        let _ = writeln!(
            md,
            "| gains | tuned on | tuning objective | held-out mean | median | worst | diverged | better than default on |"
        );
        let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|");
        for s in &self.scored {
            let change = |v: f64, d: f64| {
                if std::ptr::eq(s, default) {
                    format!("{v:.4}")
                } else {
                    format!("{v:.4} ({:+.0} %)", 100.0 * (v - d) / d)
                }
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} / {} | {} |",
                s.label,
                if s.tuned_on.is_empty() {
                    "—"
                } else {
                    &s.tuned_on
                },
                s.tuning_objective.map_or("—".into(), |o| format!("{o:.4}")),
                change(s.mean(), default.mean()),
                change(s.median(), default.median()),
                change(s.worst(), default.worst()),
                s.diverged,
                s.held_out.len(),
                if std::ptr::eq(s, default) {
                    "—".into()
                } else {
                    format!("{} / {}", s.wins_over(default), s.held_out.len())
                },
            );
        }
        md
    }

    /// Each gain set's held-out objectives, sorted: the share of draws at or below a value.
    pub fn figure(&self) -> Figure {
        let series = self
            .scored
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let v = s.sorted();
                let n = v.len() as f64;
                Series {
                    label: s.label.clone(),
                    points: v
                        .iter()
                        .enumerate()
                        .map(|(k, &o)| (100.0 * (k as f64 + 1.0) / n, o))
                        .collect(),
                    style: if i == 0 {
                        LineStyle::REFERENCE
                    } else {
                        LineStyle::solid(i)
                    },
                }
            })
            .collect();
        let mut panel = Panel::over_time(
            &format!(
                "{} objective on {} held-out draws (sorted)",
                self.config.objective.target.name(),
                self.config.held_out
            ),
            "objective (ITAE + effort)",
            series,
        );
        panel.x_label = "share of held-out draws at or below [%]".into();
        panel.y_axis = Axis::Log;
        let mut figure = Figure::new(
            "Tuned against default gains on held-out draws",
            1,
            vec![panel],
        );
        figure.panel_size = (900, 520);
        figure
    }

    /// Writes `robust.md`, `robust.json`, `held-out.csv`, `robust.{png,svg}` and one
    /// `gains-<n>.toml` per tuning.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, TunerError> {
        let mut written = Vec::new();
        let md = dir.join("robust.md");
        let c = &self.config;
        let text = format!(
            "# Tuning on one scenario, on three, on Monte-Carlo draws\n\n\
             Target {}, effort weight {}, {} of each set; PSO {} particles x {} iterations, seed {}; \
             {} tuning draws and {} held-out draws of `{}`, draw seed {}.\n\n{}",
            c.objective.target.name(),
            c.objective.effort_weight,
            match c.aggregate {
                Aggregate::Mean => "mean",
                Aggregate::Worst => "worst case",
            },
            c.pso.particles,
            c.pso.iterations,
            c.pso.seed,
            c.draws,
            c.held_out,
            c.distribution,
            c.draw_seed,
            self.table()
        );
        std::fs::write(&md, text).map_err(TunerError::io(&md))?;
        written.push(md);
        let json = dir.join("robust.json");
        std::fs::write(
            &json,
            serde_json::to_string_pretty(self).expect("serialises"),
        )
        .map_err(TunerError::io(&json))?;
        written.push(json);
        let csv = dir.join("held-out.csv");
        let mut rows = String::from("draw");
        for s in &self.scored {
            let _ = write!(rows, ",{}", s.label);
        }
        rows.push('\n');
        for k in 0..c.held_out as usize {
            let _ = write!(rows, "{k}");
            for s in &self.scored {
                let _ = write!(rows, ",{}", s.held_out[k]);
            }
            rows.push('\n');
        }
        std::fs::write(&csv, rows).map_err(TunerError::io(&csv))?;
        written.push(csv);
        for (i, s) in self.scored.iter().enumerate().skip(1) {
            let path = dir.join(format!("gains-{i}.toml"));
            std::fs::write(&path, controller::Gains::Astsmc(s.gains).to_toml())
                .map_err(TunerError::io(&path))?;
            written.push(path);
        }
        written.extend(plots::render(&self.figure(), &dir.join("robust"))?);
        Ok(written)
    }
}
