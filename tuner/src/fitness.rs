//! What the PSO minimises: the paper's ITAE objectives over a scenario, as a function of the
//! ASTSMC sliding-surface gains it searches.

use std::str::FromStr;

use controller::gains::{AstsmcGains, C_MIN};
use controller::{ControllerKind, Gains};
use scenario::Scenario;
use serde::Serialize;

use crate::pso::Bounds;
use crate::scenarios::ScenarioSet;
use runner::{EpisodeResult, fly};

/// Which half of the ASTSMC is tuned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// 12 gains: `λ, c, α, β` of the three attitude surfaces; objective eq. 36.
    Attitude,
    /// 2 gains: the position surfaces' `λ` and `c`, shared by x, y, z (Table V has one value of
    /// each for all three); objective eq. 35.
    Position,
}

impl Target {
    pub fn name(self) -> &'static str {
        match self {
            Target::Attitude => "attitude",
            Target::Position => "position",
        }
    }

    pub fn dims(self) -> usize {
        match self {
            Target::Attitude => 12,
            Target::Position => 2,
        }
    }

    /// Names of the searched gains, in vector order.
    pub fn labels(self) -> &'static [&'static str] {
        match self {
            Target::Attitude => &[
                "λ_q1", "λ_q2", "λ_q3", "c_q1", "c_q2", "c_q3", "α_q1", "α_q2", "α_q3", "β_q1",
                "β_q2", "β_q3",
            ],
            Target::Position => &["λ_xyz", "c_xyz"],
        }
    }

    /// The paper's search box, `[0, 100]` per gain, with `c` kept at or above
    /// [`C_MIN`] because the surfaces divide by it.
    pub fn bounds(self) -> Bounds {
        let mut b = Bounds::uniform(self.dims(), 0.0, 100.0);
        let c_dims = match self {
            Target::Attitude => 3..6,
            Target::Position => 1..2,
        };
        for d in c_dims {
            b.low[d] = C_MIN;
        }
        b
    }

    /// The vector of `gains` in this target's layout.
    pub fn vector(self, gains: &AstsmcGains) -> Vec<f64> {
        match self {
            Target::Attitude => {
                let a = &gains.attitude;
                [a.lambda, a.c, a.alpha, a.beta].concat()
            }
            Target::Position => vec![gains.position.lambda[0], gains.position.c[0]],
        }
    }

    /// `base` with the searched gains replaced by `x`.
    pub fn apply(self, base: &AstsmcGains, x: &[f64]) -> AstsmcGains {
        let mut g = *base;
        match self {
            Target::Attitude => {
                let three = |i: usize| [x[i], x[i + 1], x[i + 2]];
                g.attitude.lambda = three(0);
                g.attitude.c = three(3);
                g.attitude.alpha = three(6);
                g.attitude.beta = three(9);
            }
            Target::Position => {
                g.position.lambda = [x[0]; 3];
                g.position.c = [x[1]; 3];
            }
        }
        g
    }

    pub fn to_u32(self) -> u32 {
        match self {
            Target::Attitude => 0,
            Target::Position => 1,
        }
    }

    pub fn from_u32(v: u32) -> Option<Target> {
        match v {
            0 => Some(Target::Attitude),
            1 => Some(Target::Position),
            _ => None,
        }
    }
}

impl FromStr for Target {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "attitude" => Ok(Target::Attitude),
            "position" => Ok(Target::Position),
            _ => Err(format!(
                "unknown target `{s}`; expected attitude or position"
            )),
        }
    }
}

/// The fitness of an episode: the target's ITAE (eq. 35 or 36), plus `effort_weight` times the
/// control effort, the summed total variation of `U1..U4` (the abstract speaks of "combined
/// tracking error and control effort"; the weight is 0 unless asked for). A diverged episode
/// gets the runner's finite penalty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Objective {
    pub target: Target,
    pub effort_weight: f64,
}

impl Objective {
    pub fn of(&self, r: &EpisodeResult) -> f64 {
        let itae = match self.target {
            Target::Attitude => r.itae.attitude_total(),
            Target::Position => r.itae.position_total(),
        };
        let effort: f64 = r.control.channels().iter().map(|c| c.total_variation).sum();
        r.penalised(itae + self.effort_weight * effort)
    }
}

/// Everything needed to score a gain vector: the scenarios, the gains left untouched, the
/// target and the objective. The same value drives the in-process evaluator, the worker
/// processes and the pipeline route, so they all compute the same number.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub scenarios: ScenarioSet,
    pub base: AstsmcGains,
    pub objective: Objective,
}

impl Problem {
    /// A problem on one scenario (the paper's tuning).
    pub fn on(scenario: Scenario, base: AstsmcGains, objective: Objective) -> Problem {
        let name = scenario.name.clone();
        Problem {
            scenarios: ScenarioSet::single(&name, scenario),
            base,
            objective,
        }
    }

    pub fn gains(&self, x: &[f64]) -> Gains {
        Gains::Astsmc(self.objective.target.apply(&self.base, x))
    }

    /// Flies every scenario of the set with `x`, in order, and combines their objectives (the
    /// mean or the worst; a diverged episode brings its penalty in).
    pub fn fitness(&self, x: &[f64]) -> f64 {
        let gains = self.gains(x);
        self.scenarios.combine(
            self.scenarios
                .scenarios
                .iter()
                .map(|s| self.objective.of(&fly(s, &gains, &mut ()))),
        )
    }

    /// Whether `x` diverges on any scenario of the set.
    pub fn diverges(&self, x: &[f64]) -> bool {
        let gains = self.gains(x);
        self.scenarios
            .scenarios
            .iter()
            .any(|s| fly(s, &gains, &mut ()).failed())
    }
}

/// The base gains of a problem must be the ASTSMC's.
pub fn astsmc(gains: &Gains) -> Option<AstsmcGains> {
    match gains {
        Gains::Astsmc(g) => Some(*g),
        _ => None,
    }
}

/// The kind the PSO tunes.
pub const TUNED: ControllerKind = ControllerKind::Astsmc;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_and_apply_are_inverse() {
        let g = astsmc(&Gains::load(TUNED, Some("paper")).unwrap()).expect("ASTSMC gains");
        for t in [Target::Attitude, Target::Position] {
            assert_eq!(t.apply(&g, &t.vector(&g)), g);
            assert_eq!(t.vector(&g).len(), t.dims());
            assert_eq!(t.labels().len(), t.dims());
            assert_eq!(t.bounds().dims(), t.dims());
        }
    }

    #[test]
    fn fitness_is_the_targets_itae() {
        let g = astsmc(&Gains::load(TUNED, None).unwrap()).expect("ASTSMC gains");
        let scenario = Scenario::builtin("nominal").unwrap();
        let r = fly(&scenario, &Gains::Astsmc(g), &mut ());
        for (target, itae) in [
            (Target::Attitude, r.itae.attitude_total()),
            (Target::Position, r.itae.position_total()),
        ] {
            let p = Problem::on(
                scenario.clone(),
                g,
                Objective {
                    target,
                    effort_weight: 0.0,
                },
            );
            assert_eq!(p.fitness(&target.vector(&g)), itae);
        }
    }

    #[test]
    fn targets_round_trip_through_their_names_and_wire_numbers() {
        for (t, name, wire) in [
            (Target::Attitude, "attitude", 0),
            (Target::Position, "position", 1),
        ] {
            assert_eq!((t.name(), t.to_u32()), (name, wire));
            assert_eq!(name.parse::<Target>(), Ok(t));
            assert_eq!(Target::from_u32(wire), Some(t));
        }
        assert_eq!(Target::from_u32(2), None);
        assert!(
            "yaw"
                .parse::<Target>()
                .unwrap_err()
                .contains("unknown target `yaw`")
        );
    }

    #[test]
    fn the_effort_weight_adds_the_inputs_total_variation() {
        let g = astsmc(&Gains::load(TUNED, None).unwrap()).expect("ASTSMC gains");
        let r = fly(
            &Scenario::builtin("nominal").unwrap(),
            &Gains::Astsmc(g),
            &mut (),
        );
        let effort: f64 = r.control.channels().iter().map(|c| c.total_variation).sum();
        assert!(effort > 0.0);
        let of = |effort_weight| {
            Objective {
                target: Target::Attitude,
                effort_weight,
            }
            .of(&r)
        };
        let itae = r.itae.attitude_total();
        assert_eq!(of(0.0), itae);
        assert!((of(0.25) - (itae + 0.25 * effort)).abs() < 1e-12 * (itae + effort));
    }

    #[test]
    fn a_candidate_that_diverges_is_told_from_one_that_flies() {
        let g = astsmc(&Gains::load(TUNED, None).unwrap()).expect("ASTSMC gains");
        let objective = Objective {
            target: Target::Position,
            effort_weight: 0.0,
        };
        let p = Problem::on(Scenario::builtin("nominal").unwrap(), g, objective);
        let x = Target::Position.vector(&g);
        assert!(!p.diverges(&x), "the default gains fly");
        // λ < 0: the surface σ = λ e + c ė = 0 holds e growing as e^{-λ t / c}.
        let unstable = [-x[0], x[1]];
        assert!(p.diverges(&unstable));
    }
}
