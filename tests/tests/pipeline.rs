//! The real-time pipeline end to end: `scripts/launch.sh` starting plant, controller and monitor
//! processes on their own iceoryx2 domain, as a user runs it.

use std::path::Path;

use controller::{ControllerKind, Gains};
use quadloop_tests::{
    LAUNCH_TIMEOUT, Processes, launch, launch_flight, leftovers, processes_on, stderr, summary,
    unique_domain,
};
use runner::trace::Trace;
use scenario::Scenario;

fn assert_nothing_left(domain: &str) {
    assert_eq!(
        processes_on(domain),
        Vec::<String>::new(),
        "processes left running"
    );
    assert_eq!(
        leftovers(domain),
        Vec::<std::path::PathBuf>::new(),
        "shared memory left behind"
    );
}

/// The number a process's closing line gives just before `what` ("12 deadline misses").
fn count_before(log: &str, what: &str) -> u64 {
    log.split_once(what)
        .and_then(|(head, _)| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count before `{what}` in {log}"))
}

/// The number a process's closing line gives just after `what` ("answered of 998,").
fn count_after(log: &str, what: &str) -> u64 {
    log.split_once(what)
        .and_then(|(_, tail)| tail.split([',', ' ', '\n']).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count after `{what}` in {log}"))
}

#[test]
fn realtime_flight_of_two_seconds() {
    let domain = unique_domain("realtime");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    let o = launch_flight(&mut p, &domain, &out, &["--duration", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("round trip (latency)") && stdout.contains("ITAE x"),
        "{stdout}"
    );

    // Complete: it parses into the documented schema, every field present.
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let s: monitor::Summary = serde_json::from_str(&text).expect("summary.json has every field");
    assert_eq!(s.schema, "quadloop.summary.v2");
    assert_eq!((s.verdict.as_str(), s.reasons.len()), ("clean", 0));
    assert_eq!(s.unaccounted, 0);
    assert_eq!(s.domain, *domain);
    assert_eq!(
        (s.mode.as_str(), s.ended_by.as_str()),
        ("realtime", "end_of_run")
    );
    assert_eq!(s.ticks, 1000);
    assert_eq!(s.state.published, s.state.received + s.state.lost);
    assert_eq!(s.lost, 0, "lost samples: {:?} {:?}", s.state, s.command);
    assert_eq!(s.unpaired_commands, 0);
    // How many periods miss depends on the machine: the figure is the benchmark's, against
    // cyclictest in the same run (`quadloop-bench pipeline`). Here: the monitor's counts are
    // the plant's own closing line's, the rate is theirs over the ticks flown, and the loop
    // closed at all (most periods answered on any machine).
    let plant_log = std::fs::read_to_string(out.join("plant.log")).unwrap();
    let said = |what: &str| count_before(&plant_log, what);
    assert_eq!(
        (s.deadline_misses, s.missed_ticks),
        (said(" deadline misses"), said(" missed ticks")),
        "{plant_log}"
    );
    let rate = (s.deadline_misses + s.missed_ticks) as f64 / s.ticks as f64;
    assert!(
        (s.deadline_miss_rate - rate).abs() < 1e-12,
        "{}",
        s.deadline_miss_rate
    );
    assert!(rate < 0.5, "deadline-miss rate {rate}");
    for p in [s.latency_ns, s.period_jitter_ns, s.controller_compute_ns] {
        assert!(
            p.count > 900 && p.p50 <= p.p90 && p.p90 <= p.p99 && p.p99 <= p.p999 && p.p999 <= p.max,
            "{p:?}"
        );
    }
    assert!(s.itae.position_total > 0.0 && s.final_position_error_m < 0.05);
    assert!(
        s.wall_time_s > 1.9 && s.wall_time_s < 2.5,
        "wall time {}",
        s.wall_time_s
    );
    // The warm-up pings: sent by the plant in the lead before its deadlines, answered by the
    // controller on lanes the monitor does not read (its counts above are the loop's alone).
    // Each side counts its own: the plant counts the answers it received in time, which the
    // controller must have sent, and the controller answers each ping once.
    let controller_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    let pings = count_after(&plant_log, " warm-up pings answered of ");
    let answered_in_time = said(" warm-up pings answered");
    let answered = count_before(&controller_log, " warm-up pings answered");
    assert!(
        answered_in_time > 0
            && answered_in_time <= answered
            && answered <= pings
            && pings <= s.ticks,
        "pings {pings}, answered {answered} (in time {answered_in_time}), ticks {}",
        s.ticks
    );
    // Our loops allocate nothing; iceoryx2 0.10 allocates a small block per loaned sample (each
    // state or command, and each warm-up ping or answer): one per sample, but for those loaned
    // outside the counts (the plant's END_OF_RUN, counted before its loan; the controller's
    // first command, before its count starts, and its last, counted before its loan). Beyond
    // it come bursts not traced to their call site (iceoryx2's notifying and connecting, we
    // think): in 2 s flights with warm-up pings, 0 to 350 in the plant (0, 21, 142 or 204 in
    // ten launches, 350 in one test run of nine) and 0 to 61 in the controller, against 28 in
    // 10 s in the plant before the pings. These counts may hold that, and not a second
    // allocation per sample.
    let loans = |counted: u64| counted..=counted + counted / 4;
    assert!(
        loans(s.state.published - 1 + pings).contains(&s.plant_heap_allocations),
        "plant: {} for {} states and {pings} pings",
        s.plant_heap_allocations,
        s.state.published
    );
    assert!(
        loans(s.command.published - 2 + answered).contains(&s.controller_heap_allocations),
        "controller: {} for {} commands and {answered} answers",
        s.controller_heap_allocations,
        s.command.published
    );

    // The other files: samples, histogram, plots.
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, 1 + s.csv_rows);
    // A row for every answered state: only states whose command missed its budget (and was
    // never sent, or sent after the plant moved on) can lack one.
    assert_eq!(s.csv_rows, s.command.received - s.unpaired_commands);
    assert!(
        s.csv_rows + s.deadline_misses >= s.ticks - s.missed_ticks,
        "{} rows",
        s.csv_rows
    );
    let hgrm = std::fs::read_to_string(out.join("latency.hgrm")).unwrap();
    assert!(hgrm.contains("Percentile") && hgrm.contains("#[Max"));
    for plot in ["latency-percentiles", "jitter", "tracking"] {
        assert!(
            out.join(format!("{plot}.png")).exists() && out.join(format!("{plot}.svg")).exists(),
            "{plot}"
        );
    }
    assert_nothing_left(&domain);
}

/// The offline trace of `controller` on `scenario`.
fn offline(kind: ControllerKind, scenario: &str) -> (Trace, runner::EpisodeResult) {
    let scenario = Scenario::builtin(scenario).unwrap();
    let mut trace = Trace::with_capacity(scenario.steps());
    let result = runner::fly(&scenario, &Gains::load(kind, None).unwrap(), &mut trace);
    (trace, result)
}

/// Compares the monitor's samples.csv with the offline trace bit for bit, in every column the
/// two files share (state, reference, error, command, setpoint, super-twisting terms): f64s are
/// printed in their shortest round-trip form, so equal text is equal bits.
fn assert_bitwise_equal(out: &Path, trace: &Trace, result: &runner::EpisodeResult) {
    let got = monitor::read_samples(&out.join("samples.csv")).unwrap();
    assert_eq!(got.len(), trace.rows.len(), "one row per period");
    let mut compared = 0;
    for (k, (sample, row)) in got.iter().zip(&trace.rows).enumerate() {
        let serde_json::Value::Object(live) = serde_json::to_value(sample).unwrap() else {
            unreachable!("a record is an object")
        };
        let serde_json::Value::Object(offline) =
            serde_json::to_value(runner::FlightRecord::from(row)).unwrap()
        else {
            unreachable!("a record is an object")
        };
        for (column, expected) in &offline {
            // Offline, the bus and loop columns are empty.
            let Some(value) = live.get(column).filter(|_| !expected.is_null()) else {
                continue;
            };
            let bits = |v: &serde_json::Value| v.as_f64().map(f64::to_bits);
            assert_eq!(bits(value), bits(expected), "period {k}, column {column}");
            compared += 1;
        }
    }
    assert!(
        compared >= 40 * got.len(),
        "{compared} values compared over {} rows",
        got.len()
    );
    let s = summary(out);
    let itae = &s["itae"];
    for i in 0..3 {
        assert_eq!(
            itae["position"][i].as_f64().unwrap().to_bits(),
            result.itae.position[i].to_bits()
        );
        assert_eq!(
            itae["attitude"][i].as_f64().unwrap().to_bits(),
            result.itae.attitude[i].to_bits()
        );
    }
    assert_eq!(
        itae["yaw"].as_f64().unwrap().to_bits(),
        result.itae.yaw.to_bits()
    );
    assert_eq!(s["deadline_misses"], 0);
    assert_eq!(s["lost"], 0);
}

#[test]
fn lockstep_flight_is_bitwise_the_offline_run() {
    let domain = unique_domain("lockstep");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut p = Processes::default();
    let o = launch_flight(
        &mut p,
        &domain,
        &out,
        &["--lockstep", "--scenario", "disturbance"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (trace, result) = offline(ControllerKind::Astsmc, "disturbance");
    assert_bitwise_equal(&out, &trace, &result);
    assert_eq!(summary(&out)["mode"], "lockstep");
    assert_nothing_left(&domain);
}

#[test]
fn two_launches_on_different_domains_do_not_interfere() {
    let dir = tempfile::tempdir().unwrap();
    let runs = [
        (ControllerKind::Pid, "mass"),
        (ControllerKind::Bsmc, "nominal"),
    ];
    let domains: Vec<_> = runs.iter().map(|_| unique_domain("twolaunches")).collect();
    let mut p = Processes::default();
    for ((kind, scenario), domain) in runs.iter().zip(&domains) {
        let out = dir.path().join(domain);
        let kind = kind.to_string();
        p.spawn(
            domain,
            &mut launch(&[
                "--domain",
                domain,
                "--lockstep",
                "--controller",
                &kind,
                "--scenario",
                scenario,
                "--out",
                out.to_str().unwrap(),
            ]),
        );
    }
    for ((kind, scenario), domain) in runs.iter().zip(&domains) {
        let o = p.output(domain, LAUNCH_TIMEOUT);
        assert!(o.status.success(), "{domain}: {}", stderr(&o));
        // Each launch flew exactly its own controller on its own scenario, sample for sample.
        let (trace, result) = offline(*kind, scenario);
        assert_bitwise_equal(&dir.path().join(domain), &trace, &result);
        assert_nothing_left(domain);
    }
}

#[test]
fn bad_input_fails_before_anything_flies() {
    let dir = tempfile::tempdir().unwrap();
    let bad_gains = dir.path().join("gains.toml");
    std::fs::write(&bad_gains, "[astsmc.position]\nlambda = [1.0, 2.0]\n").unwrap();
    let bad_scenario = dir.path().join("scenario.toml");
    let nominal = Scenario::builtin("nominal").unwrap().to_toml();
    std::fs::write(
        &bad_scenario,
        nominal.replace("mass_kg = 1.0\ngravity", "mass_kg = -1.0\ngravity"),
    )
    .unwrap();
    let cases: [(&[&str], &str); 21] = [
        (&["--controller", "lqr"], "--controller"),
        // A negative duration given either way reaches the plant as one value, checked there.
        (&["--duration=-1"], "duration_s"),
        (&["--duration", "-1"], "duration_s"),
        (&["--duration", "1e12"], "duration_s"),
        // Less than one 2 ms period: nothing would fly.
        (&["--duration", "1e-9"], "at least one period"),
        (&["--max-miss-rate", "-0.1"], "--max-miss-rate"),
        (&["--command-budget-us", "-5"], "--command-budget-us"),
        (
            &["--command-budget-us", "99999999999"],
            "--command-budget-us",
        ),
        (&["--foxglove", "127.0.0.1:99999"], "--foxglove"),
        (&["--gains", bad_gains.to_str().unwrap()], "lambda"),
        (&["--gains", "/dev/null"], "--gains: cannot read /dev/null"),
        (
            &["--scenario", bad_scenario.to_str().unwrap()],
            "vehicle.mass_kg",
        ),
        (&["--scenario", "windy"], "unknown scenario `windy`"),
        // A side of a flight over two hosts: its bridge's endpoints, its own flags only.
        (
            &["--side", "plant"],
            "--side plant: needs --connect ENDPOINT",
        ),
        (&["--side", "sideways"], "--side"),
        (
            &["--listen", "tcp/127.0.0.1:7447"],
            "--listen: only for a flight over two hosts",
        ),
        (
            &[
                "--side",
                "controller",
                "--listen",
                "tcp/127.0.0.1:7447",
                "--duration",
                "3",
            ],
            "--duration: belongs to the plant's side",
        ),
        (
            &[
                "--side",
                "plant",
                "--connect",
                "tcp/127.0.0.1:7447",
                "--controller",
                "pid",
            ],
            "--controller: belongs to the controller's side",
        ),
        // Checked by the bridge itself (`quadloop-bridge --check`).
        (&["--side", "plant", "--connect", "nowhere"], "--connect"),
        (
            &["--side", "plant", "--connect", "tcp/127.0.0.1:99999"],
            "--connect",
        ),
        (
            &["--side", "plant", "--listen", "udp/127.0.0.1:7447"],
            "not `udp`",
        ),
    ];
    for (args, named) in cases {
        let domain = unique_domain("badinput");
        let out = dir.path().join(&*domain);
        let mut full = vec!["--domain", domain.as_str(), "--out", out.to_str().unwrap()];
        full.extend_from_slice(args);
        let mut p = Processes::default();
        p.spawn("launch", &mut launch(&full));
        let o = p.output("launch", LAUNCH_TIMEOUT);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(named), "{args:?}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?}: nothing is written for bad input");
        assert_nothing_left(&domain);
    }
}

/// A 1 kHz scenario is accepted with the default command budget (half the period); a fixed
/// 1000 µs default refused every period of 1 ms or less.
#[test]
fn the_default_command_budget_follows_the_period() {
    let dir = tempfile::tempdir().unwrap();
    let fast = dir.path().join("fast.toml");
    let nominal = Scenario::builtin("nominal").unwrap().to_toml();
    assert!(nominal.contains("dt_s = 0.002\n"));
    std::fs::write(&fast, nominal.replace("dt_s = 0.002\n", "dt_s = 0.001\n")).unwrap();
    let o = std::process::Command::new(quadloop_tests::binary("plant"))
        .args(["--scenario", fast.to_str().unwrap(), "--check"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The predictive wait's lead and window are bounded by 1000 µs (the command budget at the 2 ms
/// period) on both loop processes:
/// `u64::MAX` µs once passed the check and wrapped to nonsense when turned into ns.
#[test]
fn a_spin_lead_or_window_past_the_budget_is_refused() {
    for process in ["plant", "controller"] {
        for (flag, value, ok) in [
            ("--spin-lead-us", "1000", true),
            ("--spin-lead-us", "1001", false),
            ("--spin-lead-us", "18446744073709551615", false),
            ("--spin-window-us", "1000", true),
            ("--spin-window-us", "1001", false),
            ("--spin-window-us", "18446744073709551615", false),
        ] {
            let o = std::process::Command::new(quadloop_tests::binary(process))
                .args([flag, value, "--check"])
                .output()
                .unwrap();
            if ok {
                assert!(
                    o.status.success(),
                    "{process} {flag} {value}: {}",
                    stderr(&o)
                );
            } else {
                assert_eq!(o.status.code(), Some(2), "{process} {flag} {value}");
                assert!(stderr(&o).contains(flag), "{}", stderr(&o));
            }
        }
    }
}

/// Links planted in `--out` under the names of the monitor's other files (the summary, the
/// plots) would have the flight written outside it: refused before anything flies.
#[test]
fn an_out_directory_holding_a_link_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let victim = dir.path().join("victim.txt");
    std::fs::write(&victim, "PRECIOUS\n").unwrap();
    for (name, hard) in [("summary.txt", false), ("tracking.svg", true)] {
        let domain = unique_domain("linkedout");
        let out = dir.path().join(&*domain);
        std::fs::create_dir(&out).unwrap();
        if hard {
            std::fs::hard_link(&victim, out.join(name)).unwrap();
        } else {
            std::os::unix::fs::symlink(&victim, out.join(name)).unwrap();
        }
        let mut p = Processes::default();
        p.spawn(
            "launch",
            &mut launch(&[
                "--domain",
                &domain,
                "--lockstep",
                "--duration",
                "0.2",
                "--out",
                out.to_str().unwrap(),
            ]),
        );
        let o = p.output("launch", LAUNCH_TIMEOUT);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("{name} is a link")),
            "{}",
            stderr(&o)
        );
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "PRECIOUS\n");
        assert_nothing_left(&domain);
    }
}

/// A relative `--out` that begins with `-` is a directory like any other: it reaches the
/// monitor as the value of `--out`, not as a flag of its own.
#[test]
fn an_out_directory_named_like_a_flag_is_flown_into() {
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("dashout");
    let mut p = Processes::default();
    let mut command = launch(&[
        "--domain",
        &domain,
        "--lockstep",
        "--duration",
        "0.2",
        "--out=-run",
    ]);
    command.current_dir(dir.path());
    p.spawn("launch", &mut command);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&dir.path().join("-run"))["verdict"], "clean");
    assert_nothing_left(&domain);
}

#[test]
fn an_out_directory_holding_an_earlier_flight_is_refused() {
    // Its summary would be printed as this flight's, and the monitor and the processes would
    // write beside (or over) the earlier ones' files.
    let dir = tempfile::tempdir().unwrap();
    let domain = unique_domain("reusedout");
    let mut p = Processes::default();
    for earlier in ["summary.json", "controller.log", "samples.csv"] {
        let out = dir.path().join(earlier);
        std::fs::create_dir(&out).unwrap();
        if earlier == "samples.csv" {
            // A link to nothing: the monitor would write through it, outside --out.
            std::os::unix::fs::symlink(dir.path().join("elsewhere.csv"), out.join(earlier))
                .unwrap();
        } else {
            std::fs::write(out.join(earlier), "{}").unwrap();
        }
        let mut c = launch(&["--domain", &domain, "--out", out.to_str().unwrap()]);
        p.spawn(earlier, &mut c);
        let o = p.output(earlier, LAUNCH_TIMEOUT);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("holds an earlier flight") && stderr(&o).contains(earlier),
            "{}",
            stderr(&o)
        );
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            1,
            "nothing written"
        );
    }
    assert_nothing_left(&domain);
}

#[test]
fn an_out_directory_another_launch_is_writing_into_is_refused() {
    // Two launches on two domains, one --out: the second would write over the first's logs and
    // print its summary as its own. The kernel's lock on the directory decides; here the test
    // holds it, as a first launch would.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shared");
    std::fs::create_dir(&out).unwrap();
    let held = std::fs::File::open(&out).unwrap();
    rustix::fs::flock(&held, rustix::fs::FlockOperation::NonBlockingLockExclusive).unwrap();
    let domain = unique_domain("takenout");
    let mut p = Processes::default();
    let mut c = launch(&["--domain", &domain, "--out", out.to_str().unwrap()]);
    p.spawn("launch", &mut c);
    let o = p.output("launch", LAUNCH_TIMEOUT);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("another launch is writing into it"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        0,
        "nothing written"
    );
    drop(held);
    assert_nothing_left(&domain);
}
