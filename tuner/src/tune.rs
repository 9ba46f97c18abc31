//! `tuner pso`: the paper's gain tuning, its outputs and its comparison with Tables I-V.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use controller::Gains;
use indicatif::{ProgressBar, ProgressStyle};
use plots::{Axis, Figure, LineStyle, Panel, Series};
use serde::Serialize;

use crate::TunerError;
use crate::evaluators::{StopFlag, UntilStopped};
use crate::fitness::{Objective, Problem, Target};
use crate::paper::{Paper, PsoRow};
use crate::pso::{self, BatchEvaluator, Bounds, IterationStats, PsoConfig, PsoResult};

/// One PSO run and how long it took.
#[derive(Debug, Clone, Serialize)]
pub struct Tuning {
    pub config: PsoConfig,
    pub objective: Objective,
    pub scenario: String,
    pub evaluator: String,
    pub bounds: Bounds,
    pub result: PsoResult,
    pub wall_time_s: f64,
}

impl Tuning {
    pub fn evaluations_per_second(&self) -> f64 {
        self.result.evaluations as f64 / self.wall_time_s.max(1e-9)
    }
}

/// [`run`], ended before its next swarm once `stop` is set ([`UntilStopped`]): the tuner then
/// leaves through its teardown, with [`TunerError::Interrupted`].
pub fn run_until_stopped<E: BatchEvaluator>(
    config: &PsoConfig,
    problem: &Problem,
    evaluator_name: &str,
    evaluator: &mut E,
    stop: &StopFlag,
    label: &str,
) -> Result<Tuning, TunerError>
where
    E::Error: Into<TunerError>,
{
    let mut until_stopped = UntilStopped { evaluator, stop };
    run(config, problem, evaluator_name, &mut until_stopped, label)
}

/// Runs the swarm on `evaluator` with a progress bar on stderr (iteration, gbest, evaluations
/// per second, ETA); hidden when stderr is not a terminal.
///
/// One particle starts at the problem's base gains ([`start`]), the others at random as before
/// ([`pso::optimise_from`]), so the tuned gains are never worse than the base gains on the
/// tuning objective.
pub fn run<E: BatchEvaluator>(
    config: &PsoConfig,
    problem: &Problem,
    evaluator_name: &str,
    evaluator: &mut E,
    label: &str,
) -> Result<Tuning, E::Error> {
    let bounds = problem.objective.target.bounds();
    let bar = ProgressBar::new(config.iterations as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} iterations  {msg}  ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    // Without a terminal the bar is hidden; a plain line per iteration goes to the log instead.
    let plain = bar.is_hidden();
    let first = start(problem);
    let start = Instant::now();
    let result = pso::optimise_from(
        config,
        &bounds,
        Some(&first),
        evaluator,
        |s: &IterationStats| {
            let rate = s.evaluations as f64 / start.elapsed().as_secs_f64().max(1e-9);
            if plain {
                rt::say!(
                    "pso: {label}: iteration {}/{}, gbest {:.6}, {rate:.0} eval/s",
                    s.iteration,
                    config.iterations,
                    s.gbest
                );
            }
            bar.set_message(format!("gbest {:.5}  {rate:.0} eval/s", s.gbest));
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    Ok(Tuning {
        config: *config,
        objective: problem.objective,
        scenario: problem.scenarios.to_string(),
        evaluator: evaluator_name.to_string(),
        bounds,
        result,
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// Where the swarm's first particle starts: the base gains in the target's layout.
pub fn start(problem: &Problem) -> Vec<f64> {
    problem.objective.target.vector(&problem.base)
}

/// Writes `gains.toml` (the base gains with the tuned ones, loadable with `--gains`),
/// `convergence.csv`, `convergence.{png,svg}` and `pso.json`.
pub fn write(dir: &Path, problem: &Problem, tuning: &Tuning) -> Result<Vec<PathBuf>, TunerError> {
    let gains = dir.join("gains.toml");
    let tuned = problem.gains(&tuning.result.best_position);
    std::fs::write(&gains, tuned.to_toml()).map_err(TunerError::io(&gains))?;
    let csv = dir.join("convergence.csv");
    write_convergence(&csv, &tuning.result).map_err(TunerError::io(&csv))?;
    let json = dir.join("pso.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(tuning).expect("serialises"),
    )
    .map_err(TunerError::io(&json))?;
    let figure = convergence_figure(
        &format!(
            "PSO of the {} gains on {}",
            problem.objective.target.name(),
            problem.scenarios
        ),
        &[(
            format!("{} particles", tuning.config.particles),
            &tuning.result,
        )],
    );
    let mut written = vec![gains, csv, json];
    written.extend(plots::render(&figure, &dir.join("convergence"))?);
    Ok(written)
}

/// One [`crate::pso::IterationStats`] row per iteration.
fn write_convergence(path: &Path, result: &PsoResult) -> std::io::Result<()> {
    let mut w = csv::Writer::from_path(path)?;
    for s in &result.history {
        w.serialize(s)?;
    }
    w.flush()
}

/// gbest against iteration for each run (the paper's Figs. 5 and 6).
pub fn convergence_figure(title: &str, runs: &[(String, &PsoResult)]) -> Figure {
    let series = runs
        .iter()
        .enumerate()
        .map(|(i, (label, r))| Series {
            label: label.clone(),
            points: r
                .history
                .iter()
                .map(|s| (s.iteration as f64, s.gbest))
                .collect(),
            style: LineStyle::solid(i + 1),
        })
        .collect();
    let mut panel = Panel::over_time("global best fitness (ITAE)", "gbest", series);
    panel.x_label = "iteration".into();
    panel.y_axis = Axis::Log;
    let mut figure = Figure::new(title, 1, vec![panel]);
    figure.panel_size = (900, 500);
    figure
}

/// The tuned gains beside the paper's (Tables III and V) and the defaults they started from,
/// and the objective each gives on the tuning scenario.
pub fn gains_table(problem: &Problem, tuning: &Tuning, paper: &Gains) -> String {
    let target = problem.objective.target;
    let tuned = target.apply(&problem.base, &tuning.result.best_position);
    let paper = crate::fitness::astsmc(paper).expect("the paper's gains are ASTSMC gains");
    let (ours, base, theirs) = (
        target.vector(&tuned),
        target.vector(&problem.base),
        target.vector(&paper),
    );
    let mut table = plots::Table::numeric("gain", &["tuned", "default", "paper"]);
    for (i, label) in target.labels().iter().enumerate() {
        table.row([
            label.to_string(),
            format!("{:.4}", ours[i]),
            format!("{:.4}", base[i]),
            format!("{:.4}", theirs[i]),
        ]);
    }
    let mut out = table.text();
    let score = |g: &controller::gains::AstsmcGains| {
        let x = target.vector(g);
        (problem.fitness(&x), problem.diverges(&x))
    };
    let (t, _) = score(&tuned);
    let (d, _) = score(&problem.base);
    let (p, p_failed) = score(&paper);
    let _ = writeln!(
        out,
        "objective (eq. {}) on {}: tuned {t:.5}, default {d:.5} ({:+.2} %), paper's gains {}",
        if target == Target::Attitude { 36 } else { 35 },
        problem.scenarios,
        100.0 * (t - d) / d,
        if p_failed {
            "diverge".to_string()
        } else {
            format!("{p:.5}")
        }
    );
    out
}

/// Our sweep beside the paper's Table I (attitude) or II (position).
pub fn sweep_table(target: Target, runs: &[Tuning]) -> String {
    let paper = Paper::get();
    let rows: &[PsoRow] = match target {
        Target::Attitude => &paper.table_i,
        Target::Position => &paper.table_ii,
    };
    let mut table = plots::Table::numeric(
        "particles",
        &[
            "iterations",
            "time (ours)",
            "time (paper)",
            "speed-up",
            "1st iteration gbest (ours)",
            "(paper)",
            "last gbest (ours)",
            "(paper)",
        ],
    );
    for t in runs {
        let first = t.result.history.first().map_or(f64::NAN, |s| s.gbest);
        let row = rows
            .iter()
            .find(|r| r.particles as usize == t.config.particles);
        let (paper_time, speed_up, p_first, p_last) = match row {
            Some(r) => (
                format!("{} min", r.minutes),
                format!("{:.0}x", r.minutes * 60.0 / t.wall_time_s),
                format!("{}", r.first_gbest),
                format!("{}", r.last_gbest),
            ),
            None => ("—".into(), "—".into(), "—".into(), "—".into()),
        };
        table.row([
            t.config.particles.to_string(),
            t.config.iterations.to_string(),
            format!("{:.2} s", t.wall_time_s),
            paper_time,
            speed_up,
            format!("{first:.4}"),
            p_first,
            format!("{:.4}", t.result.best_fitness),
            p_last,
        ]);
    }
    table.markdown()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluators::InProcess;
    use crate::fitness::{Objective, TUNED, Target};
    use controller::Gains;
    use scenario::Scenario;

    /// On the real gain-tuning fitness (a 2 s nominal flight, to keep the test short), tiny
    /// swarms never end worse than the base gains they start from.
    #[test]
    fn tuning_never_ends_worse_than_the_base_gains() {
        let base =
            crate::fitness::astsmc(&Gains::load(TUNED, None).unwrap()).expect("ASTSMC gains");
        let scenario = Scenario::builtin("nominal")
            .unwrap()
            .with_duration(2.0)
            .unwrap();
        for target in [Target::Attitude, Target::Position] {
            let problem = Problem::on(
                scenario.clone(),
                base,
                Objective {
                    target,
                    effort_weight: 0.0,
                },
            );
            let f_base = problem.fitness(&start(&problem));
            for seed in 0..4 {
                let config = PsoConfig {
                    particles: 2,
                    iterations: 2,
                    ..PsoConfig::paper(seed)
                };
                let t = run(
                    &config,
                    &problem,
                    "test",
                    &mut InProcess { problem: &problem },
                    "test",
                )
                .unwrap();
                assert!(
                    t.result.best_fitness <= f_base,
                    "{target:?}, seed {seed}: {} > {f_base}",
                    t.result.best_fitness
                );
            }
        }
    }
}
