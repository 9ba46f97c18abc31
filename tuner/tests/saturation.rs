//! A manoeuvre that saturates the motors: the prioritised allocation with conditional
//! integration against quadloop's previous behaviour (each motor clamped on its own, the
//! integrators running on through the saturation), both measured here.

use controller::{AnyController, ControlInput, Controller, ControllerKind, Gains, ReferencePoint};
use nalgebra::{Vector3, Vector4};
use plant::{Mixer, Plant, State, Wrench, attitude};
use scenario::Scenario;

/// The previous allocation, as the reference: each rotor's Ω² clamped to its range on its own.
fn clamp_each(mixer: &Mixer, max_rad_s: f64, wrench: &Wrench) -> Wrench {
    let sq = mixer.speed_sq(wrench);
    let clamped: Vector4<f64> = sq.map(|w| {
        if w.is_nan() {
            0.0
        } else {
            w.clamp(0.0, max_rad_s * max_rad_s)
        }
    });
    mixer.wrench(&clamped)
}

struct Flight {
    yaw_rad: Vec<f64>,
    position_m: Vec<Vector3<f64>>,
    saturated: usize,
}

/// Flies `reference` from hover at the origin; `allocation_old` flies the per-motor clamp,
/// `integrators_old` runs the controller without its conditional integration.
fn fly(
    kind: ControllerKind,
    allocation_old: bool,
    integrators_old: bool,
    reference: impl Fn(f64) -> ReferencePoint,
    seconds: f64,
) -> Flight {
    let scenario = Scenario::builtin("nominal").unwrap();
    let v = scenario.vehicle;
    let mixer = Mixer::new(&v);
    let gains = Gains::load(kind, None).unwrap();
    let mut controller = AnyController::new(&gains, &v).with_anti_windup(!integrators_old);
    let mut plant = Plant::for_scenario(&scenario);
    let dt = scenario.dt_s;
    let mut f = Flight {
        yaw_rad: vec![],
        position_m: vec![],
        saturated: 0,
    };
    for k in 0..(seconds / dt).round() as usize {
        let t = k as f64 * dt;
        let state: State = *plant.state();
        let r = reference(t);
        let out = controller.update(&ControlInput {
            t_s: t,
            dt_s: dt,
            state: &state,
            reference: &r,
        });
        // The clamped wrench is one the rotors can give, so the plant's allocation passes it on.
        let wrench = if allocation_old {
            clamp_each(&mixer, v.rotor_speed_max_rad_s, &out.wrench)
        } else {
            out.wrench
        };
        f.saturated += usize::from(!mixer.is_feasible(&out.wrench));
        plant.step(t, dt, &wrench);
        let s = plant.state();
        f.yaw_rad.push(attitude::yaw_rad(&s.attitude));
        f.position_m.push(s.position_m);
    }
    f
}

/// At 0.5 s the reference jumps from hover at the origin to 3 m along x with a 2 rad yaw: the
/// attitude loop asks for far more torque than the rotors give (yaw above all: about 0.2 N m
/// at hover thrust) for the better part of a second.
fn jump(t_s: f64) -> ReferencePoint {
    let after = t_s >= 0.5;
    ReferencePoint {
        position_m: Vector3::new(if after { 3.0 } else { 0.0 }, 0.0, 0.0),
        yaw_rad: if after { 2.0 } else { 0.0 },
        ..Default::default()
    }
}

const X_M: f64 = 3.0;
const YAW_RAD: f64 = 2.0;
const SECONDS: f64 = 8.0;

#[derive(Debug)]
struct Figures {
    saturated_periods: usize,
    x_overshoot_m: f64,
    yaw_overshoot_rad: f64,
    /// The last time x is more than 5 cm from 3 m (the return).
    x_settled_s: f64,
    /// The last time the yaw is more than 0.02 rad from 2 rad.
    yaw_settled_s: f64,
}

fn figures(kind: ControllerKind, allocation_old: bool, integrators_old: bool) -> Figures {
    let f = fly(kind, allocation_old, integrators_old, jump, SECONDS);
    let dt = 0.002;
    let last_out = |out: &dyn Fn(usize) -> bool| {
        (0..f.yaw_rad.len())
            .rev()
            .find(|&k| out(k))
            .map_or(0.0, |k| (k + 1) as f64 * dt)
    };
    Figures {
        saturated_periods: f.saturated,
        x_overshoot_m: f.position_m.iter().map(|p| p.x - X_M).fold(0.0, f64::max),
        yaw_overshoot_rad: f.yaw_rad.iter().map(|y| y - YAW_RAD).fold(0.0, f64::max),
        x_settled_s: last_out(&|k| (f.position_m[k].x - X_M).abs() > 0.05),
        yaw_settled_s: last_out(&|k| (f.yaw_rad[k] - YAW_RAD).abs() > 0.02),
    }
}

/// Measured (debug or release alike, the loop is deterministic):
///
/// | controller | behaviour | saturated periods | x overshoot | yaw overshoot | x within 5 cm after | yaw within 0.02 rad after |
/// |---|---|---:|---:|---:|---:|---:|
/// | ASTSMC | clamp each motor, integrators run | 504 | 0.186 m | 0.294 rad | 4.69 s | 2.10 s |
/// | ASTSMC | desaturation, integrators run | 416 | 0.062 m | 0.018 rad | 3.19 s | 2.21 s |
/// | ASTSMC | desaturation + conditional integration | 369 | 0.011 m | 0.021 rad | 2.49 s | 1.66 s |
/// | PID | clamp each motor, integral runs | 992 | 1.77 m | 0.483 rad | not in 8 s | 3.06 s |
/// | PID | desaturation, integral runs | 464 | 0.754 m | 0.193 rad | 6.43 s | 1.12 s |
/// | PID | desaturation + conditional integration | 406 | 0.111 m | 0.139 rad | 2.30 s | 1.09 s |
///
/// The bounds: the new overshoots at most a third of the old, the returns at least 20 % sooner,
/// and the new figures within about 1.5 times what they measure.
#[test]
fn a_saturating_jump_overshoots_less_and_returns_sooner_than_clamping_each_motor() {
    for (kind, bounds) in [
        (ControllerKind::Astsmc, (0.02, 0.035, 3.0, 2.2)),
        (ControllerKind::Pid, (0.17, 0.21, 3.0, 1.6)),
    ] {
        let old = figures(kind, true, true);
        let new = figures(kind, false, false);
        let allocation_only = figures(kind, false, true);
        eprintln!(
            "{kind}: old {old:?}\n        new {new:?}\n        allocation only {allocation_only:?}"
        );
        assert!(
            old.saturated_periods > 300,
            "{kind}: the manoeuvre saturates ({old:?})"
        );
        assert!(
            new.x_overshoot_m < old.x_overshoot_m / 3.0,
            "{kind}: {new:?} vs {old:?}"
        );
        assert!(
            new.yaw_overshoot_rad < old.yaw_overshoot_rad / 2.0,
            "{kind}: {new:?} vs {old:?}"
        );
        assert!(
            new.x_settled_s < 0.8 * old.x_settled_s,
            "{kind}: {new:?} vs {old:?}"
        );
        assert!(
            new.yaw_settled_s < 0.8 * old.yaw_settled_s,
            "{kind}: {new:?} vs {old:?}"
        );
        let (x_m, yaw_rad, x_s, yaw_s) = bounds;
        assert!(
            new.x_overshoot_m < x_m && new.yaw_overshoot_rad < yaw_rad,
            "{kind}: {new:?}"
        );
        assert!(
            new.x_settled_s < x_s && new.yaw_settled_s < yaw_s,
            "{kind}: {new:?}"
        );
    }
}
