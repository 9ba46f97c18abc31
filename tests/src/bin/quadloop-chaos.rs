//! `quadloop-chaos`: real-time flights in which one process is killed (or frozen) at a random
//! moment and brought back, and whole launches disturbed from outside; a table per fault of what
//! the rest of the system did.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use quadloop_tests::chaos::{self, Fault, Target, TrialConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fault injection: N real-time flights (PSO runs for workers), each with a process killed with
/// SIGKILL (or frozen with SIGSTOP) at a random time and restarted (or continued) after a delay;
/// or N launches disturbed from outside (double-launch, launcher-kill, launcher-interrupt,
/// tuner-kill, pipeline-kill, neighbour, forged-end-of-run, second-publisher). Prints a table and
/// `recovered: K/N` (or `refused: K/N`) per fault; exits 1 when any trial failed.
#[derive(Parser)]
#[command(name = "quadloop-chaos", version)]
struct Cli {
    #[arg(long, default_value_t = 5)]
    trials: u32,
    /// plant, controller, monitor, worker, or random (a random one of these per trial); or a
    /// launch fault: double-launch, launcher-kill, launcher-interrupt, tuner-kill,
    /// pipeline-kill, neighbour, forged-end-of-run, second-publisher.
    #[arg(long, default_value = "random")]
    process: String,
    /// KILL (then restart with the same command line) or STOP (then SIGCONT).
    #[arg(long, default_value = "KILL")]
    signal: Fault,
    /// Seconds between the fault and the restart.
    #[arg(long, default_value_t = 0.5)]
    delay: f64,
    /// With --signal STOP: how long the process stays frozen, ms (instead of --delay).
    #[arg(long, conflicts_with = "delay")]
    hold_ms: Option<f64>,
    /// Tracking (error under 0.1 m, NORMAL) must be back within this long of each restart or
    /// thaw, simulated s: a longer freeze leaves a larger error to close. At most --duration.
    #[arg(long, default_value_t = chaos::RECOVER_WITHIN_S)]
    recover_within_s: f64,
    /// Flight length, s.
    #[arg(long, default_value_t = 8.0)]
    duration: f64,
    /// Faults in a row in each trial.
    #[arg(long, default_value_t = 1)]
    faults: u32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory [default: runs/<timestamp>-chaos/].
    #[arg(long)]
    out: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let fixed: Option<Target> = match cli.process.as_str() {
        "random" => None,
        p => match p.parse() {
            Ok(t) => Some(t),
            Err(e) => {
                eprintln!("quadloop-chaos: --process: {e}");
                return ExitCode::from(2);
            }
        },
    };
    let hold_ok = cli
        .hold_ms
        .is_none_or(|h| h.is_finite() && h >= 0.0 && cli.signal == Fault::Stop);
    let invalid = [
        (
            "--hold-ms",
            "a finite number of ms >= 0, with --signal STOP",
            hold_ok,
        ),
        (
            "--delay",
            "a finite number of seconds >= 0",
            cli.delay.is_finite() && cli.delay >= 0.0,
        ),
        (
            "--duration",
            "a finite number of seconds >= 5",
            cli.duration.is_finite() && cli.duration >= 5.0,
        ),
        (
            "--recover-within-s",
            "a number of seconds > 0 and at most --duration",
            cli.recover_within_s > 0.0 && cli.recover_within_s <= cli.duration,
        ),
        ("--faults", "at least 1", cli.faults >= 1),
        ("--trials", "at least 1", cli.trials >= 1),
    ]
    .into_iter()
    .find(|(_, _, ok)| !ok);
    if let Some((field, expected, _)) = invalid {
        eprintln!("quadloop-chaos: {field} must be {expected}");
        return ExitCode::from(2);
    }
    let out = cli.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-chaos",
            chrono::Utc::now().format("%Y%m%d-%H%M%S")
        ))
    });
    let delay_s = cli.hold_ms.map_or(cli.delay, |h| h * 1e-3);
    let mut rng = ChaCha8Rng::seed_from_u64(cli.seed);
    let mut results = Vec::new();
    for trial in 0..cli.trials {
        let target = fixed.unwrap_or_else(|| Target::ALL[rng.random_range(0..Target::ALL.len())]);
        // The first fault between 1 s and 2 s before the end of the flight's first half.
        let first = 1.0 + rng.random::<f64>() * (cli.duration / 2.0 - 1.0).max(0.5);
        let config = TrialConfig {
            target,
            fault: cli.signal,
            delay_s,
            duration_s: cli.duration,
            faults: cli.faults,
            first_fault_s: first,
            fault_every_s: 1.0 + delay_s,
            recover_within_s: cli.recover_within_s,
            // Two launches 0-50 ms apart (drawn only for them, so that the other faults' seeds
            // draw what they always did).
            stagger_s: if target == Target::DoubleLaunch {
                rng.random::<f64>() * 0.05
            } else {
                0.0
            },
            domain: format!("chaos{}t{trial}", std::process::id()),
            dir: out.join(format!("trial-{trial:02}-{}", target.name())),
        };
        if target.is_launch_fault() {
            eprint!(
                "chaos: trial {}/{}: {} at {first:.2} s ... ",
                trial + 1,
                cli.trials,
                target.name()
            );
        } else {
            eprint!(
                "chaos: trial {}/{}: {} {:?} at {first:.2} s ... ",
                trial + 1,
                cli.trials,
                target.name(),
                cli.signal
            );
        }
        match chaos::run_trial(&config) {
            Ok(r) => {
                let word = match (r.ok, target.must_be_refused()) {
                    (false, _) => "FAILED",
                    (true, true) => "refused",
                    (true, false) => "recovered",
                };
                if r.outcome.is_empty() {
                    eprintln!("{word}");
                } else {
                    eprintln!("{word} ({})", r.outcome);
                }
                for c in r.checks.iter().filter(|c| !c.ok) {
                    eprintln!("    {}: {}", c.name, c.detail);
                }
                results.push(r);
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let table = chaos::table(&results);
    println!("{table}");
    let _ = std::fs::create_dir_all(&out);
    let _ = std::fs::write(out.join("chaos.md"), &table);
    let _ = std::fs::write(
        out.join("chaos.json"),
        serde_json::to_string_pretty(&results).unwrap_or_default(),
    );
    eprintln!("chaos: wrote {}", out.display());
    if results.iter().all(|r| r.ok) {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
