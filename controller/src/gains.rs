//! Controller gains: loaded from TOML, validated, with the built-in sets in `gains/`.

use std::path::Path;

use scenario::{Check, ConfigError, Range, Validate, parse_validated};
use serde::{Deserialize, Serialize};

use crate::{AdaptationLaw, ControllerKind};

/// Largest magnitude accepted for any gain: beyond it a gain is a typo, not a design.
pub const GAIN_MAX: f64 = 1e4;
/// Smallest `c` accepted: the surfaces divide by it.
pub const C_MIN: f64 = 1e-3;

// The accepted range of every gains field, in one place (`docs/model.md`, "Accepted ranges").
// Gains are design numbers without a physical extreme of their own; past 1e4 they are typos.

/// Every gain of every controller: `λ`, `α(0)`, `β(0)`, PID `kp ki kd`, BSMC `c1 k1 k2`.
pub const GAIN: Range = Range::closed(0.0, GAIN_MAX, "");
/// The ASTSMC surfaces' `c`: the surfaces divide by it.
pub const SURFACE_C: Range = Range::closed(C_MIN, GAIN_MAX, "");
/// Each parameter of the ASTSMC's adaptation law (`ω`, `α_m`, `η`, `γ`, `μ`).
pub const ADAPTATION: Range = Range::closed(0.0, GAIN_MAX, "");
/// The PID's anti-windup clamp on the integral of the position error.
pub const INTEGRAL_LIMIT_M_S: Range = Range::closed(0.0, GAIN_MAX, "m s");
/// The largest tilt the position loop may ask for: from nearly level to nearly sideways.
pub const MAX_TILT_DEG: Range = Range::closed(1.0, 89.0, "°");

const ASTSMC_TOML: &str = include_str!("../../gains/astsmc.toml");
const ASTSMC_PAPER_TOML: &str = include_str!("../../gains/astsmc-paper.toml");
const PID_TOML: &str = include_str!("../../gains/pid.toml");
const BSMC_TOML: &str = include_str!("../../gains/bsmc.toml");

/// Limits shared by all controllers' position loops.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// The largest tilt of the thrust from vertical the position loop may ask for.
    pub max_tilt_deg: f64,
}

impl Limits {
    /// `tan(max_tilt)`, the form [`crate::thrust_and_attitude`] takes.
    pub fn max_tilt_tan(&self) -> f64 {
        self.max_tilt_deg.to_radians().tan()
    }
}

/// One sliding surface `σ = λ e + c ė` per axis, with its super-twisting gains.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceGains {
    pub lambda: [f64; 3],
    pub c: [f64; 3],
    /// `α(0)`, the paper's `a`.
    pub alpha: [f64; 3],
    /// `β(0)` of `v̇ = -β sign σ`: half the paper's `β`.
    pub beta: [f64; 3],
}

/// The ASTSMC's gains: position (world x, y, z) and attitude (q1, q2, q3) surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AstsmcGains {
    pub position: SurfaceGains,
    pub attitude: SurfaceGains,
    pub adaptation: AdaptationLaw,
    pub limits: Limits,
}

/// Position PID gains (world axes), in accelerations per metre, per metre-second, per m/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidPosition {
    pub kp: [f64; 3],
    pub ki: [f64; 3],
    pub kd: [f64; 3],
    /// Anti-windup: the integral of the position error is clamped to this, m s.
    pub integral_limit_m_s: [f64; 3],
}

/// Attitude PD gains (body axes), as angular accelerations per rad and per rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdAttitude {
    pub kp: [f64; 3],
    pub kd: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    pub position: PidPosition,
    pub attitude: PdAttitude,
    pub limits: Limits,
}

/// Backstepping gains for three channels: `c1` shapes the virtual rate, `k1` is the switching
/// gain, `k2` the proportional reaching gain.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BacksteppingAxes {
    pub c1: [f64; 3],
    pub k1: [f64; 3],
    pub k2: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BsmcGains {
    /// World x, y, z.
    pub position: BacksteppingAxes,
    /// Roll, pitch, yaw.
    pub attitude: BacksteppingAxes,
    pub limits: Limits,
}

/// The gains of any controller. A gains file holds one top-level table named after its
/// controller (`[astsmc.position]`, `[pid.attitude]`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Gains {
    Astsmc(AstsmcGains),
    Pid(PidGains),
    Bsmc(BsmcGains),
}

impl Gains {
    /// The gains `spec` names for `kind`: `None` or `"default"` for the shipped defaults,
    /// `"paper"` for the paper's Tables III-V (ASTSMC only), otherwise a path to a TOML file,
    /// which must be for `kind`.
    pub fn load(kind: ControllerKind, spec: Option<&str>) -> Result<Gains, ConfigError> {
        let builtin =
            |text: &str, name: &str| Gains::from_toml(text, &format!("built-in gains `{name}`"));
        let gains = match (kind, spec) {
            (ControllerKind::Astsmc, None | Some("default")) => builtin(ASTSMC_TOML, "astsmc")?,
            (ControllerKind::Astsmc, Some("paper")) => builtin(ASTSMC_PAPER_TOML, "paper")?,
            (ControllerKind::Pid, None | Some("default")) => builtin(PID_TOML, "pid")?,
            (ControllerKind::Bsmc, None | Some("default")) => builtin(BSMC_TOML, "bsmc")?,
            (_, Some("paper")) => {
                return Err(ConfigError::UnknownName {
                    kind: "gains",
                    name: "paper".into(),
                    expected: format!(
                        "default (the paper publishes gains for the ASTSMC only, not for {kind})"
                    ),
                });
            }
            (_, Some(path)) => {
                let text = scenario::read_config_file(Path::new(path))?;
                Gains::from_toml(&text, path)?
            }
        };
        if gains.kind() != kind {
            return Err(ConfigError::Invalid {
                origin: spec.unwrap_or("default").to_string(),
                field: gains.kind().to_string(),
                reason: format!(
                    "holds {} gains but the controller is `{kind}`",
                    gains.kind()
                ),
            });
        }
        Ok(gains)
    }

    pub fn from_toml(text: &str, origin: &str) -> Result<Gains, ConfigError> {
        parse_validated(text, origin)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("gains always serialise")
    }

    pub fn kind(&self) -> ControllerKind {
        match self {
            Gains::Astsmc(_) => ControllerKind::Astsmc,
            Gains::Pid(_) => ControllerKind::Pid,
            Gains::Bsmc(_) => ControllerKind::Bsmc,
        }
    }

    /// Validates gains that did not come from a file (e.g. received over the bus).
    pub fn check(&self, origin: &str) -> Result<(), ConfigError> {
        self.validate(&mut Check::new(origin))
    }

    /// Visits every number of the gains, in one fixed order: the one definition of the flat
    /// layout of [`Gains::to_values`] and [`Gains::from_values`].
    fn for_each_value(&mut self, mut f: impl FnMut(&mut f64)) {
        let mut all = |xs: &mut [f64]| xs.iter_mut().for_each(&mut f);
        match self {
            Gains::Astsmc(g) => {
                for s in [&mut g.position, &mut g.attitude] {
                    all(&mut s.lambda);
                    all(&mut s.c);
                    all(&mut s.alpha);
                    all(&mut s.beta);
                }
                let a = &mut g.adaptation;
                for x in [
                    &mut a.omega,
                    &mut a.alpha_min,
                    &mut a.eta,
                    &mut a.gamma,
                    &mut a.mu,
                ] {
                    all(std::slice::from_mut(x));
                }
                all(std::slice::from_mut(&mut g.limits.max_tilt_deg));
            }
            Gains::Pid(g) => {
                let p = &mut g.position;
                all(&mut p.kp);
                all(&mut p.ki);
                all(&mut p.kd);
                all(&mut p.integral_limit_m_s);
                all(&mut g.attitude.kp);
                all(&mut g.attitude.kd);
                all(std::slice::from_mut(&mut g.limits.max_tilt_deg));
            }
            Gains::Bsmc(g) => {
                for a in [&mut g.position, &mut g.attitude] {
                    all(&mut a.c1);
                    all(&mut a.k1);
                    all(&mut a.k2);
                }
                all(std::slice::from_mut(&mut g.limits.max_tilt_deg));
            }
        }
    }

    /// The gains as a flat list of numbers, for fixed-size bus samples: no parsing and no
    /// allocation on the receiving side. Unused places are 0.
    pub fn to_values(&self) -> [f64; VALUES] {
        let mut v = [0.0; VALUES];
        let mut slots = v.iter_mut();
        let mut gains = *self;
        gains
            .for_each_value(|x| *slots.next().expect("VALUES holds every controller's gains") = *x);
        v
    }

    /// The inverse of [`Gains::to_values`]. The result is not validated; call [`Gains::check`].
    pub fn from_values(kind: ControllerKind, v: &[f64; VALUES]) -> Gains {
        let mut gains = match kind {
            ControllerKind::Astsmc => Gains::Astsmc(AstsmcGains::default()),
            ControllerKind::Pid => Gains::Pid(PidGains::default()),
            ControllerKind::Bsmc => Gains::Bsmc(BsmcGains::default()),
        };
        let mut values = v.iter();
        gains.for_each_value(|x| {
            *x = *values
                .next()
                .expect("VALUES holds every controller's gains")
        });
        gains
    }
}

/// Length of [`Gains::to_values`] (the ASTSMC needs 30).
pub const VALUES: usize = 32;

impl Validate for Gains {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        match self {
            Gains::Astsmc(g) => c.section("astsmc", g),
            Gains::Pid(g) => c.section("pid", g),
            Gains::Bsmc(g) => c.section("bsmc", g),
        }
    }
}

impl Validate for Limits {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.within("max_tilt_deg", self.max_tilt_deg, MAX_TILT_DEG)
    }
}

impl Validate for SurfaceGains {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.each_within("lambda", &self.lambda, GAIN)?;
        c.each_within("c", &self.c, SURFACE_C)?;
        c.each_within("alpha", &self.alpha, GAIN)?;
        c.each_within("beta", &self.beta, GAIN)
    }
}

impl Validate for AdaptationLaw {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.within("omega", self.omega, ADAPTATION)?;
        c.within("alpha_min", self.alpha_min, ADAPTATION)?;
        c.within("eta", self.eta, ADAPTATION)?;
        c.within("gamma", self.gamma, ADAPTATION)?;
        c.within("mu", self.mu, ADAPTATION)
    }
}

impl Validate for AstsmcGains {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.section("position", &self.position)?;
        c.section("attitude", &self.attitude)?;
        c.section("adaptation", &self.adaptation)?;
        c.section("limits", &self.limits)
    }
}

impl Validate for PidPosition {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.each_within("kp", &self.kp, GAIN)?;
        c.each_within("ki", &self.ki, GAIN)?;
        c.each_within("kd", &self.kd, GAIN)?;
        c.each_within(
            "integral_limit_m_s",
            &self.integral_limit_m_s,
            INTEGRAL_LIMIT_M_S,
        )
    }
}

impl Validate for PdAttitude {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.each_within("kp", &self.kp, GAIN)?;
        c.each_within("kd", &self.kd, GAIN)
    }
}

impl Validate for PidGains {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.section("position", &self.position)?;
        c.section("attitude", &self.attitude)?;
        c.section("limits", &self.limits)
    }
}

impl Validate for BacksteppingAxes {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.each_within("c1", &self.c1, GAIN)?;
        c.each_within("k1", &self.k1, GAIN)?;
        c.each_within("k2", &self.k2, GAIN)
    }
}

impl Validate for BsmcGains {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.section("position", &self.position)?;
        c.section("attitude", &self.attitude)?;
        c.section("limits", &self.limits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_sets_load_for_their_controller() {
        for kind in ControllerKind::ALL {
            let g = Gains::load(kind, None).unwrap();
            assert_eq!(g.kind(), kind);
            let back = Gains::from_toml(&g.to_toml(), "round trip").unwrap();
            assert_eq!(g, back);
        }
        let Gains::Astsmc(paper) = Gains::load(ControllerKind::Astsmc, Some("paper")).unwrap()
        else {
            panic!("paper gains are ASTSMC gains");
        };
        // Table V and Table III (β halved for the standard super-twisting form).
        assert_eq!(paper.position.lambda, [80.0; 3]);
        assert_eq!(paper.attitude.c, [0.2351, 68.7297, 32.0515]);
        assert_eq!(paper.attitude.alpha, [43.45, 34.21, 51.46]);
        assert_eq!(paper.attitude.beta, [50.0, 0.0, 0.0213]);
        assert_eq!(paper.adaptation, AdaptationLaw::PAPER);
    }

    #[test]
    fn values_round_trip_for_every_controller() {
        for kind in ControllerKind::ALL {
            for spec in [None, Some("paper")] {
                let Ok(g) = Gains::load(kind, spec) else {
                    continue;
                };
                assert_eq!(
                    Gains::from_values(kind, &g.to_values()),
                    g,
                    "{kind} {spec:?}"
                );
            }
        }
    }

    #[test]
    fn paper_gains_only_exist_for_the_astsmc() {
        let err = Gains::load(ControllerKind::Pid, Some("paper")).unwrap_err();
        assert!(err.to_string().contains("ASTSMC only"), "{err}");
    }

    #[test]
    fn out_of_bound_and_non_finite_gains_are_named() {
        let first = ASTSMC_TOML
            .lines()
            .find(|l| l.starts_with("lambda = ["))
            .unwrap();
        let bad = ASTSMC_TOML.replacen(first, "lambda = [-1.0, 1.0, 1.0]", 1);
        let err = Gains::from_toml(&bad, "bad.toml").unwrap_err();
        assert_eq!(err.field(), Some("astsmc.position.lambda[0]"), "{err}");

        let line = ASTSMC_TOML
            .lines()
            .find(|l| l.starts_with("max_tilt_deg"))
            .unwrap();
        let nan = ASTSMC_TOML.replacen(line, "max_tilt_deg = nan", 1);
        let err = Gains::from_toml(&nan, "nan.toml").unwrap_err();
        assert_eq!(err.field(), Some("astsmc.limits.max_tilt_deg"), "{err}");

        let line = ASTSMC_TOML
            .lines()
            .find(|l| l.starts_with("c = ["))
            .unwrap();
        let zero_c = ASTSMC_TOML.replacen(line, "c = [1.0, 0.0, 1.0]", 1);
        let err = Gains::from_toml(&zero_c, "zero.toml").unwrap_err();
        assert_eq!(err.field(), Some("astsmc.position.c[1]"), "{err}");

        let short = ASTSMC_TOML.replacen(first, "lambda = [1.0, 2.0]", 1);
        let err = Gains::from_toml(&short, "short.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("lambda = [1.0, 2.0]") && err.contains("length 3"),
            "{err}"
        );
    }

    #[test]
    fn wrong_controller_is_named() {
        let dir = std::env::temp_dir().join(format!("quadloop-gains-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("pid.toml");
        std::fs::write(&path, PID_TOML).unwrap();
        let err = Gains::load(ControllerKind::Astsmc, Some(path.to_str().unwrap())).unwrap_err();
        assert_eq!(err.field(), Some("pid"), "{err}");
        assert!(
            err.to_string().contains("the controller is `astsmc`"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_shipped_gains_file_loads() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../gains");
        let mut loaded = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            let origin = path.display().to_string();
            let g = Gains::from_toml(&text, &origin).unwrap_or_else(|e| panic!("{e}"));
            Gains::load(g.kind(), Some(&origin)).unwrap();
            loaded += 1;
        }
        assert_eq!(loaded, 4);
    }

    fn astsmc() -> AstsmcGains {
        match Gains::load(ControllerKind::Astsmc, None).unwrap() {
            Gains::Astsmc(g) => g,
            _ => unreachable!(),
        }
    }

    fn pid() -> PidGains {
        match Gains::load(ControllerKind::Pid, None).unwrap() {
            Gains::Pid(g) => g,
            _ => unreachable!(),
        }
    }

    fn bsmc() -> BsmcGains {
        match Gains::load(ControllerKind::Bsmc, None).unwrap() {
            Gains::Bsmc(g) => g,
            _ => unreachable!(),
        }
    }

    /// A field, its range, and the default gains with that field set to a value.
    type Edit = (&'static str, Range, Box<dyn Fn(f64) -> Gains>);

    fn edits() -> Vec<Edit> {
        vec![
            (
                "astsmc.position.lambda[0]",
                GAIN,
                Box::new(|v| {
                    Gains::Astsmc(AstsmcGains {
                        position: SurfaceGains {
                            lambda: [v, 1.0, 1.0],
                            ..astsmc().position
                        },
                        ..astsmc()
                    })
                }),
            ),
            (
                "astsmc.attitude.c[2]",
                SURFACE_C,
                Box::new(|v| {
                    Gains::Astsmc(AstsmcGains {
                        attitude: SurfaceGains {
                            c: [1.0, 1.0, v],
                            ..astsmc().attitude
                        },
                        ..astsmc()
                    })
                }),
            ),
            (
                "astsmc.attitude.beta[1]",
                GAIN,
                Box::new(|v| {
                    Gains::Astsmc(AstsmcGains {
                        attitude: SurfaceGains {
                            beta: [1.0, v, 1.0],
                            ..astsmc().attitude
                        },
                        ..astsmc()
                    })
                }),
            ),
            (
                "astsmc.adaptation.mu",
                ADAPTATION,
                Box::new(|v| {
                    Gains::Astsmc(AstsmcGains {
                        adaptation: AdaptationLaw {
                            mu: v,
                            ..astsmc().adaptation
                        },
                        ..astsmc()
                    })
                }),
            ),
            (
                "astsmc.limits.max_tilt_deg",
                MAX_TILT_DEG,
                Box::new(|v| {
                    Gains::Astsmc(AstsmcGains {
                        limits: Limits { max_tilt_deg: v },
                        ..astsmc()
                    })
                }),
            ),
            (
                "pid.position.integral_limit_m_s[1]",
                INTEGRAL_LIMIT_M_S,
                Box::new(|v| {
                    Gains::Pid(PidGains {
                        position: PidPosition {
                            integral_limit_m_s: [1.0, v, 1.0],
                            ..pid().position
                        },
                        ..pid()
                    })
                }),
            ),
            (
                "pid.attitude.kd[0]",
                GAIN,
                Box::new(|v| {
                    Gains::Pid(PidGains {
                        attitude: PdAttitude {
                            kd: [v, 1.0, 1.0],
                            ..pid().attitude
                        },
                        ..pid()
                    })
                }),
            ),
            (
                "bsmc.position.k1[2]",
                GAIN,
                Box::new(|v| {
                    Gains::Bsmc(BsmcGains {
                        position: BacksteppingAxes {
                            k1: [1.0, 1.0, v],
                            ..bsmc().position
                        },
                        ..bsmc()
                    })
                }),
            ),
        ]
    }

    #[test]
    fn gains_at_the_edges_of_their_ranges_are_accepted() {
        for (field, range, gains) in edits() {
            for v in [range.min, range.max] {
                gains(v)
                    .check("edge")
                    .unwrap_or_else(|e| panic!("{field} = {v} within {range}: {e}"));
            }
        }
    }

    #[test]
    fn absurd_gains_are_rejected_with_their_field() {
        for (field, range, gains) in edits() {
            for v in [
                range.min.next_down(),
                range.max.next_up(),
                1e300,
                -1e300,
                f64::INFINITY,
                f64::NAN,
            ] {
                let err = gains(v)
                    .check("absurd")
                    .expect_err(&format!("{field} = {v} outside {range}"));
                assert_eq!(err.field(), Some(field), "{v}: {err}");
            }
        }
        // `c` is divided by: a vanishing one is refused too.
        let err = edits()[1].2(1e-300).check("tiny").unwrap_err();
        assert_eq!(err.field(), Some("astsmc.attitude.c[2]"), "{err}");
        assert!(err.to_string().contains("[0.001, 10000]"), "{err}");
    }

    #[test]
    fn unknown_field_is_named() {
        let text = PID_TOML.replacen("kp = ", "kq = 1\nkp = ", 1);
        let err = Gains::from_toml(&text, "typo.toml").unwrap_err();
        assert!(err.to_string().contains("unknown field `kq`"), "{err}");
    }
}
