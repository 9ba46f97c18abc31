//! Closed-loop behaviour of the shipped controllers on the paper's scenarios.

use controller::{ControllerKind, Gains};
use runner::{DIVERGENCE_PENALTY, Divergence, Outcome, fly};
use scenario::Scenario;

#[test]
fn astsmc_and_pid_track_the_nominal_helix() {
    let scenario = Scenario::builtin("nominal").unwrap();
    for kind in [ControllerKind::Astsmc, ControllerKind::Pid] {
        let r = fly(&scenario, &Gains::load(kind, None).unwrap(), &mut ());
        assert_eq!(r.outcome, Outcome::Completed, "{kind}");
        assert_eq!(r.steps, 5000);
        assert!(
            r.final_position_error_m < 0.05,
            "{kind}: final error {} m",
            r.final_position_error_m
        );
        assert!(r.itae.position_total().is_finite() && r.itae.attitude_total().is_finite());
    }
}

#[test]
fn every_controller_and_scenario_is_stable_or_reported_failed() {
    for name in scenario::BUILTIN_NAMES {
        let scenario = Scenario::builtin(name).unwrap();
        for kind in ControllerKind::ALL {
            let r = fly(&scenario, &Gains::load(kind, None).unwrap(), &mut ());
            let fitness = r.penalised(r.itae.position_total());
            assert!(fitness.is_finite(), "{kind} on {name}");
            match r.outcome {
                Outcome::Completed => assert!(r.max_position_error_m < runner::FLY_AWAY_M),
                Outcome::Diverged { .. } => assert!(fitness >= DIVERGENCE_PENALTY / 2.0),
            }
            // The shipped defaults all complete the paper's experiments.
            assert_eq!(r.outcome, Outcome::Completed, "{kind} on {name}");
        }
    }
}

/// With the prioritised allocation (roll and pitch first) the paper's gains no longer flip the
/// vehicle as they did when each motor was clamped on its own (2.1 s into the nominal helix),
/// but they still lose to the defaults by orders of magnitude (`docs/model.md`; measured
/// position ITAE 235 against 0.174 on `nominal`, at least 150 times more on every scenario).
#[test]
fn the_papers_gains_lose_the_corrected_model_and_are_reported_not_panicked() {
    let paper = Gains::load(ControllerKind::Astsmc, Some("paper")).unwrap();
    let ours = Gains::load(ControllerKind::Astsmc, None).unwrap();
    for name in scenario::BUILTIN_NAMES {
        let scenario = Scenario::builtin(name).unwrap();
        let (theirs, mine) = (
            fly(&scenario, &paper, &mut ()),
            fly(&scenario, &ours, &mut ()),
        );
        let fitness = |r: &runner::EpisodeResult| r.penalised(r.itae.position_total());
        assert!(fitness(&theirs).is_finite());
        assert!(
            fitness(&theirs) > 100.0 * fitness(&mine),
            "`{name}`: the paper's gains {:?} ({}) against ours ({})",
            theirs.outcome,
            fitness(&theirs),
            fitness(&mine)
        );
    }
}

#[test]
fn diverging_early_costs_more_than_diverging_late() {
    let scenario = Scenario::builtin("nominal").unwrap();
    let mut r = fly(
        &scenario,
        &Gains::load(ControllerKind::Astsmc, None).unwrap(),
        &mut (),
    );
    let completed = r.penalised(r.itae.position_total());
    r.outcome = Outcome::Diverged {
        at_s: 2.0,
        reason: Divergence::Flipped,
    };
    let mut later = r;
    later.outcome = Outcome::Diverged {
        at_s: 9.0,
        reason: Divergence::FlyAway,
    };
    assert!(r.penalised(0.0) > later.penalised(0.0));
    assert!(
        later.penalised(0.0) > 1e3 * completed,
        "a late failure still costs more than any completed run"
    );
}

#[test]
fn a_non_finite_initial_state_is_a_failure_not_a_panic() {
    let mut scenario = Scenario::builtin("nominal").unwrap();
    scenario.initial.position_m = [f64::NAN, 0.0, 0.0];
    for kind in ControllerKind::ALL {
        let r = fly(&scenario, &Gains::load(kind, None).unwrap(), &mut ());
        assert!(
            matches!(
                r.outcome,
                Outcome::Diverged {
                    reason: Divergence::NonFinite,
                    ..
                }
            ),
            "{kind}"
        );
        assert!(r.penalised(r.itae.position_total()).is_finite());
    }
}
