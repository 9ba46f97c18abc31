//! The worker trial: a PSO run over worker processes, one of which is killed or frozen.

use super::*;

/// A PSO run on two attached workers, one of which is disturbed; the result must equal an
/// undisturbed run's.
pub(super) fn worker_trial(config: &TrialConfig, result: &mut TrialResult) -> std::io::Result<()> {
    let d = &config.domain;
    // Long enough that the run outlives every fault and restart (one worker does ~100
    // iterations of 6 particles per half second here, a fault and restart take ~1.1 s).
    let pso_iterations = (300 * (config.faults + 1)).to_string();
    let pso_args = [
        "pso",
        "--particles",
        "6",
        "--iterations",
        &pso_iterations,
        "--seed",
        "3",
        "--worker-timeout",
        "1",
    ];
    let reference = config.dir.join("reference");
    let status = Command::new(binary("tuner"))
        .args(pso_args)
        .args(["--out", &reference.display().to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()?;
    if !status.success() {
        return Err(std::io::Error::other("the reference PSO run failed"));
    }
    let strings = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut workers: Vec<Proc> = (0..2)
        .map(|id| Proc {
            name: "worker",
            args: strings(&["worker", "--domain", d, "--id", &id.to_string()]),
            child: None,
        })
        .collect();
    for w in &mut workers {
        w.start(&config.dir)?;
    }
    // The tuner attaches to the workers once they are on the bus.
    let domain = Domain::new(d).expect("a valid domain");
    let deadline = rt::now_ns() + 20_000_000_000;
    while bus::cleanup::alive_node_names(&domain)
        .map_err(std::io::Error::other)?
        .iter()
        .filter(|n| n.starts_with("worker-"))
        .count()
        < 2
    {
        if rt::now_ns() > deadline {
            return Err(std::io::Error::other("the workers did not come up"));
        }
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
    }
    let disturbed = config.dir.join("disturbed");
    let mut tuner = Proc {
        name: "tuner",
        args: [
            strings(&pso_args),
            strings(&[
                "--attach",
                "--domain",
                d,
                "--out",
                &disturbed.display().to_string(),
            ]),
        ]
        .concat(),
        child: None,
    };
    tuner.start(&config.dir)?;
    // The tuner's progress lines, read as they are appended (the log only grows).
    let mut log = File::open(config.dir.join("tuner.log"))?;
    let (mut tail, mut iterations) = (String::new(), 0);
    let mut faults_done = 0;
    let mut next_fault_ns = 0;
    let mut awaiting_worker = false;
    let mut restart_at: Option<u64> = None;
    let give_up = rt::now_ns() + 120_000_000_000;
    while (tuner.running() || restart_at.is_some()) && rt::now_ns() < give_up {
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
        use std::io::Read as _;
        let _ = log.read_to_string(&mut tail);
        // Whole lines only: a line being written is counted once it is complete.
        if let Some(end) = tail.rfind('\n') {
            iterations += tail[..end].matches("iteration ").count();
            tail.drain(..=end);
        }
        // A worker killed while it creates its node leaves files iceoryx2 cannot clean until the
        // domain is gone (see `bus::cleanup::remove_leftovers`), and its connections take a
        // moment to settle: the next fault comes half a second after the restarted worker is
        // on the bus, as in the flights.
        if awaiting_worker
            && bus::cleanup::alive_node_names(&domain)
                .map_err(std::io::Error::other)?
                .iter()
                .any(|n| n == "worker-0")
        {
            awaiting_worker = false;
            next_fault_ns = rt::now_ns() + 500_000_000;
        }
        if faults_done < config.faults
            && restart_at.is_none()
            && !awaiting_worker
            && iterations >= 3
            && rt::now_ns() >= next_fault_ns
        {
            result.fault_at_s.push(iterations as f64);
            result
                .shm_files_before_fault
                .push(bus::cleanup::domain_files(&domain).len());
            workers[0].signal(if config.fault == Fault::Kill {
                Signal::KILL
            } else {
                Signal::STOP
            });
            restart_at = Some(rt::now_ns() + (config.delay_s * 1e9) as u64);
            faults_done += 1;
        }
        if restart_at.is_some_and(|at| rt::now_ns() >= at) {
            restart_at = None;
            result.restarts += 1;
            awaiting_worker = true;
            let ok = match config.fault {
                Fault::Kill => {
                    workers[0].exited();
                    workers[0].start(&config.dir).is_ok()
                }
                Fault::Stop => {
                    workers[0].signal(Signal::CONT);
                    true
                }
            };
            result.restarts_ok += u32::from(ok);
        }
        tuner.exited();
    }
    let finished = !tuner.running();
    tuner.stop();
    for w in &mut workers {
        w.stop();
    }
    let same = finished
        && pso_result(&reference).is_some()
        && pso_result(&reference) == pso_result(&disturbed);
    result.checks.push(Check::judged(
        "the PSO result is the undisturbed one",
        same,
        if finished {
            String::new()
        } else {
            "the tuner did not finish".into()
        },
    ));
    result.checks.push(Check::judged(
        "restarted",
        result.restarts_ok == config.faults,
        format!(
            "{} of {} faults restarted",
            result.restarts_ok, config.faults
        ),
    ));
    result.samples_unaccounted = 0;
    Ok(())
}

pub(super) fn pso_result(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("pso.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .map(|v| v["result"].clone())
}
