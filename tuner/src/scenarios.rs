//! What a fitness evaluation flies: one scenario, a named set, or seeded Monte-Carlo draws, and
//! how their objectives combine (mean or worst case).
//!
//! A set travels to worker processes as its text form ([`ScenarioSet::spec`]), short enough for
//! the job sample; every process rebuilds the very same scenarios from it (the Monte-Carlo draws
//! from the distribution, the seed and the count), so the fitness is the same number everywhere.
//!
//! ```text
//! [worst:]nominal,mass,disturbance            built-in names or absolute paths, comma-separated
//! [worst:]monte-carlo:<count>:<seed>:<dist>   <dist>: `monte-carlo` (shipped) or an absolute path
//! ```

use std::fmt;

use scenario::{ConfigError, MonteCarlo, Scenario, Stream};
use serde::Serialize;

/// How the objectives of a set's episodes make one fitness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// The mean over the episodes (the default, argued in `docs/tuning.md`).
    Mean,
    /// The largest of them.
    Worst,
}

/// Where a set's scenarios come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Built-in names or paths.
    Listed(Vec<String>),
    /// Draws `0..count` of the tuning stream of `distribution` for `seed`.
    MonteCarlo {
        count: u32,
        seed: u64,
        distribution: String,
    },
}

/// The scenarios one fitness evaluation flies, and how their objectives combine.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSet {
    pub source: Source,
    pub aggregate: Aggregate,
    pub scenarios: Vec<Scenario>,
}

const MONTE_CARLO: &str = "monte-carlo:";
const WORST: &str = "worst:";

fn invalid(field: &str, reason: String) -> ConfigError {
    ConfigError::Invalid {
        origin: "scenario set".into(),
        field: field.into(),
        reason,
    }
}

impl ScenarioSet {
    /// Built-in names or scenario files.
    pub fn listed(names: &[String], aggregate: Aggregate) -> Result<ScenarioSet, ConfigError> {
        if names.is_empty() || names.iter().any(|n| n.trim().is_empty()) {
            return Err(invalid(
                "--scenario",
                format!("must name at least one scenario, got `{}`", names.join(",")),
            ));
        }
        let scenarios = names
            .iter()
            .map(|n| Scenario::load(n))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ScenarioSet {
            source: Source::Listed(names.to_vec()),
            aggregate,
            scenarios,
        })
    }

    /// One scenario, already loaded (`name` is how a worker loads it again).
    pub fn single(name: &str, scenario: Scenario) -> ScenarioSet {
        ScenarioSet {
            source: Source::Listed(vec![name.to_string()]),
            aggregate: Aggregate::Mean,
            scenarios: vec![scenario],
        }
    }

    /// `count` draws of `distribution` (`monte-carlo` or a path) for `seed`.
    pub fn monte_carlo(
        distribution: &str,
        count: u32,
        seed: u64,
        aggregate: Aggregate,
    ) -> Result<ScenarioSet, ConfigError> {
        if count == 0 {
            return Err(invalid("--monte-carlo", "must be at least 1, got 0".into()));
        }
        let mc = MonteCarlo::load(distribution)?;
        Ok(ScenarioSet {
            source: Source::MonteCarlo {
                count,
                seed,
                distribution: distribution.to_string(),
            },
            aggregate,
            scenarios: mc.draws(seed, Stream::Tuning, count),
        })
    }

    /// The set's text form, which [`ScenarioSet::parse`] reads back.
    pub fn spec(&self) -> String {
        let prefix = match self.aggregate {
            Aggregate::Mean => "",
            Aggregate::Worst => WORST,
        };
        match &self.source {
            Source::Listed(names) => format!("{prefix}{}", names.join(",")),
            Source::MonteCarlo {
                count,
                seed,
                distribution,
            } => format!("{prefix}{MONTE_CARLO}{count}:{seed}:{distribution}"),
        }
    }

    /// Reads a [`ScenarioSet::spec`] and loads (or draws) its scenarios.
    pub fn parse(spec: &str) -> Result<ScenarioSet, ConfigError> {
        let (aggregate, rest) = match spec.strip_prefix(WORST) {
            Some(rest) => (Aggregate::Worst, rest),
            None => (Aggregate::Mean, spec),
        };
        if let Some(mc) = rest.strip_prefix(MONTE_CARLO) {
            let mut parts = mc.splitn(3, ':');
            let (count, seed, distribution) = (parts.next(), parts.next(), parts.next());
            let bad = || invalid("scenario", format!("malformed Monte-Carlo set `{spec}`"));
            let count = count.and_then(|c| c.parse().ok()).ok_or_else(bad)?;
            let seed = seed.and_then(|s| s.parse().ok()).ok_or_else(bad)?;
            return ScenarioSet::monte_carlo(distribution.ok_or_else(bad)?, count, seed, aggregate);
        }
        let names: Vec<String> = rest.split(',').map(str::to_string).collect();
        ScenarioSet::listed(&names, aggregate)
    }

    /// The only scenario, if the set has one.
    pub fn only(&self) -> Option<&Scenario> {
        match self.scenarios.as_slice() {
            [one] => Some(one),
            _ => None,
        }
    }

    /// Combines one objective per scenario, in the set's order.
    pub fn combine(&self, objectives: impl Iterator<Item = f64>) -> f64 {
        match self.aggregate {
            Aggregate::Mean => {
                let (sum, n) = objectives.fold((0.0, 0usize), |(s, n), o| (s + o, n + 1));
                sum / n.max(1) as f64
            }
            Aggregate::Worst => objectives.fold(f64::MIN, f64::max),
        }
    }
}

impl fmt::Display for ScenarioSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let how = match (self.aggregate, self.scenarios.len()) {
            (_, 1) => "",
            (Aggregate::Mean, _) => "mean over ",
            (Aggregate::Worst, _) => "worst of ",
        };
        match &self.source {
            Source::Listed(_) => {
                let names: Vec<&str> = self.scenarios.iter().map(|s| s.name.as_str()).collect();
                write!(f, "{how}{}", names.join(", "))
            }
            Source::MonteCarlo { count, seed, .. } => {
                write!(f, "{how}{count} Monte-Carlo draws (seed {seed})")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_read_back_to_the_same_scenarios() {
        for spec in [
            "nominal",
            "nominal,mass,disturbance",
            "worst:mass,disturbance",
            "monte-carlo:5:3:monte-carlo",
            "worst:monte-carlo:2:9:monte-carlo",
        ] {
            let set = ScenarioSet::parse(spec).unwrap();
            assert_eq!(set.spec(), spec);
            assert_eq!(ScenarioSet::parse(&set.spec()).unwrap(), set);
        }
        let set = ScenarioSet::parse("monte-carlo:5:3:monte-carlo").unwrap();
        assert_eq!(set.scenarios.len(), 5);
        assert_eq!(
            set.scenarios[4],
            MonteCarlo::shipped().draw(3, Stream::Tuning, 4)
        );
    }

    #[test]
    fn bad_sets_name_what_is_wrong() {
        let err = ScenarioSet::parse("nominal,windy").unwrap_err();
        assert!(err.to_string().contains("windy"), "{err}");
        let err = ScenarioSet::parse("nominal,").unwrap_err();
        assert_eq!(err.field(), Some("--scenario"));
        let err = ScenarioSet::parse("monte-carlo:0:1:monte-carlo").unwrap_err();
        assert_eq!(err.field(), Some("--monte-carlo"));
        assert!(ScenarioSet::parse("monte-carlo:x:1:monte-carlo").is_err());
    }

    #[test]
    fn mean_and_worst() {
        let mut set = ScenarioSet::parse("nominal,mass").unwrap();
        assert_eq!(set.combine([1.0, 3.0].into_iter()), 2.0);
        set.aggregate = Aggregate::Worst;
        assert_eq!(set.combine([1.0, 3.0].into_iter()), 3.0);
    }
}
