//! A manoeuvre that saturates the motors: the prioritised allocation with conditional
//! integration against quadloop's previous behaviour (each motor clamped on its own, the
//! integrators running on through the saturation), both measured here.

use controller::{
    AnyController, ControlInput, Controller, ControllerKind, Gains, ReferencePoint,
};
use nalgebra::{Vector3, Vector4};
use plant::{Mixer, Plant, State, Wrench, attitude};
use scenario::Scenario;

/// The previous allocation, as the reference: each rotor's Ω² clamped to its range on its own.
fn clamp_each(mixer: &Mixer, max_rad_s: f64, wrench: &Wrench) -> Wrench {
    let sq = mixer.speed_sq(wrench);
    let clamped: Vector4<f64> = sq.map(|w| if w.is_nan() { 0.0 } else { w.clamp(0.0, max_rad_s * max_rad_s) });
    mixer.wrench(&clamped)
}

struct Flight {
    yaw_rad: Vec<f64>,
    position_m: Vec<Vector3<f64>>,
    saturated: usize,
}

fn fly(kind: ControllerKind, old: bool, reference: impl Fn(f64) -> ReferencePoint, seconds: f64) -> Flight {
    let scenario = Scenario::builtin("nominal").unwrap();
    let v = scenario.vehicle;
    let mixer = Mixer::new(&v);
    let gains = Gains::load(kind, None).unwrap();
    let mut controller = AnyController::new(&gains, &v).with_anti_windup(!old);
    let mut plant = Plant::for_scenario(&scenario);
    let dt = scenario.dt_s;
    let mut f = Flight { yaw_rad: vec![], position_m: vec![], saturated: 0 };
    for k in 0..(seconds / dt).round() as usize {
        let t = k as f64 * dt;
        let state: State = *plant.state();
        let r = reference(t);
        let out = controller.update(&ControlInput { t_s: t, dt_s: dt, state: &state, reference: &r });
        let wrench = if old { clamp_each(&mixer, v.rotor_speed_max_rad_s, &out.wrench) } else { out.wrench };
        f.saturated += usize::from(!mixer.is_feasible(&out.wrench));
        plant.step(t, dt, &wrench);
        let s = plant.state();
        f.yaw_rad.push(attitude::yaw_rad(&s.attitude));
        f.position_m.push(s.position_m);
    }
    f
}

#[test]
fn explore() {
    for kind in [ControllerKind::Astsmc, ControllerKind::Pid] {
        for old in [true, false] {
            let f = fly(kind, old, |t| ReferencePoint { yaw_rad: if t >= 0.5 { 2.0 } else { 0.0 }, position_m: if t >= 0.5 { Vector3::new(3.0, 0.0, 0.0) } else { Vector3::zeros() }, ..Default::default() }, 8.0);
            let max_yaw = f.yaw_rad.iter().cloned().fold(f64::MIN, f64::max);
            let max_x = f.position_m.iter().map(|p| p.x).fold(f64::MIN, f64::max);
            let last_out = f.position_m.iter().rposition(|p| (p.x - 3.0).abs() > 0.05).unwrap_or(0) as f64 * 0.002;
            let last_out_yaw = f.yaw_rad.iter().rposition(|y| (y - 2.0).abs() > 0.02).unwrap_or(0) as f64 * 0.002;
            eprintln!("{kind} old={old}: sat {} max yaw {max_yaw:.4} max x {max_x:.4} x settles {last_out:.3} yaw settles {last_out_yaw:.3}, end {:?}", f.saturated, f.position_m.last());
        }
    }
}
