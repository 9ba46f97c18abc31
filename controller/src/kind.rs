use std::fmt;
use std::str::FromStr;

use scenario::{ConfigError, VehicleParams};

use crate::{Astsmc, Bsmc, ControlInput, ControlOutput, Controller, Gains, Pid};

/// The controllers quadloop ships.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    Astsmc,
    Pid,
    Bsmc,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 3] = [
        ControllerKind::Astsmc,
        ControllerKind::Bsmc,
        ControllerKind::Pid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Astsmc => "astsmc",
            ControllerKind::Pid => "pid",
            ControllerKind::Bsmc => "bsmc",
        }
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControllerKind {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControllerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| ConfigError::UnknownName {
                kind: "controller",
                name: s.to_string(),
                expected: "astsmc, pid, bsmc".into(),
            })
    }
}

/// Any of the shipped controllers, dispatched without a heap allocation or a vtable.
// A process holds one controller for its lifetime and never moves it in the loop, so the size of
// the largest variant costs nothing; boxing it would add an indirection to every update.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyController {
    Astsmc(Astsmc),
    Pid(Pid),
    Bsmc(Bsmc),
}

impl AnyController {
    /// The controller `gains` are for, designed on the nominal `vehicle`.
    pub fn new(gains: &Gains, vehicle: &VehicleParams) -> AnyController {
        match *gains {
            Gains::Astsmc(g) => AnyController::Astsmc(Astsmc::new(g, vehicle)),
            Gains::Pid(g) => AnyController::Pid(Pid::new(g, vehicle)),
            Gains::Bsmc(g) => AnyController::Bsmc(Bsmc::new(g, vehicle)),
        }
    }

    /// With the conditional integration of the integrators on (the default) or off, for
    /// comparisons with the controllers before it was added. The BSMC has no integrator.
    pub fn with_anti_windup(self, on: bool) -> AnyController {
        match self {
            AnyController::Astsmc(c) => AnyController::Astsmc(c.with_anti_windup(on)),
            AnyController::Pid(c) => AnyController::Pid(c.with_anti_windup(on)),
            AnyController::Bsmc(c) => AnyController::Bsmc(c),
        }
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            AnyController::Astsmc(_) => ControllerKind::Astsmc,
            AnyController::Pid(_) => ControllerKind::Pid,
            AnyController::Bsmc(_) => ControllerKind::Bsmc,
        }
    }
}

impl Controller for AnyController {
    #[inline]
    fn update(&mut self, input: &ControlInput) -> ControlOutput {
        match self {
            AnyController::Astsmc(c) => c.update(input),
            AnyController::Pid(c) => c.update(input),
            AnyController::Bsmc(c) => c.update(input),
        }
    }

    fn reset(&mut self) {
        match self {
            AnyController::Astsmc(c) => c.reset(),
            AnyController::Pid(c) => c.reset(),
            AnyController::Bsmc(c) => c.reset(),
        }
    }
}
