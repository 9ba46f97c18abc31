//! The verdict of a flight trial: each check named, from what the bus showed and what the
//! processes left in their files.

use super::flight::Observed;
use super::*;

pub(super) fn judge(
    config: &TrialConfig,
    seen: &Observed,
    outage_misses: &[u64],
    result: &mut TrialResult,
) {
    let summaries = read_summaries(&config.dir);
    let (mut lost, mut unaccounted) = (0u64, 0i64);
    for s in &summaries {
        for topic in ["state", "command"] {
            let t = &s[topic];
            let (p, r, l) = (
                t["published"].as_u64().unwrap_or(0),
                t["received"].as_u64().unwrap_or(0),
                t["lost"].as_u64().unwrap_or(0),
            );
            lost += l;
            unaccounted += p as i64 - r as i64 - l as i64;
        }
    }
    result.samples_lost = lost;
    result.samples_unaccounted = unaccounted;
    result.checks.push(Check::judged(
        "every sample accounted for",
        unaccounted == 0 && !summaries.is_empty(),
        format!(
            "{} monitor summaries, {lost} lost, {unaccounted} unaccounted",
            summaries.len()
        ),
    ));
    result.recovered_after_s = seen.recovered_at_s.clone();

    match config.target {
        Target::Controller => {
            result.failsafe_after_s = failsafe_after_s(seen, result, PERIOD_S);
            let bound = COMMAND_TIMEOUT_S + 2.0 * PERIOD_S;
            result.checks.push(Check::judged(
                "failsafe within timeout + 2 periods",
                result.failsafe_after_s.len() == config.faults as usize
                    && result.failsafe_after_s.iter().all(|&t| t <= bound),
                format!("{:?} s (bound {bound} s)", result.failsafe_after_s),
            ));
            result.checks.push(Check::judged(
                "never below the ground",
                seen.lowest_z_in_failsafe > -0.05,
                format!("lowest z in failsafe {:.3} m", seen.lowest_z_in_failsafe),
            ));
            let back = seen
                .mode_changes
                .iter()
                .filter(|(_, m)| *m == mode::NORMAL)
                .count();
            result.checks.push(Check::judged(
                "normal again, tracking in time",
                back >= config.faults as usize && recovered_in_time(config, seen),
                format!(
                    "{back} returns to normal, recovered after {:?} s (bound {} s)",
                    seen.recovered_at_s, config.recover_within_s
                ),
            ));
        }
        Target::Plant if config.fault == Fault::Stop => {
            judge_stall(config, seen, &summaries, result)
        }
        Target::Plant => {
            let log =
                std::fs::read_to_string(config.dir.join("controller.log")).unwrap_or_default();
            let reported = log.matches("no fresh state").count();
            result.checks.push(Check::judged(
                "controller silent while the plant is gone, and says so",
                seen.commands_while_plant_gone == 0 && reported >= config.faults as usize,
                format!(
                    "{} commands; {reported} stale-state reports for {} faults",
                    seen.commands_while_plant_gone, config.faults
                ),
            ));
            let (runs, ended, final_error) = last_flight(&summaries);
            result.checks.push(Check::judged(
                "the flight restarts cleanly",
                runs == 1 + u64::from(config.faults) && ended == "end_of_run" && final_error < 0.05,
                format!("{runs} runs, ended by {ended}, final error {final_error:.3} m"),
            ));
        }
        Target::Monitor => {
            let extra = outage_misses.iter().sum::<u64>();
            let outage_periods = (config.delay_s / PERIOD_S) as u64 * u64::from(config.faults);
            result.checks.push(Check::timing(
                // A handful of misses per second is this VM's own rate; the monitor must add none.
                "the loop does not notice the monitor's death",
                extra as f64 <= 2.0 + 0.01 * outage_periods as f64,
                format!("{extra} deadline misses in {outage_periods} periods without a monitor"),
            ));
            // A SIGKILLed monitor writes no summary, only its CSV so far; each new one writes its
            // files into the next `attach-<n>/`, so only the last monitor's summary exists.
            let killed = if config.fault == Fault::Kill {
                config.faults as usize
            } else {
                0
            };
            let killed_dirs: Vec<PathBuf> = std::iter::once(config.dir.clone())
                .chain((2..).map(|n| config.dir.join(format!("attach-{n}"))))
                .take(killed)
                .collect();
            let valid: Result<Vec<String>, String> = killed_dirs
                .iter()
                .map(|d| csv_valid(&d.join("samples.csv")))
                .collect();
            result.checks.push(Check::judged(
                "the killed monitors' CSVs are valid",
                valid.is_ok(),
                valid.map(|v| v.join(", ")).unwrap_or_else(|e| e),
            ));
            let last_dir = if killed == 0 {
                config.dir.clone()
            } else {
                config.dir.join(format!("attach-{}", killed + 1))
            };
            let attached = summaries.len() == 1
                && last_dir.join("summary.json").exists()
                && summaries[0]["state"]["received"].as_u64().unwrap_or(0) > 0;
            result.checks.push(Check::judged(
                "a new monitor re-attaches",
                attached,
                format!(
                    "{} summaries, the last in {}",
                    summaries.len(),
                    last_dir.display()
                ),
            ));
        }
        _ => {}
    }
}

/// A frozen plant is, to the vehicle, a loss of commands: the periods it missed go through the
/// watchdog (the failsafe flies them once the command timeout has passed), it reports the stall,
/// the monitor raises `plant_stalled`, and tracking comes back.
fn judge_stall(
    config: &TrialConfig,
    seen: &Observed,
    summaries: &[serde_json::Value],
    result: &mut TrialResult,
) {
    let holds_ms: Vec<f64> = result
        .figures
        .iter()
        .filter(|(n, _)| n == "hold_ms")
        .map(|(_, v)| *v)
        .collect();
    let stalls: Vec<u64> = summaries
        .iter()
        .flat_map(|s| s["events"].as_array().cloned().unwrap_or_default())
        .filter(|e| e["kind"] == "plant_stalled")
        .filter_map(|e| e["ticks"].as_u64())
        .collect();
    // Each hold is reported as at least the periods it lasted by the runner's own clock, less
    // three: the period in progress when it stopped and the first one after it resumed are
    // published (not skipped), and a hold is whole periods rounded down (measured: 500 ticks for
    // 1001.9 ms, 499 for 1002.1 ms); the scheduler may add to a stall, never remove.
    let reported = stalls.len() >= holds_ms.len()
        && holds_ms.iter().all(|&h| {
            stalls
                .iter()
                .any(|&t| t as f64 >= h * 1e-3 / PERIOD_S - 3.0)
        });
    result.checks.push(Check::judged(
        "the stall is reported (plant_stalled)",
        reported && !holds_ms.is_empty(),
        format!("holds {holds_ms:.1?} ms, plant_stalled events of {stalls:?} ticks"),
    ));
    let hold_s = config.delay_s;
    if hold_s > COMMAND_TIMEOUT_S {
        result.failsafe_after_s = failsafe_after_s(seen, result, 2.0 * PERIOD_S);
        // The fault time is extrapolated from the newest state to just after the signal, so the
        // bounds have 10 ms beside the two periods for that state's lateness, and the lower one
        // the time the signal took to send.
        let bound = COMMAND_TIMEOUT_S + 2.0 * PERIOD_S + 0.01;
        result.checks.push(Check::judged(
            "the failsafe flies the stall from the command timeout on",
            result.failsafe_after_s.len() == config.faults as usize
                && result
                    .failsafe_after_s
                    .iter()
                    .zip(sending_s(result))
                    .all(|(&t, sending)| (COMMAND_TIMEOUT_S - 0.01 - sending..=bound).contains(&t)),
            format!(
                "{:?} s after the stop (bound {bound} s)",
                result.failsafe_after_s
            ),
        ));
    }
    result.checks.push(Check::judged(
        "never below the ground",
        seen.lowest_z_in_failsafe > -0.05,
        format!("lowest z in failsafe {:.3} m", seen.lowest_z_in_failsafe),
    ));
    let (runs, ended, final_error) = last_flight(summaries);
    result.checks.push(Check::judged(
        "one run, ended by the plant, back on the path",
        runs == 1 && ended == "end_of_run" && final_error < 0.05,
        format!("{runs} runs, ended by {ended}, final error {final_error:.3} m"),
    ));
    result.checks.push(Check::judged(
        "normal again, tracking in time after the thaw",
        recovered_in_time(config, seen),
        format!(
            "recovered after {:?} s (bound {} s)",
            seen.recovered_at_s, config.recover_within_s
        ),
    ));
    let log = std::fs::read_to_string(config.dir.join("controller.log")).unwrap_or_default();
    let said = log.matches("no fresh state").count();
    result.checks.push(Check::judged(
        "controller silent while the plant is frozen",
        seen.commands_while_plant_gone == 0
            && (hold_s <= COMMAND_TIMEOUT_S || said >= config.faults as usize),
        format!(
            "{} commands; {said} stale-state reports for {} faults",
            seen.commands_while_plant_gone, config.faults
        ),
    ));
}

/// Tracking came back after every fault, each within `config.recover_within_s`.
fn recovered_in_time(config: &TrialConfig, seen: &Observed) -> bool {
    seen.recovered_at_s.len() >= config.faults as usize
        && seen
            .recovered_at_s
            .iter()
            .all(|&t| t <= config.recover_within_s)
}

/// How long each fault's signal took to send (0 where not measured).
fn sending_s(result: &TrialResult) -> impl Iterator<Item = f64> + '_ {
    (0..result.fault_at_s.len()).map(|i| result.fault_sending_s.get(i).copied().unwrap_or(0.0))
}

/// From each fault to the first FAILSAFE entry at most `early_s` before it (the fault time is an
/// estimate) or before its signal was sent, s; infinite where none came.
fn failsafe_after_s(seen: &Observed, result: &TrialResult, early_s: f64) -> Vec<f64> {
    let entries: Vec<f64> = seen
        .mode_changes
        .iter()
        .filter(|(_, m)| *m == mode::FAILSAFE)
        .map(|(t, _)| *t)
        .collect();
    result
        .fault_at_s
        .iter()
        .zip(sending_s(result))
        .map(|(f, sending)| {
            entries
                .iter()
                .find(|&&t| t >= f - early_s - sending)
                .map_or(f64::INFINITY, |t| t - f)
        })
        .collect()
}

/// The last monitor's runs, what ended its flight and the final position error (m); 0, empty
/// and infinite where it wrote no summary.
fn last_flight(summaries: &[serde_json::Value]) -> (u64, String, f64) {
    let last = summaries.last();
    let runs = last.and_then(|s| s["runs"].as_u64()).unwrap_or(0);
    let ended = last
        .and_then(|s| s["ended_by"].as_str().map(str::to_string))
        .unwrap_or_default();
    let final_error = last
        .and_then(|s| s["final_position_error_m"].as_f64())
        .unwrap_or(f64::INFINITY);
    (runs, ended, final_error)
}

/// Every line but the last complete, parsable and as wide as the header; the number of rows.
pub(super) fn csv_valid(path: &Path) -> Result<String, String> {
    if std::fs::metadata(path).map_err(|e| e.to_string())?.len() == 0 {
        return Err("empty".into());
    }
    let rows = monitor::read_samples(path).map_err(|e| e.to_string())?;
    Ok(format!("{} complete rows", rows.len()))
}

/// The monitor's `summary.json`, then those of the monitors that re-attached.
pub(super) fn read_summaries(dir: &Path) -> Vec<serde_json::Value> {
    let mut dirs = vec![dir.to_path_buf()];
    dirs.extend(
        (2..)
            .map(|n| dir.join(format!("attach-{n}")))
            .take_while(|d| d.exists()),
    );
    dirs.iter()
        .filter_map(|d| std::fs::read_to_string(d.join("summary.json")).ok())
        .filter_map(|t| serde_json::from_str(&t).ok())
        .collect()
}
