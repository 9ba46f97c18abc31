//! The Python package flies: its controller example (`python/examples/controller.py`, on
//! iceoryx2's Python bindings from PyPI) answers a real-time plant on the helix, watched by the
//! monitor, without a failsafe and within a tracking bound measured from its runs.
//!
//! Needs `python3` with the venv module (Debian: python3-venv) and the Python registry, or a
//! wheel of `iceoryx2` 0.10 in pip's find-links. The venv is made once under the target
//! directory (`pyvenv-test`) and reused. When pip cannot reach the registry the test says so and
//! passes without flying; every other failure fails it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use quadloop_tests::{Processes, binary, summary, unique_domain, workspace};

/// What pip prints when it cannot connect to the registry. "No matching distribution" alone is
/// not one of them: it is also what a reachable registry without a wheel for this Python says,
/// which must fail the test.
const OFFLINE_SIGNS: [&str; 6] = [
    "Failed to establish a new connection",
    "Temporary failure in name resolution",
    "Network is unreachable",
    "ConnectTimeoutError",
    "ReadTimeoutError",
    "ProxyError",
];

/// Runs `command` to completion within `timeout`, output captured.
fn run(p: &mut Processes, name: &str, command: &mut Command, timeout: Duration) -> Output {
    p.spawn(
        name,
        command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    p.output(name, timeout)
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `<target>/pyvenv-test` with iceoryx2 0.10 installed: its python, or `None` when pip cannot
/// reach the registry.
fn venv_python(p: &mut Processes) -> Option<PathBuf> {
    let target = binary("plant")
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/plant")
        .to_path_buf();
    let venv = target.join("pyvenv-test");
    let python = venv.join("bin/python");
    let has_iceoryx2 = |p: &mut Processes| {
        python.exists()
            && run(
                p,
                "import",
                Command::new(&python).args(["-c", "import iceoryx2"]),
                Duration::from_secs(60),
            )
            .status
            .success()
    };
    if has_iceoryx2(p) {
        return Some(python);
    }
    // --clear: a venv left half-made by an interrupted run is made again.
    let made = run(
        p,
        "venv",
        Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(&venv),
        Duration::from_secs(120),
    );
    assert!(
        made.status.success(),
        "python3 -m venv failed (Debian needs python3-venv):\n{}",
        text(&made)
    );
    let pip = run(
        p,
        "pip",
        Command::new(venv.join("bin/pip")).args([
            "install",
            "--disable-pip-version-check",
            "--timeout",
            "30",
            "--retries",
            "2",
            "iceoryx2==0.10.*",
        ]),
        Duration::from_secs(600),
    );
    if !pip.status.success() {
        let said = text(&pip);
        if OFFLINE_SIGNS.iter().any(|s| said.contains(s)) {
            eprintln!(
                "SKIPPED the Python controller's flight: pip cannot reach the Python registry \
                 to install iceoryx2==0.10.*:\n{said}"
            );
            return None;
        }
        panic!("pip install iceoryx2==0.10.* failed:\n{said}");
    }
    assert!(has_iceoryx2(p), "iceoryx2 installed but not importable");
    Some(python)
}

#[test]
fn the_python_controller_flies_the_helix_without_a_failsafe() {
    let domain = unique_domain("pycontrol");
    let mut p = Processes::default();
    let Some(python) = venv_python(&mut p) else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let python_dir = workspace().join("python");
    p.spawn(
        "monitor",
        Command::new(binary("monitor"))
            .args(["--domain", &domain, "--status-every", "0", "--out"])
            .arg(out.path())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    p.spawn(
        "controller",
        Command::new(&python)
            .arg(python_dir.join("examples/controller.py"))
            .args(["--domain", &domain, "--ready-timeout", "60"])
            .env("PYTHONPATH", &python_dir)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    // The plant flies once the controller publishes commands and both it and the monitor
    // subscribe: readiness from iceoryx2's counts, no start-up guess.
    let plant = run(
        &mut p,
        "plant",
        Command::new(binary("plant")).args([
            "--domain",
            &domain,
            "--await-monitor",
            "--ready-timeout",
            "60",
        ]),
        Duration::from_secs(120),
    );
    let controller = p.output("controller", Duration::from_secs(30));
    let monitor = p.output("monitor", Duration::from_secs(60));
    assert!(plant.status.success(), "plant: {}", text(&plant));
    assert!(
        controller.status.success(),
        "controller.py: {}",
        text(&controller)
    );
    assert!(monitor.status.success(), "monitor: {}", text(&monitor));

    let s = summary(out.path());
    eprintln!(
        "python controller: round trip p50 {} µs p99 {} µs, {} deadline misses, {} commands for \
         {} states, ITAE position {:.3} m s², final error {:.4} m; {}",
        s["latency_ns"]["p50"].as_u64().unwrap() / 1000,
        s["latency_ns"]["p99"].as_u64().unwrap() / 1000,
        s["deadline_misses"],
        s["command"]["published"],
        s["state"]["published"],
        s["itae"]["position_total"].as_f64().unwrap(),
        s["final_position_error_m"].as_f64().unwrap(),
        String::from_utf8_lossy(&controller.stderr).trim(),
    );
    assert_eq!(s["verdict"], "clean", "{}", s["reasons"]);
    assert_eq!(s["ended_by"], "end_of_run");
    let kinds: Vec<&str> = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap())
        .collect();
    assert!(
        !kinds.contains(&"mode_change") && !kinds.contains(&"process_died"),
        "{kinds:?}"
    );
    assert_eq!(
        kinds.iter().filter(|k| **k == "controller_run").count(),
        1,
        "{kinds:?}"
    );
    // The whole helix was flown; a loaded machine makes the plant skip periods (up to 15 % seen).
    assert!(
        s["sim_time_s"].as_f64().unwrap() >= 9.99,
        "{}",
        s["sim_time_s"]
    );
    let states = s["state"]["published"].as_u64().unwrap();
    assert!(states > 2500, "{states} states");
    // Every state the plant published was answered or skipped by the Python controller, by its
    // own count (a latest-value reader descheduled skips to the newest: 1-2 % quiet, 2 % under
    // stress-ng --cpu 2; how many is the machine's and is printed above, not judged), and the
    // last one, END_OF_RUN, ended it. A controller that took states and left some unanswered
    // fails this; that the loop stayed closed is judged by the absence of a failsafe.
    let stderr = String::from_utf8_lossy(&controller.stderr);
    let line = stderr
        .lines()
        .rfind(|l| l.starts_with("controller.py: "))
        .unwrap_or_else(|| panic!("no summary line in {stderr}"));
    let count = |after: &str| -> u64 {
        line.split(after)
            .next()
            .and_then(|head| head.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count before `{after}` in {line}"))
    };
    let (sent, skipped) = (count(" commands over"), count(" states skipped"));
    assert_eq!(sent + skipped + 1, states, "{line}");
    assert_eq!(s["command"]["received"], sent);
    assert_eq!(s["command"]["lost"], 0);
    // The PID port tracks as the Rust PID does: ITAE 1.622-1.645 m s² and a final error of
    // 0.0192 m over five runs (the Rust PID: 1.628-1.653, 0.0192; docs/bus.md), whatever the
    // misses (7 to 102), in which the plant held the last command; lower (1.363) in a run in
    // which the plant skipped 15 % of the periods, which the ITAE then does not sum.
    let itae = s["itae"]["position_total"].as_f64().unwrap();
    assert!(itae < 2.0, "ITAE position {itae}");
    let final_error = s["final_position_error_m"].as_f64().unwrap();
    assert!(final_error < 0.03, "final position error {final_error} m");
}
