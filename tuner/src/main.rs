//! `tuner`: fly controllers offline against the plant, compare them with the paper, tune them.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use controller::{ControllerKind, Gains};
use scenario::Scenario;
use tuner::evaluators::{InProcess, StopFlag};
use tuner::fitness::{self, Objective, Problem, Target};
use tuner::pso::PsoConfig;
use tuner::scenarios::{Aggregate, ScenarioSet};
use tuner::{TunerError, compare, evaluate, output, report, tune};

#[derive(Parser)]
#[command(
    name = "tuner",
    version,
    about = "Fly quadrotor controllers offline, compare them with the paper, tune their gains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one controller on one scenario: print the figures, write a CSV and plots.
    Evaluate {
        /// astsmc, pid or bsmc.
        #[arg(long, default_value = "astsmc", value_parser = parse_controller)]
        controller: ControllerKind,
        /// nominal, mass, disturbance, or a scenario TOML file.
        #[arg(long, default_value = "nominal")]
        scenario: String,
        /// A gains TOML file, `default`, or `paper` (the paper's ASTSMC gains).
        #[arg(long)]
        gains: Option<String>,
        /// Output directory [default: runs/<timestamp>-evaluate/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Flight log format: mcap (Foxglove, PlotJuggler), csv, or both.
        #[arg(long, default_value = "mcap")]
        record: flightlog::Record,
    },
    /// Tune the ASTSMC's sliding-surface gains with PSO (the paper's Sec. III-D, Tables I-V).
    Pso(PsoArgs),
    /// Evaluate PSO candidates sent over the bus (started by `tuner pso --workers`, or by hand
    /// for `tuner pso --attach`).
    Worker {
        /// The domain the tuner runs on.
        #[arg(long, default_value = bus::DEFAULT_DOMAIN)]
        domain: String,
        /// This worker's number; the tuner addresses candidates to it.
        #[arg(long)]
        id: u32,
    },
    /// Tune on `nominal` (as the paper does), on nominal,mass,disturbance and on Monte-Carlo
    /// draws, and score each against the default gains on held-out draws no tuning flew; write
    /// robust.md (the table), robust.{png,svg} (the plot), held-out.csv and the tuned gains.
    Robust(RobustArgs),
    /// Fly the paper's ASTSMC gains, each half swapped with ours, on every built-in scenario:
    /// the swap-halves table of docs/model.md.
    PaperGains,
    /// Fly all three controllers on the built-in scenarios; write compare.md with our figures
    /// beside the paper's Tables VII and VIII, and the plots.
    Compare {
        /// ASTSMC gains: a TOML file, `default`, or `paper`.
        #[arg(long, default_value = "default")]
        astsmc_gains: String,
        /// Output directory [default: runs/<timestamp>-compare/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Flight log format: mcap (Foxglove, PlotJuggler), csv, or both.
        #[arg(long, default_value = "mcap")]
        record: flightlog::Record,
    },
}

#[derive(clap::Args)]
struct PsoArgs {
    /// attitude (12 gains, objective eq. 36) or position (2 gains, objective eq. 35).
    #[arg(long, default_value = "attitude")]
    target: Target,
    /// The controller whose gains are tuned; the PSO tunes the ASTSMC.
    #[arg(long, default_value = "astsmc", value_parser = parse_controller)]
    controller: ControllerKind,
    /// The scenarios every candidate flies: nominal, mass, disturbance, mass-inertial or a
    /// scenario TOML file, or several separated by commas (e.g. nominal,mass,disturbance).
    #[arg(long, default_value = "nominal")]
    scenario: String,
    /// Fly this many perturbed scenarios drawn from --distribution instead of --scenario.
    #[arg(long, conflicts_with = "scenario")]
    monte_carlo: Option<u32>,
    /// The Monte-Carlo distribution: `monte-carlo` (scenarios/monte-carlo.toml) or a TOML file.
    #[arg(long, default_value = "monte-carlo")]
    distribution: String,
    /// Seed of the Monte-Carlo draws [default: --seed].
    #[arg(long)]
    draw_seed: Option<u64>,
    /// How the objectives of several scenarios make one fitness.
    #[arg(long, value_enum, default_value = "mean")]
    aggregate: Aggregate,
    /// The gains the untuned half keeps and the tuned half is compared with: default, paper,
    /// or a gains TOML file.
    #[arg(long, default_value = "default")]
    gains: String,
    #[command(flatten)]
    swarm: SwarmArgs,
    /// Weight of the control effort (summed total variation of U1..U4) added to the ITAE.
    #[arg(long, default_value_t = 0.0)]
    effort_weight: f64,
    /// Run once per swarm size (e.g. 15,30,45,60,75) and print the layout of Tables I and II.
    #[arg(long, value_delimiter = ',', value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=10_000))]
    sweep: Vec<usize>,
    /// Evaluate on this many `tuner worker` processes started for the run (0: on this
    /// process's threads; at most 6, what the bus's topics admit).
    #[arg(long, default_value_t = 0, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=bus::MAX_WORKERS as u64))]
    workers: usize,
    /// Evaluate on the `tuner worker` processes already running on --domain.
    #[arg(long, conflicts_with = "workers")]
    attach: bool,
    /// A worker that has not answered a candidate after this long loses it to another, s.
    #[arg(long, default_value_t = 5.0)]
    worker_timeout: f64,
    /// in-process (threads or workers) or pipeline: fly every candidate through plant and
    /// controller processes in lockstep.
    #[arg(long, default_value = "in-process")]
    via: Via,
    /// The bus domain of workers, the pipeline and --publish [default: a private one, for
    /// --attach and --publish: quadloop].
    #[arg(long)]
    domain: Option<String>,
    /// Send the tuned gains to the controller running on --domain when done.
    #[arg(long)]
    publish: bool,
    /// Output directory [default: runs/<timestamp>-pso/].
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct RobustArgs {
    /// attitude or position.
    #[arg(long, default_value = "attitude")]
    target: Target,
    #[command(flatten)]
    swarm: SwarmArgs,
    /// Weight of the control effort added to the ITAE (docs/tuning.md: ITAE alone chatters).
    #[arg(long, default_value_t = 0.001)]
    effort_weight: f64,
    #[arg(long, value_enum, default_value = "mean")]
    aggregate: Aggregate,
    /// The Monte-Carlo distribution: `monte-carlo` (scenarios/monte-carlo.toml) or a TOML file.
    #[arg(long, default_value = "monte-carlo")]
    distribution: String,
    /// Draws the Monte-Carlo tuning flies per candidate.
    #[arg(long, default_value_t = 20)]
    draws: u32,
    /// Held-out draws every gain set is scored on.
    #[arg(long, default_value_t = 100)]
    held_out: u32,
    /// Seed of the tuning and held-out streams of draws.
    #[arg(long, default_value_t = 1)]
    draw_seed: u64,
    /// The gains tuning starts from and that the untuned half keeps.
    #[arg(long, default_value = "default")]
    gains: String,
    /// Output directory [default: runs/<timestamp>-robust/].
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The swarm of `pso` and `robust`: the paper's PSO but for its size, length and seed.
#[derive(clap::Args)]
struct SwarmArgs {
    /// Particles in the swarm (1 to 10 000).
    #[arg(long, default_value_t = 15, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=10_000))]
    particles: usize,
    /// Iterations, the evaluation of the initial swarm included (particles x iterations episodes;
    /// 1 to 100 000).
    #[arg(long, default_value_t = 100, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=100_000))]
    iterations: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SwarmArgs {
    /// The paper's PSO with `particles` particles and these iterations and seed.
    fn config(&self, particles: usize) -> PsoConfig {
        PsoConfig {
            particles,
            iterations: self.iterations,
            ..PsoConfig::paper(self.seed)
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Via {
    InProcess,
    Pipeline,
}

fn parse_controller(s: &str) -> Result<ControllerKind, String> {
    s.parse().map_err(|e: scenario::ConfigError| e.to_string())
}

fn run(cli: Cli) -> Result<(), TunerError> {
    match cli.command {
        Command::Evaluate {
            controller,
            scenario,
            gains,
            out,
            record,
        } => {
            let scenario = Scenario::load(&scenario)?;
            let gains = Gains::load(controller, gains.as_deref())?;
            let dir =
                output::run_dir(out.as_deref(), "evaluate").map_err(TunerError::io("runs"))?;
            let e = evaluate::evaluate(&scenario, &gains);
            rt::show!("{}: {}\n", e.label(), report::outcome_text(&e.result));
            rt::show!("{}", report::episode_table(&e.result));
            let written = evaluate::write_evaluation(&e, &dir, record)?;
            rt::show!("wrote {} files to {}\n", written.len(), dir.display());
        }
        Command::Pso(args) => pso(args)?,
        Command::Robust(args) => robust(args)?,
        Command::PaperGains => rt::show!("{}", tuner::paper_gains::table()?),
        Command::Worker { domain, id } => {
            let domain =
                bus::Domain::new(&domain).map_err(|e| invalid("--domain", e.to_string()))?;
            let stop = rt::stop_on_signals();
            let evaluated = tuner::distributed::worker(&domain, id, &stop)?;
            rt::say!("worker-{id}: {evaluated} candidates evaluated");
        }
        Command::Compare {
            astsmc_gains,
            out,
            record,
        } => {
            let gains = Gains::load(ControllerKind::Astsmc, Some(&astsmc_gains))?;
            let dir = output::run_dir(out.as_deref(), "compare").map_err(TunerError::io("runs"))?;
            let comparison = compare::compare(&gains)?;
            rt::show!("{}", comparison.table());
            if let Some(fit) = comparison.table_vii_fit() {
                rt::show!("\n{fit}");
            }
            comparison.write(&dir, &format!("`{astsmc_gains}`"), record)?;
            rt::show!("\nwrote {}\n", dir.join("compare.md").display());
        }
    }
    Ok(())
}

fn invalid(field: &str, reason: String) -> TunerError {
    TunerError::Config(scenario::ConfigError::Invalid {
        origin: "command line".into(),
        field: field.into(),
        reason,
    })
}

fn pso(args: PsoArgs) -> Result<(), TunerError> {
    if args.controller != fitness::TUNED {
        return Err(invalid(
            "--controller",
            format!(
                "is `{}`, but the PSO tunes the ASTSMC's sliding surfaces (the paper's Tables I-V)",
                args.controller
            ),
        ));
    }
    if !(args.effort_weight.is_finite() && args.effort_weight >= 0.0) {
        return Err(invalid(
            "--effort-weight",
            format!("must be >= 0, got {}", args.effort_weight),
        ));
    }
    // Workers and the pipeline load the scenarios themselves: give them paths they can open.
    let absolute = |name: &str| match std::fs::canonicalize(name) {
        Ok(path) if !scenario::BUILTIN_NAMES.contains(&name) && name != "monte-carlo" => {
            path.display().to_string()
        }
        _ => name.to_string(),
    };
    let scenarios = match args.monte_carlo {
        Some(count) => ScenarioSet::monte_carlo(
            &absolute(&args.distribution),
            count,
            args.draw_seed.unwrap_or(args.swarm.seed),
            args.aggregate,
        )?,
        None => {
            let names: Vec<String> = args.scenario.split(',').map(absolute).collect();
            ScenarioSet::listed(&names, args.aggregate)?
        }
    };
    let spec = scenarios.spec();
    let base = Gains::load(fitness::TUNED, Some(&args.gains))?;
    let problem = Problem {
        scenarios,
        base: fitness::astsmc(&base).expect("ASTSMC gains"),
        objective: Objective {
            target: args.target,
            effort_weight: args.effort_weight,
        },
    };
    if !(args.worker_timeout > 0.0 && args.worker_timeout <= 86_400.0) {
        return Err(invalid(
            "--worker-timeout",
            format!("must be within (0, 86400] s, got {}", args.worker_timeout),
        ));
    }
    let shared = args.attach || args.publish;
    let domain_name = args.domain.clone().unwrap_or_else(|| {
        if shared {
            bus::DEFAULT_DOMAIN.to_string()
        } else {
            format!("pso-{}", std::process::id())
        }
    });
    let domain = bus::Domain::new(&domain_name).map_err(|e| invalid("--domain", e.to_string()))?;
    let dir = output::run_dir(args.out.as_deref(), "pso").map_err(TunerError::io("runs"))?;
    let paper = Gains::load(fitness::TUNED, Some("paper"))?;
    let sizes = if args.sweep.is_empty() {
        vec![args.swarm.particles]
    } else {
        args.sweep.clone()
    };
    let exe = std::env::current_exe()
        .map_err(|e| TunerError::Process(format!("cannot find the tuner binary: {e}")))?;
    let timeout = std::time::Duration::from_secs_f64(args.worker_timeout);
    // The domain is this run's own unless shared: its files go when the run returns, failed or
    // not (after the pipeline's processes, which the loop's scope drops first). A tuner killed
    // by SIGKILL leaves them to the next user of the domain (docs/reliability.md).
    let _own_domain = (!shared).then(|| OwnDomain(domain.clone()));
    // From here SIGINT and SIGTERM end the tuning within the wait in progress (processes coming
    // up, a swarm waiting on its workers, a pipeline episode, the publish) or before the next
    // swarm, through the teardown above and the evaluators' own (their processes stopped), with
    // exit code 130. An in-process swarm does not look at the flag: a second signal ends the
    // tuner at once.
    let stop = StopFlag::on(rt::stop_on_signals_or_die_on_the_second(
        "tuner: stopping: its processes are being stopped and its domain's files removed (a \
         second signal ends it at once and leaves them)\n",
    ));
    let mut runs = Vec::new();
    for &particles in &sizes {
        stop.check()?;
        let config = args.swarm.config(particles);
        let label = format!("{} particles", particles);
        let tuning = if args.via == Via::Pipeline {
            let bin_dir = exe.parent().expect("the tuner lives in a directory");
            // The plant process takes one scenario's name or path, not a set's spec.
            let one = match &problem.scenarios.source {
                tuner::scenarios::Source::Listed(names) => names[0].clone(),
                tuner::scenarios::Source::MonteCarlo { .. } => spec.clone(),
            };
            let mut pipeline =
                tuner::pipeline::Pipeline::start(bin_dir, &domain, &problem, &one, stop.clone())?;
            tune::run_until_stopped(&config, &problem, "pipeline", &mut pipeline, &stop, &label)?
        } else if args.workers > 0 || args.attach {
            let mut workers = if args.attach {
                tuner::distributed::Workers::attach(
                    &domain,
                    &problem,
                    &spec,
                    timeout,
                    stop.clone(),
                )?
            } else {
                tuner::distributed::Workers::spawn(
                    &exe,
                    &domain,
                    args.workers,
                    &problem,
                    &spec,
                    timeout,
                    stop.clone(),
                )?
            };
            let name = format!("{} workers", workers.live());
            let t = tune::run_until_stopped(&config, &problem, &name, &mut workers, &stop, &label)?;
            if workers.redispatched > 0 {
                rt::say!(
                    "pso: {} candidates were sent again after a worker died or timed out",
                    workers.redispatched
                );
            }
            t
        } else {
            let mut threads = InProcess { problem: &problem };
            tune::run_until_stopped(&config, &problem, "in-process", &mut threads, &stop, &label)?
        };
        rt::show!(
            "{label} x {} iterations ({}): gbest {:.6} after {} episodes in {:.2} s ({:.0} episodes/s)\n",
            config.iterations,
            tuning.evaluator,
            tuning.result.best_fitness,
            tuning.result.evaluations,
            tuning.wall_time_s,
            tuning.evaluations_per_second()
        );
        let run_dir = if sizes.len() > 1 {
            dir.join(format!("particles-{particles}"))
        } else {
            dir.clone()
        };
        std::fs::create_dir_all(&run_dir).map_err(TunerError::io(&run_dir))?;
        tune::write(&run_dir, &problem, &tuning)?;
        rt::show!("{}", tune::gains_table(&problem, &tuning, &paper));
        runs.push(tuning);
    }
    stop.check()?;
    if args.publish {
        let best = runs
            .iter()
            .min_by(|a, b| a.result.best_fitness.total_cmp(&b.result.best_fitness))
            .expect("one run");
        let id = tuner::pipeline::publish_gains(
            &domain,
            &problem.gains(&best.result.best_position),
            &stop,
        )?;
        rt::show!("published the tuned gains to the controller on `{domain}` as gains {id}\n");
    }
    if sizes.len() > 1 {
        let table = tune::sweep_table(args.target, &runs);
        rt::show!("\n{table}\n");
        let md = dir.join("sweep.md");
        std::fs::write(&md, &table).map_err(TunerError::io(&md))?;
        let curves: Vec<_> = runs
            .iter()
            .map(|t| (format!("{} particles", t.config.particles), &t.result))
            .collect();
        let figure = tune::convergence_figure(
            &format!("PSO of the {} gains: swarm sizes", args.target.name()),
            &curves,
        );
        plots::render(&figure, &dir.join("sweep-convergence"))?;
    }
    rt::show!("wrote {}\n", dir.display());
    Ok(())
}

fn robust(args: RobustArgs) -> Result<(), TunerError> {
    if args.draws == 0 || args.held_out == 0 {
        return Err(invalid("--draws/--held-out", "must be at least 1".into()));
    }
    if !(args.effort_weight.is_finite() && args.effort_weight >= 0.0) {
        return Err(invalid(
            "--effort-weight",
            format!("must be >= 0, got {}", args.effort_weight),
        ));
    }
    let base = Gains::load(fitness::TUNED, Some(&args.gains))?;
    let config = tuner::robust::RobustConfig {
        pso: args.swarm.config(args.swarm.particles),
        objective: Objective {
            target: args.target,
            effort_weight: args.effort_weight,
        },
        aggregate: args.aggregate,
        distribution: args.distribution,
        draws: args.draws,
        held_out: args.held_out,
        draw_seed: args.draw_seed,
    };
    let dir = output::run_dir(args.out.as_deref(), "robust").map_err(TunerError::io("runs"))?;
    let study = tuner::robust::study(&config, &fitness::astsmc(&base).expect("ASTSMC gains"))?;
    rt::show!("{}", study.table());
    study.write(&dir)?;
    rt::show!("wrote {}\n", dir.join("robust.md").display());
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            rt::say!("tuner: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// Removes a domain's files when dropped: a tuner's own domain is gone when the tuner is.
struct OwnDomain(bus::Domain);

impl Drop for OwnDomain {
    fn drop(&mut self) {
        let _ = bus::cleanup::remove_leftovers(&self.0);
    }
}
