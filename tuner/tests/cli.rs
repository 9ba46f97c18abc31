//! The `tuner` binary as a user runs it: real files out, exit code 2 and the field named on bad
//! input.

use std::path::Path;
use std::process::{Command, Output};

fn tuner(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tuner"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("tuner runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn evaluate_writes_csv_plots_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = tuner(
        &[
            "evaluate",
            "--controller",
            "astsmc",
            "--scenario",
            "mass",
            "--record",
            "both",
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("ASTSMC on mass: completed"), "{stdout}");

    let csv = std::fs::read_to_string(out.join("astsmc-mass.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<_> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "t_s");
    assert!(header.contains(&"alpha_q1") && header.contains(&"u1_n"));
    let rows: Vec<_> = lines.collect();
    assert_eq!(rows.len(), 5000);
    assert!(rows.iter().all(|r| r.split(',').count() == header.len()));
    let last_t: f64 = rows[4999].split(',').next().unwrap().parse().unwrap();
    assert!((last_t - 9.998).abs() < 1e-9);

    for stem in ["tracking", "inputs", "adaptive"] {
        let png = std::fs::read(out.join(format!("astsmc-mass-{stem}.png"))).unwrap();
        assert_eq!(&png[..4], b"\x89PNG", "{stem}");
        let svg = std::fs::read_to_string(out.join(format!("astsmc-mass-{stem}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{stem}"
        );
    }
    let figures: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("astsmc-mass-figures.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(figures["outcome"], "completed");
    assert!(figures["itae_position_total"].as_f64().unwrap() > 0.0);
    // The gains used are written back and load again.
    let gains = std::fs::read_to_string(out.join("astsmc-mass-gains.toml")).unwrap();
    controller::Gains::from_toml(&gains, "written").unwrap();
}

#[test]
fn evaluate_defaults_to_a_timestamped_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let o = tuner(&["evaluate", "--controller", "pid"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let latest = dir.path().join("runs/latest");
    // MCAP is the default flight log; the CSV only when asked for.
    assert!(latest.join("pid-nominal.mcap").exists());
    assert!(!latest.join("pid-nominal.csv").exists());
    assert!(latest.join("pid-nominal-tracking.png").exists());
    assert!(
        !latest.join("pid-nominal-adaptive.png").exists(),
        "PID has no adaptive gains"
    );
}

#[test]
fn compare_writes_our_table_beside_the_papers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let o = tuner(&["compare", "--out", out.to_str().unwrap()], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    // The paper's Table VII BSMC y value and Table VIII PID U2 value sit in the table.
    assert!(md.contains("| 26.14 |") && md.contains("| 2.1 |"), "{md}");
    for scenario in scenario::BUILTIN_NAMES {
        assert!(md.contains(&format!("| {scenario} | ITAE x [m s²] |")));
        assert!(out.join(format!("{scenario}-tracking.png")).exists());
        assert!(out.join(format!("{scenario}-inputs.svg")).exists());
    }
    // docs/model.md quotes the table of which vehicle Table VII was flown on: it is this run's.
    let docs =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/model.md")).unwrap();
    let quoted: Vec<&str> = docs
        .lines()
        .skip_while(|l| !l.starts_with("| ASTSMC figure | Table VII |"))
        .take_while(|l| l.starts_with('|'))
        .collect();
    assert_eq!(
        quoted.len(),
        5,
        "header, rule and three rows in docs/model.md"
    );
    for row in quoted {
        assert!(
            md.contains(row),
            "docs/model.md quotes `{row}`, not in:\n{md}"
        );
    }
    // Every episode completes: the three controllers on each built-in scenario. The outcome row
    // is `| scenario | outcome | ASTSMC | paper | BSMC | paper | PID | paper |`.
    let outcomes: Vec<&str> = md.lines().filter(|l| l.contains("| outcome |")).collect();
    assert_eq!(outcomes.len(), scenario::BUILTIN_NAMES.len(), "{md}");
    for line in outcomes {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for ours in [3, 5, 7] {
            assert_eq!(cells[ours], "completed", "{line}");
        }
    }
}

#[test]
fn unknown_controller_and_scenario_exit_2_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let o = tuner(&["evaluate", "--controller", "lqr"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--controller") && stderr(&o).contains("lqr"),
        "{}",
        stderr(&o)
    );

    let o = tuner(&["evaluate", "--scenario", "windy"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unknown scenario `windy`"),
        "{}",
        stderr(&o)
    );
    assert!(
        !dir.path().join("runs").exists(),
        "nothing is written for bad input"
    );
}

#[test]
fn bad_scenario_files_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let nominal = scenario::Scenario::builtin("nominal").unwrap().to_toml();
    let cases = [
        (
            nominal.replace("arm_m = 0.24", "arm_m = -0.24"),
            "vehicle.arm_m",
        ),
        (
            nominal.replace(
                "mass_kg = 1.0\ngravity",
                "mass_kg = 1.0\nmas = 1.0\ngravity",
            ),
            "unknown field `mas`",
        ),
        (
            nominal.replace("dt_s = 0.002\n", ""),
            "missing field `dt_s`",
        ),
        (
            nominal.replace("arm_m = 0.24", "arm_m = inf"),
            "vehicle.arm_m",
        ),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        assert_ne!(text, &nominal, "case {i} must change the file");
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let o = tuner(
            &["evaluate", "--scenario", path.to_str().unwrap()],
            dir.path(),
        );
        assert_eq!(o.status.code(), Some(2), "case {i}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "case {i}: {}", stderr(&o));
    }
}

#[test]
fn bad_gains_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let gains = controller::Gains::load(controller::ControllerKind::Pid, None)
        .unwrap()
        .to_toml();
    let bad = gains
        .replacen("kd = [", "kd = [-6.0, ", 1)
        .replacen("-6.0, 6.0, ", "-6.0, ", 1);
    let path = dir.path().join("gains.toml");
    std::fs::write(&path, &bad).unwrap();
    let o = tuner(
        &[
            "evaluate",
            "--controller",
            "pid",
            "--gains",
            path.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("position.kd[0]"), "{}", stderr(&o));

    let o = tuner(
        &[
            "evaluate",
            "--controller",
            "astsmc",
            "--gains",
            path.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("field `controller`") || stderr(&o).contains("position.kd[0]"),
        "{}",
        stderr(&o)
    );

    let o = tuner(
        &["evaluate", "--controller", "bsmc", "--gains", "paper"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("ASTSMC only"), "{}", stderr(&o));
}

/// The result of a `tuner pso` run: its `pso.json` without the wall time and the evaluator.
fn pso_result(dir: &Path) -> (serde_json::Value, String) {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pso.json")).unwrap()).unwrap();
    let convergence = std::fs::read_to_string(dir.join("convergence.csv")).unwrap();
    (json["result"].clone(), convergence)
}

/// A set of scenarios and Monte-Carlo draws give the same tuning on threads and on worker
/// processes, bit for bit: the workers rebuild the set (and draw the scenarios again) from the
/// job's text.
#[test]
fn scenario_sets_and_draws_tune_the_same_on_workers_as_on_threads() {
    let dir = tempfile::tempdir().unwrap();
    for (i, set) in [
        ["--scenario", "nominal,mass-inertial"],
        ["--monte-carlo", "3"],
    ]
    .iter()
    .enumerate()
    {
        let mut results = Vec::new();
        for workers in ["0", "2"] {
            let out = dir.path().join(format!("set-{i}-{workers}"));
            let mut args = vec![
                "pso",
                "--target",
                "position",
                "--particles",
                "3",
                "--iterations",
                "2",
                "--aggregate",
                "worst",
                "--workers",
                workers,
                "--out",
                out.to_str().unwrap(),
            ];
            args.extend(set);
            let o = tuner(&args, dir.path());
            assert!(
                o.status.success(),
                "{set:?} on {workers} workers: {}",
                stderr(&o)
            );
            results.push(pso_result(&out));
        }
        assert_eq!(results[0], results[1], "{set:?}");
        assert!(
            results[0].0["evaluations"].as_u64() == Some(6),
            "{:?}",
            results[0].0
        );
    }
}

#[test]
fn bad_scenario_sets_and_distributions_exit_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("mc.toml");
    let shipped = include_str!("../../scenarios/monte-carlo.toml");
    std::fs::write(
        &bad,
        shipped.replace("mass_scale = [0.8, 1.5]", "mass_scale = [0.8, 1e9]"),
    )
    .unwrap();
    for (args, needle) in [
        (vec!["--scenario", "nominal,windy"], "windy"),
        (vec!["--scenario", "nominal,"], "--scenario"),
        (vec!["--monte-carlo", "0"], "--monte-carlo"),
        (
            vec![
                "--monte-carlo",
                "2",
                "--distribution",
                bad.to_str().unwrap(),
            ],
            "mass_scale[1]",
        ),
    ] {
        let mut full = vec!["pso", "--particles", "1", "--iterations", "1"];
        full.extend(&args);
        let o = tuner(&full, dir.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}

/// Every worker the tuner starts takes part, up to the most the bus admits
/// (`bus::MAX_WORKERS`); more is refused before any process starts. (Before, the topics admitted
/// two answering workers: a third failed on its own and the run went on without it, exit 0.)
#[test]
fn every_worker_started_evaluates_and_too_many_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("many");
    let args = format!(
        "pso --particles 12 --iterations 2 --workers {} --out {}",
        bus::MAX_WORKERS,
        out.display()
    );
    let o = tuner(&args.split(' ').collect::<Vec<_>>(), dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let serving: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("worker-") && l.ends_with("candidates evaluated"))
        .collect();
    assert_eq!(serving.len(), bus::MAX_WORKERS, "{err}");
    for line in serving {
        let n: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!(n > 0, "{line}");
    }
    assert!(!err.contains("sent again"), "{err}");

    let too_many = (bus::MAX_WORKERS + 1).to_string();
    let o = tuner(&["pso", "--workers", &too_many], dir.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--workers"), "{}", stderr(&o));
    assert!(!dir.path().join("runs").exists(), "nothing written");
}
