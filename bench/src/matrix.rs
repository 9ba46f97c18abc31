//! The settings a pipeline flight can be flown under, and the sets of them a benchmark flies.

use bus::WaitStrategy;
use serde::Serialize;

/// How plant and controller are scheduled in a case (the monitor stays SCHED_OTHER).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// No `--rt-priority`: the processes' default, SCHED_FIFO at `rt::LOOP_PRIORITY` where
    /// permitted (memory locked), SCHED_OTHER where not.
    Auto,
    /// `--rt-priority 0`: SCHED_OTHER, the default before SCHED_FIFO became one.
    Other,
}

impl Policy {
    fn name(self) -> &'static str {
        match self {
            Policy::Auto => "auto",
            Policy::Other => "other",
        }
    }

    /// The SCHED_FIFO priority this policy gets on this machine (`None`: SCHED_OTHER), which is
    /// also what cyclictest runs at for the floor the case is set against.
    pub fn fifo_priority(self) -> Option<u8> {
        match self {
            Policy::Auto => rt::Scheduling::Auto.resolve(),
            Policy::Other => None,
        }
    }
}
/// Where pinned plant and controller run (the launch script's choice).
pub const PLANT_CPU: usize = 0;
pub const CONTROLLER_CPU: usize = 1;

/// One flight's settings. The launch script's defaults are [`Settings::DEFAULT`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Settings {
    #[serde(serialize_with = "wait_name")]
    pub wait: WaitStrategy,
    /// Plant on CPU 0, controller on CPU 1.
    pub pinned: bool,
    /// Timer slack lowered to 1 ns (the processes' default) rather than kept at 50 µs.
    pub low_timer_slack: bool,
    pub policy: Policy,
    /// stress-ng running beside the flight.
    pub loaded: bool,
    /// Plant and controller hold `/dev/cpu_dma_latency` at 0 (`--no-idle-states`).
    pub no_idle_states: bool,
    /// The plant rehearses each period's round trip before its deadline (the default; off:
    /// `--no-warm-up`).
    pub warm_up: bool,
}

fn wait_name<S: serde::Serializer>(w: &WaitStrategy, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(w.name())
}

impl Settings {
    pub const DEFAULT: Settings = Settings {
        wait: WaitStrategy::Predictive,
        pinned: true,
        low_timer_slack: true,
        policy: Policy::Auto,
        loaded: false,
        no_idle_states: true,
        warm_up: true,
    };

    /// The default settings on a machine `loaded` or not.
    pub fn default_on(loaded: bool) -> Settings {
        Settings {
            loaded,
            ..Settings::DEFAULT
        }
    }

    /// A name that is also the case's directory, e.g. `predictive-pinned-slack1ns-auto-idle`.
    pub fn name(&self) -> String {
        let mut parts = vec![
            self.wait.name(),
            if self.pinned { "pinned" } else { "unpinned" },
            if self.low_timer_slack {
                "slack1ns"
            } else {
                "slack50us"
            },
            self.policy.name(),
            self.machine(),
        ];
        if !self.no_idle_states {
            parts.push("allow-idle-states");
        }
        if !self.warm_up {
            parts.push("no-warm-up");
        }
        parts.join("-")
    }

    pub fn machine(&self) -> &'static str {
        if self.loaded { "loaded" } else { "idle" }
    }

    /// Arguments plant and controller both take for these settings (`scripts/launch.sh` passes
    /// the same).
    pub fn loop_args(&self) -> Vec<String> {
        let mut args = vec!["--wait".to_string(), self.wait.name().to_string()];
        if self.policy == Policy::Other {
            args.extend(["--rt-priority".into(), "0".into()]);
        }
        if !self.low_timer_slack {
            args.push("--keep-timer-slack".into());
        }
        if self.no_idle_states {
            args.push("--no-idle-states".into());
        }
        args
    }

    /// Arguments only the plant takes.
    pub fn plant_args(&self) -> Vec<String> {
        if self.warm_up {
            Vec::new()
        } else {
            vec!["--no-warm-up".into()]
        }
    }

    pub fn cpu(&self, cpu: usize) -> Option<usize> {
        self.pinned.then_some(cpu)
    }
}

/// Every combination of wait strategy, pinning, timer slack, scheduling policy (the default and
/// SCHED_OTHER) and machine state (48), the default settings with idle states allowed, and
/// without the warm-up ping idle and loaded, grouped by machine state.
pub fn full() -> Vec<Settings> {
    let mut all = Vec::new();
    for loaded in [false, true] {
        for wait in [
            WaitStrategy::Predictive,
            WaitStrategy::Event,
            WaitStrategy::Spin,
        ] {
            for pinned in [true, false] {
                for low_timer_slack in [true, false] {
                    for policy in [Policy::Auto, Policy::Other] {
                        let s = Settings {
                            wait,
                            pinned,
                            low_timer_slack,
                            policy,
                            loaded,
                            no_idle_states: true,
                            warm_up: true,
                        };
                        all.push(s);
                        if s == Settings::DEFAULT {
                            all.push(allow_idle_states());
                        }
                        if s == Settings::default_on(loaded) {
                            all.push(no_warm_up(s));
                        }
                    }
                }
            }
        }
    }
    all
}

/// The default settings idle and loaded, each beside SCHED_OTHER (the old default) and without
/// the warm-up ping, with idle states allowed, and the other two wait strategies.
pub fn quick() -> Vec<Settings> {
    let d = Settings::DEFAULT;
    let other = |s: Settings| Settings {
        policy: Policy::Other,
        ..s
    };
    vec![
        d,
        other(d),
        no_warm_up(d),
        allow_idle_states(),
        Settings {
            wait: WaitStrategy::Event,
            ..d
        },
        Settings {
            wait: WaitStrategy::Spin,
            ..d
        },
        Settings::default_on(true),
        other(Settings::default_on(true)),
        no_warm_up(Settings::default_on(true)),
    ]
}

fn no_warm_up(s: Settings) -> Settings {
    Settings {
        warm_up: false,
        ..s
    }
}

fn allow_idle_states() -> Settings {
    Settings {
        no_idle_states: false,
        ..Settings::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_full_matrix_has_every_combination_once_and_the_idle_states_case() {
        let all = full();
        assert_eq!(all.len(), 51);
        let mut names: Vec<String> = all.iter().map(Settings::name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 51);
        assert_eq!(all.iter().filter(|s| !s.no_idle_states).count(), 1);
        assert_eq!(all.iter().filter(|s| !s.warm_up).count(), 2);
        assert!(quick().iter().all(|s| all.contains(s)));
    }

    #[test]
    fn the_default_case_passes_what_the_launch_script_passes() {
        let d = Settings::DEFAULT;
        assert_eq!(d.name(), "predictive-pinned-slack1ns-auto-idle");
        assert_eq!(d.loop_args(), ["--wait", "predictive", "--no-idle-states"]);
        let other = Settings {
            policy: Policy::Other,
            ..d
        };
        assert_eq!(
            other.loop_args(),
            [
                "--wait",
                "predictive",
                "--rt-priority",
                "0",
                "--no-idle-states"
            ]
        );
        assert_eq!(d.cpu(PLANT_CPU), Some(0));
    }
}
