//! The model against closed-form answers: each test would fail on a sign, a missing term or a
//! wrong integrator.

use nalgebra::{UnitQuaternion, Vector3, Vector4};
use plant::{Plant, State, Wrench, attitude};
use scenario::{Disturbance, DragModel, InitialState, TranslationalDrag, VehicleParams};

const DT: f64 = 0.002;

fn vehicle() -> VehicleParams {
    VehicleParams::PAPER
}

fn without_drag(mut v: VehicleParams) -> VehicleParams {
    v.drag.coefficients = [0.0; 3];
    v.rotational_drag_n_m_s = [0.0; 3];
    v
}

fn at_rest() -> State {
    let initial = InitialState {
        position_m: [0.0; 3],
        velocity_m_s: [0.0; 3],
        yaw_rad: 0.0,
    };
    State::from_initial(&initial, 0.0)
}

fn fly(plant: &mut Plant, seconds: f64, command: impl Fn(f64) -> Wrench) {
    let steps = (seconds / DT).round() as u64;
    for k in 0..steps {
        let t = k as f64 * DT;
        plant.step(t, DT, &command(t));
    }
}

#[test]
fn hover_thrust_holds_the_vehicle_still() {
    // The paper's 1 kg, and 1.5 kg: the thrust is divided by the mass, not multiplied.
    for mass_kg in [1.0, 1.5] {
        let v = without_drag(VehicleParams {
            mass_kg,
            ..vehicle()
        });
        let mut plant = Plant::new(&v, Disturbance::None, 1, at_rest());
        let hover = Wrench::new(v.mass_kg * v.gravity_m_s2, Vector3::zeros());
        fly(&mut plant, 10.0, |_| hover);
        let s = plant.state();
        assert!(s.position_m.norm() < 1e-9, "drifted to {:?}", s.position_m);
        assert!(s.velocity_m_s.norm() < 1e-9);
        let hover_speed = Vector4::repeat(v.hover_rotor_speed_rad_s());
        assert!((s.rotor_speed_rad_s - hover_speed).norm() < 1e-9);
    }
}

#[test]
fn motors_off_is_free_fall() {
    let v = without_drag(vehicle());
    let mut plant = Plant::new(&v, Disturbance::None, 1, at_rest());
    fly(&mut plant, 1.0, |_| Wrench::default());
    let z = plant.state().position_m.z;
    let expected = -0.5 * v.gravity_m_s2 * 1.0_f64.powi(2);
    assert!((z - expected).abs() < 1e-9, "z = {z}, expected {expected}");
    assert!(plant.state().position_m.xy().norm() < 1e-12);
}

#[test]
fn quaternion_stays_unit_and_follows_the_exact_rotation() {
    // Spin about the principal z axis: the exact attitude is (cos(rt/2), 0, 0, sin(rt/2)).
    let v = without_drag(vehicle());
    let rate = 5.0;
    let mut state = at_rest();
    state.body_rate_rad_s = Vector3::new(0.0, 0.0, rate);
    let mut plant = Plant::new(&v, Disturbance::None, 1, state);
    fly(&mut plant, 10.0, |_| Wrench::default());
    let q = plant.state().attitude;
    let exact = attitude::from_yaw(rate * 10.0);
    assert!((q.norm() - 1.0).abs() < 1e-12);
    assert!((q - exact).norm() < 1e-8, "{q:?} vs {exact:?}");

    // Tumbling with torques on all axes: the norm must not drift.
    let mut state = at_rest();
    state.body_rate_rad_s = Vector3::new(8.0, -6.0, 12.0);
    let mut plant = Plant::new(&v, Disturbance::None, 1, state);
    fly(&mut plant, 10.0, |t| {
        Wrench::new(
            9.81,
            Vector3::new(0.2 * (7.0 * t).sin(), 0.2 * (5.0 * t).cos(), 0.05),
        )
    });
    assert!((plant.state().attitude.norm() - 1.0).abs() < 1e-12);
    assert!(
        plant.state().body_rate_rad_s.norm() > 1.0,
        "the test must actually spin"
    );
}

fn tilted(roll: f64, pitch: f64) -> State {
    let mut s = at_rest();
    s.attitude = UnitQuaternion::from_euler_angles(roll, pitch, 0.0).into_inner();
    s
}

#[test]
fn sign_conventions() {
    let v = without_drag(vehicle());
    let hover = Wrench::new(v.mass_kg * v.gravity_m_s2, Vector3::zeros());

    let mut rolled = Plant::new(&v, Disturbance::None, 1, tilted(0.1, 0.0));
    rolled.step(0.0, DT, &hover);
    assert!(
        rolled.state().velocity_m_s.y < 0.0,
        "positive roll must push toward -y"
    );

    let mut pitched = Plant::new(&v, Disturbance::None, 1, tilted(0.0, 0.1));
    pitched.step(0.0, DT, &hover);
    assert!(
        pitched.state().velocity_m_s.x > 0.0,
        "positive pitch must push toward +x"
    );

    for (axis, torque) in [
        (0, Vector3::new(0.05, 0.0, 0.0)),
        (1, Vector3::new(0.0, 0.05, 0.0)),
        (2, Vector3::new(0.0, 0.0, 0.01)),
    ] {
        let mut p = Plant::new(&v, Disturbance::None, 1, at_rest());
        fly(&mut p, 0.1, |_| Wrench::new(hover.thrust_n, torque));
        let rate = p.state().body_rate_rad_s;
        assert!(
            rate[axis] > 0.0,
            "positive U{} must turn positive",
            axis + 2
        );
        let euler = attitude::euler_rad(&p.state().attitude);
        assert!(
            euler[axis] > 0.0,
            "positive U{} must raise the Euler angle",
            axis + 2
        );
    }
}

#[test]
fn roll_torque_step_is_first_order_with_aerodynamic_friction() {
    // J ṗ = U2 - C_a p with Ω_r = 0 for a pure roll torque: p(t) = U2/C_a (1 - e^{-C_a t / J}).
    let mut v = vehicle();
    v.drag.coefficients = [0.0; 3];
    let (u2, ca, jxx) = (0.02, v.rotational_drag_n_m_s[0], v.inertia_kg_m2[0]);
    let mut plant = Plant::new(&v, Disturbance::None, 1, at_rest());
    let mut worst: f64 = 0.0;
    for k in 0..500 {
        let t = k as f64 * DT;
        plant.step(t, DT, &Wrench::new(9.81, Vector3::new(u2, 0.0, 0.0)));
        let exact = u2 / ca * (1.0 - (-ca * (t + DT) / jxx).exp());
        worst = worst.max((plant.state().body_rate_rad_s.x - exact).abs());
    }
    assert!(worst < 1e-9, "worst deviation {worst}");
    assert!(
        plant.state().body_rate_rad_s.yz().norm() < 1e-12,
        "no cross-coupling"
    );
}

#[test]
fn drag_gives_the_analytic_terminal_velocity() {
    // A 2 kg vehicle: m g = C v (linear) or C v² (quadratic) at the terminal velocity.
    let heavy = VehicleParams {
        mass_kg: 2.0,
        ..vehicle()
    };
    for (model, coefficient, terminal) in [
        (DragModel::Linear, 0.5, -2.0 * 9.81 / 0.5),
        (DragModel::Quadratic, 0.5, -(2.0 * 9.81_f64 / 0.5).sqrt()),
    ] {
        let mut v = without_drag(heavy);
        v.drag = TranslationalDrag {
            model,
            coefficients: [coefficient; 3],
        };
        let mut plant = Plant::new(&v, Disturbance::None, 1, at_rest());
        fly(&mut plant, 160.0, |_| Wrench::default());
        let vz = plant.state().velocity_m_s.z;
        assert!(
            (vz - terminal).abs() < 1e-6,
            "{model:?}: vz = {vz}, expected {terminal}"
        );
    }
    // The linear transient itself: v(t) = -(m g / C)(1 - e^{-C t / m}).
    let mut v = without_drag(vehicle());
    v.drag.coefficients = [0.5; 3];
    let mut plant = Plant::new(&v, Disturbance::None, 1, at_rest());
    fly(&mut plant, 1.0, |_| Wrench::default());
    let exact = -(9.81 / 0.5) * (1.0 - (-0.5_f64).exp());
    assert!((plant.state().velocity_m_s.z - exact).abs() < 1e-9);
}

/// World-frame angular momentum of body and rotors, `R (J ω + h e3)`.
fn angular_momentum(v: &VehicleParams, s: &State) -> Vector3<f64> {
    let o = s.rotor_speed_rad_s;
    let h = v.rotor_inertia_kg_m2 * (o.x - o.y + o.z - o.w);
    let body = Vector3::from(v.inertia_kg_m2).component_mul(&s.body_rate_rad_s)
        + Vector3::new(0.0, 0.0, h);
    UnitQuaternion::from_quaternion(s.attitude) * body
}

#[test]
fn gyroscopic_and_motor_reaction_terms_conserve_angular_momentum() {
    // No aerodynamics (kf and d negligible, no friction): the motors only exchange momentum
    // between rotors and body, so the total must stay constant, spin-up included.
    let mut v = without_drag(vehicle());
    v.thrust_coeff_n_s2 = 1e-30;
    v.drag_torque_coeff_n_m_s2 = 1e-30;
    v.motor_time_constant_s = 0.05;
    v.rotor_speed_max_rad_s = 1e9;
    let mut state = at_rest();
    state.body_rate_rad_s = Vector3::new(3.0, -2.0, 1.0);
    state.rotor_speed_rad_s = Vector4::new(300.0, 200.0, 300.0, 200.0);
    let mut plant = Plant::new(&v, Disturbance::None, 1, state);
    let start = angular_momentum(&v, plant.state());
    let mixer = plant::Mixer::new(&v);
    fly(&mut plant, 2.0, |t| {
        // Rotor speed requests that vary in time: unequal spin-up of the two rotor pairs.
        let s = Vector4::new(350.0 + 50.0 * t, 150.0, 250.0, 400.0 - 40.0 * t);
        mixer.wrench(&s.component_mul(&s))
    });
    let end = angular_momentum(&v, plant.state());
    assert!(
        (end - start).norm() < 1e-9 * start.norm().max(1.0),
        "momentum changed from {start:?} to {end:?}"
    );
    assert!(
        (plant.state().rotor_speed_rad_s - Vector4::new(300.0, 200.0, 300.0, 200.0)).norm() > 50.0,
        "the rotors must actually change speed"
    );
}

#[test]
fn substeps_converge_to_the_same_trajectory() {
    let v = vehicle();
    let run = |substeps| {
        let mut p = Plant::new(&v, Disturbance::PAPER, substeps, tilted(0.2, -0.1));
        fly(&mut p, 2.0, |t| {
            Wrench::new(10.0, Vector3::new(0.01 * t.sin(), 0.0, 0.001))
        });
        p.state().position_m
    };
    let (one, four, sixteen) = (run(1), run(4), run(16));
    assert!((four - sixteen).norm() < 1e-9);
    assert!((one - sixteen).norm() < 1e-6);
}

#[test]
fn motor_lag_is_first_order() {
    let mut v = without_drag(vehicle());
    v.motor_time_constant_s = 0.03;
    let mut state = at_rest();
    state.rotor_speed_rad_s = Vector4::repeat(v.hover_rotor_speed_rad_s());
    // Eight RK4 sub-steps per period bring the integration error of e^{-t/τ} far below 1e-8.
    let mut plant = Plant::new(&v, Disturbance::None, 8, state);
    let target = 300.0_f64;
    let request = plant::Mixer::new(&v).wrench(&Vector4::repeat(target * target));
    fly(&mut plant, 0.03, |_| request);
    let start = v.hover_rotor_speed_rad_s();
    let exact = target + (start - target) * (-1.0_f64).exp();
    assert!((plant.state().rotor_speed_rad_s.x - exact).abs() < 1e-8);
}

#[test]
fn disturbance_adds_the_documented_accelerations() {
    let v = without_drag(vehicle());
    let hover = Wrench::new(v.mass_kg * v.gravity_m_s2, Vector3::zeros());
    let mut plant = Plant::new(&v, Disturbance::PAPER, 1, at_rest());
    fly(&mut plant, 2.0, |_| hover);
    // ẍ = 1 - cos t from rest: x(t) = t²/2 + cos t - 1.
    let t: f64 = 2.0;
    let exact = t * t / 2.0 + t.cos() - 1.0;
    let p = plant.state().position_m;
    assert!((p.x - exact).abs() < 1e-9 && (p.y - exact).abs() < 1e-9 && (p.z - exact).abs() < 1e-9);
    // ṙ = 1 - cos t: r(t) = t - sin t.
    assert!((plant.state().body_rate_rad_s.z - (t - t.sin())).abs() < 1e-9);
}
