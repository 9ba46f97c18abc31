//! Whole launches disturbed from outside, as issue 10 found them: two launches on one domain, the
//! launcher SIGKILLed or interrupted twice mid-flight, the tuner SIGKILLed under its workers or its
//! pipeline, a launch beside a neighbour domain, a forger on the loop's topics. One trial each of
//! `quadloop-chaos`'s launch faults (`quadloop_tests::chaos`), on a domain of its own.

use quadloop_tests::chaos::{Target, TrialConfig, TrialResult, passing_trial};

/// One trial of `target`, the fault 2 s into a flight of `duration_s`.
fn trial(name: &str, target: Target, duration_s: f64) -> TrialResult {
    // Both launches at once (no stagger): the closest race the lock has to decide.
    passing_trial(name, target, target.name(), |one_kill| TrialConfig {
        duration_s,
        ..one_kill
    })
}

fn figure(r: &TrialResult, name: &str) -> f64 {
    r.figures
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no figure {name} in {:?}", r.figures))
        .1
}

#[test]
fn two_launches_on_one_domain_one_flies_the_other_exits_2_naming_its_pid() {
    let r = trial("doublelaunch", Target::DoubleLaunch, 5.0);
    assert!(
        r.outcome.contains("flew") && r.outcome.contains("refused"),
        "{}",
        r.outcome
    );
    // Refused at once, not after a flight's worth of waiting.
    assert!(figure(&r, "refused_after_ms") < 2000.0, "{:?}", r.figures);
}

#[test]
fn a_sigkilled_launcher_leaves_no_orphans_and_the_next_launch_cleans_the_domain() {
    let r = trial("launcherkill", Target::LauncherKill, 6.0);
    assert!(figure(&r, "orphans_gone_ms") <= 1000.0, "{:?}", r.figures);
}

#[test]
fn two_sigints_30_ms_apart_do_not_cut_the_launchers_teardown_short() {
    trial("twosigints", Target::LauncherInterrupt, 6.0);
}

#[test]
fn a_sigkilled_tuner_takes_both_its_workers_with_it() {
    let r = trial("tunerkill", Target::TunerKill, 5.0);
    assert!(figure(&r, "orphans_gone_ms") <= 1000.0, "{:?}", r.figures);
}

#[test]
fn a_sigkilled_pipeline_tuner_takes_its_plant_and_controller_with_it() {
    let r = trial("pipelinekill", Target::PipelineKill, 5.0);
    assert!(figure(&r, "orphans_gone_ms") <= 1000.0, "{:?}", r.figures);
}

#[test]
fn a_launch_beside_its_neighbour_domain_touches_none_of_its_files_nor_its_flight() {
    let r = trial("neighbour", Target::Neighbour, 8.0);
    assert!(figure(&r, "neighbour_files") > 0.0);
    assert_eq!(figure(&r, "neighbour_files_touched"), 0.0);
}

#[test]
fn a_forged_end_of_run_is_refused_or_the_launch_exits_non_zero() {
    trial("forgedeor", Target::ForgedEndOfRun, 5.0);
}

#[test]
fn a_second_command_publisher_is_refused_or_the_launch_exits_non_zero() {
    trial("secondpub", Target::SecondPublisher, 5.0);
}
