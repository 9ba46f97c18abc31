//! Independent oracles for the control laws (issue 11): each test recomputes what a law promises
//! from the plant's (or the design model's) own trajectory, with formulas written here and not
//! taken from the controller, so that a changed law fails a test.
//!
//! - ASTSMC: on the nominal model, `σ̇ = u_st` for the six surfaces, and `σ̇ = 0` with the
//!   super-twisting term switched off (zero gains, no adaptation).
//! - BSMC: along closed-loop trajectories of its design model, `V̇ = -c1 z1² - k1 |z2| - k2 z2²`.
//! - PID: the step response of its designed position loop, `(s + 1)² (s + 4)`, against the
//!   closed form.
//!
//! `docs/model.md` gives every law. Mutations these tests were checked against (each applied
//! by hand, seen to fail, reverted) are listed in each test's comment.

use controller::gains::{AstsmcGains, BsmcGains, PidGains};
use controller::{
    AdaptationLaw, Astsmc, Bsmc, ControlInput, ControlOutput, Controller, ControllerKind, Gains,
    Pid, ReferencePoint, Trajectory,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector4};
use plant::{Mixer, Plant, State, attitude};
use scenario::{Disturbance, ReferenceSpec, VehicleParams};

/// The control period of every scenario.
const DT: f64 = 0.002;

/// The nominal vehicle: the controllers' own model, no motor lag (the rotors take the allocated
/// speeds at once, so the plant flies exactly the wrench the mixer is asked for, up to the
/// rounding of `√` and squaring, about 1e-16 relative).
const VEHICLE: VehicleParams = VehicleParams::PAPER;

fn helix() -> Trajectory {
    Trajectory::new(ReferenceSpec::Helix {
        radius_m: 1.0,
        angular_rate_rad_s: 1.0,
        climb_rate_m_s: 1.0,
        yaw_rad: 0.0,
    })
}

fn input<'a>(t: f64, state: &'a State, reference: &'a ReferencePoint) -> ControlInput<'a> {
    ControlInput {
        t_s: t,
        dt_s: DT,
        state,
        reference,
    }
}

/// `q` with ZYX Euler angles `e` (roll, pitch, yaw).
fn from_euler(e: &Vector3<f64>) -> Quaternion<f64> {
    UnitQuaternion::from_euler_angles(e.x, e.y, e.z).into_inner()
}

// ---------------------------------------------------------------------------------------------
// ASTSMC
// ---------------------------------------------------------------------------------------------

fn astsmc_gains() -> AstsmcGains {
    let Gains::Astsmc(mut g) = Gains::load(ControllerKind::Astsmc, None).unwrap() else {
        unreachable!("the ASTSMC's defaults are ASTSMC gains")
    };
    // No adaptation: α and β stay at their initial values, so the textbook law below needs no
    // adaptive part (the adaptation has tests of its own in super_twisting.rs).
    g.adaptation = AdaptationLaw {
        omega: 0.0,
        ..g.adaptation
    };
    // The tilt limit is not part of the law: out of the way (the flights check it is not hit).
    g.limits.max_tilt_deg = 80.0;
    g
}

/// The six surfaces, computed from a plant state: position `σ = λ e + c ė` with `e = p_d - p`;
/// attitude `σ_q = λ_q e_q + c_q ė_q` with `e_q = -ε` of `q_e = q_d* ⊗ q` (hemisphere `η ≥ 0`)
/// and `ė_q` from the quaternion kinematics `q̇ = ½ q ⊗ (0, ω)` with the setpoint held.
fn surfaces(
    g: &AstsmcGains,
    s: &State,
    r: &ReferencePoint,
    setpoint: &Quaternion<f64>,
) -> [f64; 6] {
    let (e, e_dot) = (r.position_m - s.position_m, r.velocity_m_s - s.velocity_m_s);
    let w = s.body_rate_rad_s;
    let q_dot = s.attitude * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
    let (mut qe, mut qe_dot) = (
        setpoint.conjugate() * s.attitude,
        setpoint.conjugate() * q_dot,
    );
    if qe.w < 0.0 {
        qe = -qe;
        qe_dot = -qe_dot;
    }
    let (p, a) = (&g.position, &g.attitude);
    let mut sigma = [0.0; 6];
    for i in 0..3 {
        sigma[i] = p.lambda[i] * e[i] + p.c[i] * e_dot[i];
        sigma[3 + i] = a.lambda[i] * -qe.imag()[i] + a.c[i] * -qe_dot.imag()[i];
    }
    sigma
}

/// The super-twisting term as the textbook writes it (Levant; Shtessel, Taleb & Plestan 2012),
/// with fixed gains: `u = -α √|σ| sign σ + v`, `v̇ = -β sign σ` by forward Euler.
struct TextbookSuperTwisting {
    alpha: f64,
    beta: f64,
    v: f64,
}

impl TextbookSuperTwisting {
    fn sign(x: f64) -> f64 {
        if x == 0.0 { 0.0 } else { x.signum() }
    }

    fn u(&self, sigma: f64) -> f64 {
        -self.alpha * sigma.abs().sqrt() * Self::sign(sigma) + self.v
    }

    fn advance(&mut self, sigma: f64, dt: f64) {
        self.v -= self.beta * Self::sign(sigma) * dt;
    }
}

/// Six numbers to two digits.
fn fmt6(x: &[f64; 6]) -> String {
    let v: Vec<String> = x.iter().map(|v| format!("{v:.1e}")).collect();
    format!("[{}]", v.join(", "))
}

/// Step used for the central differences of `σ` along the plant's flow.
const H: f64 = 1e-5;

/// What one ASTSMC flight measured.
struct SigmaDotRun {
    /// Largest `|σ̇ - u_st|` per surface, `σ̇` measured from the plant.
    worst: [f64; 6],
    /// Largest `|u_st|` per surface.
    largest_u: [f64; 6],
    /// Largest `|σ|` per surface, and the smallest nonzero one.
    largest_sigma: [f64; 6],
    smallest_sigma: [f64; 6],
    /// Largest size of the terms the feed-forward must cancel, in units of `σ̇`: the drag
    /// (`c |D(v)| / m`, position) and the rotors' gyroscopic moment (`c |½ G J⁻¹ J_p Ω_r (q,
    /// -p, 0)|`, attitude), so that a test can check it exercises them.
    drag_in_sigma_dot: f64,
    gyroscopic_in_sigma_dot: f64,
    /// Likewise for the `Ġ ω` term of `ε̈ = ½ (Ġ ω + G ω̇)`: `c |½ Ġ ω|`.
    kinematic_in_sigma_dot: f64,
    steps: usize,
}

/// The rotor speeds the plant will fly for a controller's command at `state`. Without motor lag
/// the plant replaces the rotor speeds of the state with the allocated ones, while the ASTSMC's
/// gyroscopic feed-forward uses those of the state it sees: the two agree on the nominal model
/// only if the state already holds the speeds its own command allocates. A fixed point, found by
/// iterating on a copy of the controller (its integrators must not move); it contracts by about
/// `J_p |ω| / J`, so a few iterations reach rounding.
fn consistent_rotor_speeds<C: Controller + Clone>(
    controller: &C,
    mixer: &Mixer,
    t: f64,
    state: &State,
    reference: &ReferencePoint,
) -> State {
    let mut s = *state;
    for _ in 0..50 {
        let out = controller.clone().update(&input(t, &s, reference));
        let speeds = mixer.allocate(&out.wrench).rotor_speed_rad_s;
        let change = (speeds - s.rotor_speed_rad_s).amax();
        s.rotor_speed_rad_s = speeds;
        if change < 1e-12 {
            return s;
        }
    }
    panic!("the rotor speeds of the command did not settle");
}

/// Flies the ASTSMC on the nominal plant from `initial` along the helix for `seconds` and at
/// every period measures `σ̇` of the six surfaces from the plant's own flow under the held
/// command: `(σ(t + H) - σ(t - H)) / 2H`, the plant stepped forward and backward by `H` from the
/// period's state (the reference moves with time; the attitude setpoint is held, as the law
/// assumes). Compared with the textbook `u_st`.
fn fly_astsmc(
    vehicle: &VehicleParams,
    gains: AstsmcGains,
    initial: State,
    seconds: f64,
) -> SigmaDotRun {
    let mixer = Mixer::new(vehicle);
    let trajectory = helix();
    let mut controller = Astsmc::new(gains, vehicle);
    let mut plant = Plant::new(vehicle, Disturbance::None, 1, initial);
    let mut st: Vec<TextbookSuperTwisting> = (0..6)
        .map(|i| {
            let s = if i < 3 {
                &gains.position
            } else {
                &gains.attitude
            };
            TextbookSuperTwisting {
                alpha: s.alpha[i % 3],
                beta: s.beta[i % 3],
                v: 0.0,
            }
        })
        .collect();
    let mut run = SigmaDotRun {
        worst: [0.0; 6],
        largest_u: [0.0; 6],
        largest_sigma: [0.0; 6],
        smallest_sigma: [f64::INFINITY; 6],
        drag_in_sigma_dot: 0.0,
        gyroscopic_in_sigma_dot: 0.0,
        kinematic_in_sigma_dot: 0.0,
        steps: (seconds / DT).round() as usize,
    };
    for k in 0..run.steps {
        let t = k as f64 * DT;
        let reference = trajectory.sample(t);
        let state = consistent_rotor_speeds(&controller, &mixer, t, plant.state(), &reference);
        plant.set_state(state);
        let out = controller.update(&input(t, &state, &reference));
        let allocation = mixer.allocate(&out.wrench);
        assert!(
            !allocation.is_saturated(),
            "t = {t}: the motors saturate ({allocation:?}, {:?}), the plant would not fly the \
             command",
            out.wrench
        );
        assert!((allocation.rotor_speed_rad_s - state.rotor_speed_rad_s).amax() < 1e-9);

        let sp = out.attitude_setpoint;
        let sigma = surfaces(&gains, &state, &reference, &sp);
        let at = |h: f64| {
            let mut p = plant.clone();
            p.step(t, h, &out.wrench);
            surfaces(&gains, p.state(), &trajectory.sample(t + h), &sp)
        };
        let (ahead, behind) = (at(H), at(-H));
        // The position law asks for the force `F = U1 R(q_sp) e3` (no tilt limit here: the
        // test checks below that it is not reached); the plant applies `U1 R(q) e3` along its
        // actual body z axis, which the attitude loop brings to the setpoint. So on the
        // nominal model σ̇ = u_st + c (F - U1 R(q) e3) / m for the position surfaces.
        let thrust_error = (attitude::thrust_axis(&sp) - attitude::thrust_axis(&state.attitude))
            * (out.wrench.thrust_n / vehicle.mass_kg);
        let tilt = attitude::thrust_axis(&sp).z.acos();
        assert!(
            tilt < gains.limits.max_tilt_deg.to_radians() - 1e-3,
            "t = {t}: the tilt limit is reached"
        );
        for i in 0..6 {
            let sigma_dot = (ahead[i] - behind[i]) / (2.0 * H);
            let cascade = if i < 3 {
                gains.position.c[i] * thrust_error[i]
            } else {
                0.0
            };
            let u = st[i].u(sigma[i]);
            run.worst[i] = run.worst[i].max((sigma_dot - u - cascade).abs());
            run.largest_u[i] = run.largest_u[i].max(u.abs());
            run.largest_sigma[i] = run.largest_sigma[i].max(sigma[i].abs());
            if sigma[i] != 0.0 {
                run.smallest_sigma[i] = run.smallest_sigma[i].min(sigma[i].abs());
            }
            st[i].advance(sigma[i], DT);
        }

        // How much the feed-forward terms weigh in σ̇ here.
        let drag = Vector3::from(vehicle.drag.coefficients).component_mul(&state.velocity_m_s);
        run.drag_in_sigma_dot = run
            .drag_in_sigma_dot
            .max(gains.position.c[0] * drag.amax() / vehicle.mass_kg);
        let o = state.rotor_speed_rad_s;
        let w = state.body_rate_rad_s;
        let gyro =
            Vector3::new(w.y, -w.x, 0.0) * (vehicle.rotor_inertia_kg_m2 * (-o.x + o.y - o.z + o.w));
        let qe = attitude::error(&state.attitude, &sp);
        let w_dot = gyro.component_div(&Vector3::from(vehicle.inertia_kg_m2));
        let eps_ddot = 0.5 * (w_dot * qe.w + qe.imag().cross(&w_dot));
        run.gyroscopic_in_sigma_dot = run
            .gyroscopic_in_sigma_dot
            .max(gains.attitude.c[0] * eps_ddot.amax());
        let eps_dot = 0.5 * (w * qe.w + qe.imag().cross(&w));
        let g_dot_w = w * (-0.5 * qe.imag().dot(&w)) + eps_dot.cross(&w);
        run.kinematic_in_sigma_dot = run
            .kinematic_in_sigma_dot
            .max(gains.attitude.c[0] * 0.5 * g_dot_w.amax());

        plant.step(t, DT, &out.wrench);
    }
    run
}

/// Off the reference, tilted, turning on every axis, with a yaw error: every term of both laws
/// matters (drag at 1.4 m/s; `ω × Jω`, `Ġ ω` and the rotors' gyroscopic moment at rad/s rates
/// with unequal rotor speeds for the yaw torque), and the motors do not saturate.
fn perturbed_start(vehicle: &VehicleParams) -> State {
    let r = helix().sample(0.0);
    State {
        position_m: r.position_m + Vector3::new(0.15, -0.1, 0.1),
        velocity_m_s: r.velocity_m_s + Vector3::new(-0.3, 0.2, 0.1),
        attitude: from_euler(&Vector3::new(0.02, -0.02, 0.003)),
        body_rate_rad_s: Vector3::new(0.3, -0.3, 0.0),
        rotor_speed_rad_s: Vector4::repeat(vehicle.hover_rotor_speed_rad_s()),
    }
}

/// Another vehicle, with quadratic drag, and surfaces with `c ≠ 1`: with the paper's 1 kg, unit
/// `c` and linear drag, a law that multiplies where it should divide (by the mass, by `c`, by
/// `|v|`) gives the same command.
fn heavy_quadratic() -> (VehicleParams, AstsmcGains) {
    let vehicle = VehicleParams {
        mass_kg: 1.4,
        inertia_kg_m2: [9.5e-3, 7.2e-3, 16.0e-3],
        drag: scenario::TranslationalDrag {
            model: scenario::DragModel::Quadratic,
            coefficients: [0.2, 0.25, 0.3],
        },
        ..VEHICLE
    };
    let mut gains = astsmc_gains();
    gains.position.c = [1.25, 0.8, 1.1];
    gains.attitude.c = [1.2, 0.85, 1.1];
    (vehicle, gains)
}

/// `σ̇` measured against `u_st`: the error of the central difference is `H²/6 |σ'''|` (the RK4
/// steps of ±H add `O(H⁵)` per step, nothing at this size), plus the rounding of `σ`, about
/// `1e-16 |σ| / H`. With `|σ'''|` up to ~1e2-1e3 on the attitude surfaces (λ/c = 30 s⁻¹ and a
/// super-twisting term of up to ~30 s⁻¹) this is ~1e-8; measured (`--nocapture` prints it)
/// ≤ 7.0e-9 in position and ≤ 2.8e-8 in attitude with the super-twisting term (≤ 1.0e-8 and
/// ≤ 3.0e-8 on the heavier vehicle with quadratic drag and `c ≠ 1`), ≤ 2.7e-9 without. The
/// bound is 3.3 times the largest.
const SIGMA_DOT_TOLERANCE: f64 = 1e-7;

/// **ASTSMC, σ̇ = u_st** on the nominal model (position x, y, z and attitude q1, q2, q3).
///
/// Catches (each applied by hand): `|σ|` for `√|σ|` in `AdaptiveSuperTwisting::update`; the
/// `Ġ ω` term of the attitude law dropped; the drag feed-forward (`D(v)` in
/// `NominalModel::force_for`) dropped; the rotors' gyroscopic feed-forward (`J_p Ω_r (q, -p, 0)`
/// in `NominalModel::torque_for`) dropped.
#[test]
fn astsmc_sigma_dot_equals_the_super_twisting_term_on_the_nominal_model() {
    let (heavy, heavy_gains) = heavy_quadratic();
    for (vehicle, gains) in [(VEHICLE, astsmc_gains()), (heavy, heavy_gains)] {
        check_sigma_dot_equals_u_st(&vehicle, gains);
    }
}

fn check_sigma_dot_equals_u_st(vehicle: &VehicleParams, gains: AstsmcGains) {
    let run = fly_astsmc(vehicle, gains, perturbed_start(vehicle), 2.0);
    eprintln!(
        "ASTSMC σ̇ - u_st ({} kg, {:?} drag), worst per surface over {} periods: {}",
        vehicle.mass_kg,
        vehicle.drag.model,
        run.steps,
        fmt6(&run.worst)
    );
    eprintln!(
        "  |u_st| up to {}; |σ| from {} to {}; drag {:.2e}, rotor gyroscopic {:.2e}, Ġω {:.2e} \
         in σ̇",
        fmt6(&run.largest_u),
        fmt6(&run.smallest_sigma),
        fmt6(&run.largest_sigma),
        run.drag_in_sigma_dot,
        run.gyroscopic_in_sigma_dot,
        run.kinematic_in_sigma_dot
    );
    for i in 0..6 {
        assert!(
            run.worst[i] < SIGMA_DOT_TOLERANCE,
            "surface {i}: |σ̇ - u_st| up to {:e}",
            run.worst[i]
        );
        // The flight tests the law where √|σ| and |σ| differ (|σ| well below and above 1) and
        // where the super-twisting term is far above the tolerance.
        assert!(run.smallest_sigma[i] < 0.1, "surface {i}: σ stays large");
        assert!(run.largest_u[i] > 1e3 * SIGMA_DOT_TOLERANCE);
    }
    // The feed-forward terms are each far above the tolerance: dropping one fails the test.
    assert!(run.drag_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
    assert!(run.gyroscopic_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
    assert!(run.kinematic_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
}

/// **ASTSMC, σ̇ = 0 without the super-twisting term**: zero `α` and `β` and no adaptation
/// (`ω = η = 0`, so `α` is not pushed back above `α_m`) make `u_st ≡ 0`, and the equivalent
/// control alone must hold every surface still on the nominal model.
///
/// Catches the drag, `Ġ ω` and rotor-gyroscopic mutations as the test above does (not the
/// `√|σ|` one, which it switches off).
#[test]
fn astsmc_equivalent_control_alone_holds_sigma_still() {
    let mut gains = astsmc_gains();
    for s in [&mut gains.position, &mut gains.attitude] {
        s.alpha = [0.0; 3];
        s.beta = [0.0; 3];
    }
    gains.adaptation = AdaptationLaw {
        omega: 0.0,
        eta: 0.0,
        ..gains.adaptation
    };
    let run = fly_astsmc(&VEHICLE, gains, perturbed_start(&VEHICLE), 2.0);
    eprintln!(
        "ASTSMC without super-twisting, worst |σ̇| per surface: {}",
        fmt6(&run.worst)
    );
    eprintln!(
        "  |σ| up to {}; drag {:.2e}, rotor gyroscopic {:.2e}, Ġω {:.2e} in σ̇",
        fmt6(&run.largest_sigma),
        run.drag_in_sigma_dot,
        run.gyroscopic_in_sigma_dot,
        run.kinematic_in_sigma_dot
    );
    assert_eq!(run.largest_u, [0.0; 6], "u_st is off");
    for i in 0..6 {
        assert!(
            run.worst[i] < SIGMA_DOT_TOLERANCE,
            "surface {i}: |σ̇| up to {:e}",
            run.worst[i]
        );
    }
    assert!(run.drag_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
    assert!(run.gyroscopic_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
    assert!(run.kinematic_in_sigma_dot > 1e3 * SIGMA_DOT_TOLERANCE);
}

// ---------------------------------------------------------------------------------------------
// BSMC
// ---------------------------------------------------------------------------------------------

fn bsmc_gains() -> BsmcGains {
    let Gains::Bsmc(g) = Gains::load(ControllerKind::Bsmc, None).unwrap() else {
        unreachable!("the BSMC's defaults are BSMC gains")
    };
    g
}

/// `V̇` and its promised bound for one channel `ẍ = f + b u` of the BSMC, from the design
/// model's state and acceleration: `z1 = x_d - x`, `z2 = ẋ - ẋ_d - c1 z1`, `V = ½ z1² + ½ z2²`,
/// so `V̇ = z1 ż1 + z2 ż2` with `ż1 = ẋ_d - ẋ`, `ż2 = ẍ - ẍ_d - c1 ż1`; the bound is
/// `-c1 z1² - k1 |z2| - k2 z2²`. Returns `(V̇, bound, |z2|)`.
#[allow(clippy::too_many_arguments)]
fn lyapunov(
    c1: f64,
    k1: f64,
    k2: f64,
    x: f64,
    x_dot: f64,
    x_ddot: f64,
    xd: f64,
    xd_dot: f64,
    xd_ddot: f64,
) -> (f64, f64, f64) {
    let z1 = xd - x;
    let z2 = x_dot - xd_dot - c1 * z1;
    let z1_dot = xd_dot - x_dot;
    let z2_dot = x_ddot - xd_ddot - c1 * z1_dot;
    let v_dot = z1 * z1_dot + z2 * z2_dot;
    (
        v_dot,
        -c1 * z1 * z1 - k1 * z2.abs() - k2 * z2 * z2,
        z2.abs(),
    )
}

/// Rounding in `V̇`: the terms are products of `z`'s of order 1 with accelerations of order 10,
/// each rounded to ~1e-16 relative; measured ≤ 4.4e-15 (position) and ≤ 9.1e-13 (attitude,
/// where the Euler angles round-trip through a quaternion, `z2` reaches 7 and `ω̇` hundreds of
/// rad/s²). The bound is 5 times the larger.
const V_DOT_TOLERANCE: f64 = 5e-12;

/// **BSMC, position**: its design model is the point mass with the nominal drag whose attitude
/// follows the setpoint at once, `m p̈ = F - D(v) - m g e3` with `F = U1 R(q_sp) e3` (the tilt
/// limit raised so that `F` is the law's). Flown along the helix from off the reference, the
/// command held over each period (RK4 at 2 ms); `V̇` is evaluated exactly at each period's state
/// and command. At every period `V̇ = -c1 z1² - k1 |z2| - k2 z2²` per channel.
///
/// Catches: the switching term `k1 sign z2` dropped; the drag (`f`) dropped; on the heavier
/// vehicle (with the paper's 1 kg, `D / m` and `m (a + g)` are `D m` and `(a + g) / m`) the mass
/// multiplied where it divides.
#[test]
fn bsmc_position_lyapunov_derivative_is_the_designed_one() {
    check_bsmc_position_lyapunov(&VEHICLE);
    check_bsmc_position_lyapunov(&VehicleParams {
        mass_kg: 1.4,
        drag: scenario::TranslationalDrag {
            model: scenario::DragModel::Linear,
            coefficients: [0.2, 0.25, 0.3],
        },
        ..VEHICLE
    });
}

fn check_bsmc_position_lyapunov(vehicle: &VehicleParams) {
    let mut gains = bsmc_gains();
    gains.limits.max_tilt_deg = 89.0;
    let mut controller = Bsmc::new(gains, vehicle);
    let trajectory = helix();
    let r0 = trajectory.sample(0.0);
    let mut state = State {
        position_m: r0.position_m + Vector3::new(0.4, -0.3, 0.2),
        velocity_m_s: r0.velocity_m_s + Vector3::new(0.2, -0.5, 0.3),
        attitude: attitude::from_yaw(0.0),
        body_rate_rad_s: Vector3::zeros(),
        rotor_speed_rad_s: Vector4::repeat(vehicle.hover_rotor_speed_rad_s()),
    };
    let drag = Vector3::from(vehicle.drag.coefficients);
    let g = Vector3::new(0.0, 0.0, vehicle.gravity_m_s2);
    let accel = |v: &Vector3<f64>, force: &Vector3<f64>| {
        (force - drag.component_mul(v)) / vehicle.mass_kg - g
    };
    let (mut worst, mut largest_z2) = (0.0_f64, 0.0_f64);
    for k in 0..2500 {
        let t = k as f64 * DT;
        let r = trajectory.sample(t);
        let out: ControlOutput = controller.update(&input(t, &state, &r));
        let force = attitude::thrust_axis(&out.attitude_setpoint) * out.wrench.thrust_n;
        let a = accel(&state.velocity_m_s, &force);
        let pg = &gains.position;
        for i in 0..3 {
            let (v_dot, bound, z2) = lyapunov(
                pg.c1[i],
                pg.k1[i],
                pg.k2[i],
                state.position_m[i],
                state.velocity_m_s[i],
                a[i],
                r.position_m[i],
                r.velocity_m_s[i],
                r.acceleration_m_s2[i],
            );
            assert!(
                v_dot <= bound + V_DOT_TOLERANCE,
                "t = {t}, axis {i}: V̇ = {v_dot:e} above {bound:e}"
            );
            worst = worst.max((v_dot - bound).abs());
            largest_z2 = largest_z2.max(z2);
        }
        // RK4 of p̈ = a(v) with F held over the period.
        let (p, v) = (state.position_m, state.velocity_m_s);
        let (k1p, k1v) = (v, accel(&v, &force));
        let (k2p, k2v) = (v + k1v * DT / 2.0, accel(&(v + k1v * DT / 2.0), &force));
        let (k3p, k3v) = (v + k2v * DT / 2.0, accel(&(v + k2v * DT / 2.0), &force));
        let (k4p, k4v) = (v + k3v * DT, accel(&(v + k3v * DT), &force));
        state.position_m = p + (k1p + 2.0 * k2p + 2.0 * k3p + k4p) * DT / 6.0;
        state.velocity_m_s = v + (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * DT / 6.0;
    }
    eprintln!(
        "BSMC position, {} kg: |V̇ - bound| up to {worst:.2e}, |z2| up to {largest_z2:.2}",
        vehicle.mass_kg
    );
    assert!(worst < V_DOT_TOLERANCE, "|V̇ - bound| up to {worst:e}");
    // The switching term's share, k1 |z2|, is far above the tolerance.
    assert!(gains.position.k1[0] * largest_z2 > 1e6 * V_DOT_TOLERANCE);
}

/// **BSMC, on the reference at rest**: `z1 = z2 = 0` on every channel, so the law is the
/// hover: thrust `m g` (no drag at rest), no torque, a level setpoint. Here `sign(z2) = 0`, the
/// one value where `k1 sign z2` and `k1 / sign z2` differ.
#[test]
fn bsmc_on_the_reference_at_rest_commands_the_hover() {
    let vehicle = VehicleParams {
        mass_kg: 1.4,
        ..VEHICLE
    };
    let mut controller = Bsmc::new(bsmc_gains(), &vehicle);
    let state = State {
        position_m: Vector3::new(0.5, -0.25, 2.0),
        velocity_m_s: Vector3::zeros(),
        attitude: attitude::from_yaw(0.0),
        body_rate_rad_s: Vector3::zeros(),
        rotor_speed_rad_s: Vector4::repeat(vehicle.hover_rotor_speed_rad_s()),
    };
    let reference = ReferencePoint {
        position_m: state.position_m,
        velocity_m_s: Vector3::zeros(),
        acceleration_m_s2: Vector3::zeros(),
        jerk_m_s3: Vector3::zeros(),
        yaw_rad: 0.0,
    };
    let out = controller.update(&input(0.0, &state, &reference));
    let hover_n = vehicle.mass_kg * vehicle.gravity_m_s2;
    assert!(
        (out.wrench.thrust_n - hover_n).abs() < 1e-12 && out.wrench.torque_n_m.norm() < 1e-12,
        "{:?}, hover {hover_n} N",
        out.wrench
    );
    let level = out.attitude_setpoint;
    assert!(
        (level.w - 1.0).abs() < 1e-15 && level.imag().norm() < 1e-15,
        "{level:?}"
    );
}

/// **BSMC, attitude**: its design model takes the body rates for the ZYX Euler rates,
/// `φ̇ = ω`, with the rotational dynamics of the nominal model, `J ω̇ = τ - ω × Jω + J_p Ω_r
/// (q, -p, 0) - C_a ω`, at fixed unequal rotor speeds (`Ω_r ≠ 0`). The position is held off a
/// hover reference, so the attitude setpoint is constant (the law takes its rates as zero). At
/// every period `V̇ = -c1 z1² - k1 |z2| - k2 z2²` per channel.
///
/// Catches: the switching term dropped; the rotors' gyroscopic term of `f` dropped.
#[test]
fn bsmc_attitude_lyapunov_derivative_is_the_designed_one() {
    let gains = bsmc_gains();
    let mut controller = Bsmc::new(gains, &VEHICLE);
    let reference = Trajectory::new(ReferenceSpec::Hover {
        position_m: [0.0, 0.0, 1.0],
        yaw_rad: 0.3,
    })
    .sample(0.0);
    let mut angles = Vector3::new(-0.2, 0.25, -0.1);
    let mut w = Vector3::new(2.0, -1.5, 1.0);
    let rotors = Vector4::new(205.0, 220.0, 207.0, 218.0);
    let base = State {
        position_m: Vector3::new(0.1, -0.05, 0.9),
        velocity_m_s: Vector3::zeros(),
        attitude: from_euler(&angles),
        body_rate_rad_s: w,
        rotor_speed_rad_s: rotors,
    };
    let j = Vector3::from(VEHICLE.inertia_kg_m2);
    let ca = Vector3::from(VEHICLE.rotational_drag_n_m_s);
    let omega_r = -rotors.x + rotors.y - rotors.z + rotors.w;
    let w_dot = |w: &Vector3<f64>, torque: &Vector3<f64>| {
        let gyro = Vector3::new(w.y, -w.x, 0.0) * (VEHICLE.rotor_inertia_kg_m2 * omega_r);
        (torque - w.cross(&j.component_mul(w)) + gyro - ca.component_mul(w)).component_div(&j)
    };
    let (mut worst, mut largest_z2, mut largest_gyro) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut desired = None;
    for k in 0..1000 {
        let t = k as f64 * DT;
        let state = State {
            attitude: from_euler(&angles),
            body_rate_rad_s: w,
            ..base
        };
        let out = controller.update(&input(t, &state, &reference));
        let sp = attitude::euler_rad(&out.attitude_setpoint);
        assert_eq!(*desired.get_or_insert(sp), sp, "the setpoint is held");
        let torque = out.wrench.torque_n_m;
        let acc = w_dot(&w, &torque);
        let ag = &gains.attitude;
        for i in 0..3 {
            let (v_dot, bound, z2) = lyapunov(
                ag.c1[i], ag.k1[i], ag.k2[i],
                // z1 is wrapped by the law; the design model stays within ±π of the setpoint.
                angles[i], w[i], acc[i], sp[i], 0.0, 0.0,
            );
            assert!(
                v_dot <= bound + V_DOT_TOLERANCE,
                "t = {t}, axis {i}: V̇ = {v_dot:e} above {bound:e}"
            );
            worst = worst.max((v_dot - bound).abs());
            largest_z2 = largest_z2.max(z2);
        }
        largest_gyro = largest_gyro.max(
            (Vector3::new(w.y, -w.x, 0.0) * (VEHICLE.rotor_inertia_kg_m2 * omega_r))
                .component_div(&j)
                .amax(),
        );
        // RK4 of (φ, ω) with τ held over the period.
        let f = |w: &Vector3<f64>| (*w, w_dot(w, &torque));
        let (a1, b1) = f(&w);
        let (a2, b2) = f(&(w + b1 * DT / 2.0));
        let (a3, b3) = f(&(w + b2 * DT / 2.0));
        let (a4, b4) = f(&(w + b3 * DT));
        angles += (a1 + 2.0 * a2 + 2.0 * a3 + a4) * DT / 6.0;
        w += (b1 + 2.0 * b2 + 2.0 * b3 + b4) * DT / 6.0;
    }
    eprintln!(
        "BSMC attitude: |V̇ - bound| up to {worst:.2e}, |z2| up to {largest_z2:.2}, rotor \
         gyroscopic acceleration up to {largest_gyro:.2e}"
    );
    assert!(worst < V_DOT_TOLERANCE, "|V̇ - bound| up to {worst:e}");
    assert!(gains.attitude.k1[0] * largest_z2 > 1e6 * V_DOT_TOLERANCE);
    assert!(largest_gyro > 1e6 * V_DOT_TOLERANCE);
}

// ---------------------------------------------------------------------------------------------
// PID
// ---------------------------------------------------------------------------------------------

/// **PID, position loop**: with `F = m (p̈_d + Kp e + Kd ė + Ki ∫e + g e3)` on its design model
/// (the point mass `m p̈ = F - m g e3` with the attitude at its setpoint; the PID knows no drag),
/// a step `r` of the reference gives `P/R = (Kp s + Ki) / (s³ + Kd s² + Kp s + Ki)`. The default
/// gains place the poles at `-a` (double) and `-b`, `(s + 1)² (s + 4)`:
/// `Kd = 2a + b`, `Kp = a² + 2ab`, `Ki = a² b`. The step response is then
/// `y = 1 + A e^{-at} + B t e^{-at} + C e^{-bt}` with the residues of `N(s) / (s (s+a)² (s+b))`,
/// `N = Kp s + Ki`: `B = N(-a) / (-a (b - a))`, `C = N(-b) / (-b (a - b)²)`,
/// `A = d/ds [N / (s (s + b))]` at `-a`.
///
/// The discrete loop (2 ms, zero-order hold, rectangle-rule integral) stays within 0.15 % of
/// the step (measured, 1.5e-3); asserted within 1 %, as the design promises, and within 0.3 %,
/// twice what the code reaches.
#[test]
fn pid_position_step_follows_the_designed_closed_loop() {
    let Gains::Pid(gains) = Gains::load(ControllerKind::Pid, None).unwrap() else {
        unreachable!("the PID's defaults are PID gains")
    };
    let gains: PidGains = gains;
    let (a, b) = (1.0, 4.0);
    for i in 0..3 {
        assert_eq!(
            [
                gains.position.kd[i],
                gains.position.kp[i],
                gains.position.ki[i]
            ],
            [2.0 * a + b, a * a + 2.0 * a * b, a * a * b],
            "the default position gains are (s + 1)² (s + 4)"
        );
    }
    let (kp, ki) = (gains.position.kp[0], gains.position.ki[0]);
    let n = |s: f64| kp * s + ki;
    let res_b = n(-b) / (-b * (a - b) * (a - b));
    let res_a2 = n(-a) / (-a * (b - a));
    // d/ds [N / (s² + b s)] = (kp (s² + b s) - N (2 s + b)) / (s² + b s)².
    let d = |s: f64| s * s + b * s;
    let res_a1 = (kp * d(-a) - n(-a) * (-2.0 * a + b)) / (d(-a) * d(-a));
    let closed_form = |t: f64| {
        1.0 + res_a1 * (-a * t).exp() + res_a2 * t * (-a * t).exp() + res_b * (-b * t).exp()
    };
    assert!(closed_form(0.0).abs() < 1e-15, "y(0) = 0");

    // The paper's 1 kg vehicle and a heavier one: the loop is designed in accelerations, so
    // the response is the same once the mass is compensated. 0.5 m on every axis keeps the tilt
    // (24°) below the 45° limit; the heavier vehicle, with less torque to spare, saturates its
    // rotors on that step (the integral then holds, off the linear design) and flies 0.1 m.
    let heavy = VehicleParams {
        mass_kg: 1.7,
        ..VEHICLE
    };
    for (vehicle, size_m) in [(VEHICLE, 0.5), (heavy, 0.1)] {
        let step = Vector3::new(size_m, -size_m, size_m);
        let reference = Trajectory::new(ReferenceSpec::Step {
            from_m: [0.0; 3],
            to_m: step.into(),
            at_s: 0.0,
            yaw_rad: 0.0,
        });
        let mut controller = Pid::new(gains, &vehicle);
        let mut state = State::from_initial(
            &scenario::InitialState {
                position_m: [0.0; 3],
                velocity_m_s: [0.0; 3],
                yaw_rad: 0.0,
            },
            vehicle.hover_rotor_speed_rad_s(),
        );
        let g = Vector3::new(0.0, 0.0, vehicle.gravity_m_s2);
        let mut worst = 0.0_f64;
        for k in 0..5000 {
            let t = k as f64 * DT;
            for i in 0..3 {
                let y = state.position_m[i] / step[i];
                worst = worst.max((y - closed_form(t)).abs());
            }
            let r = reference.sample(t);
            let out = controller.update(&input(t, &state, &r));
            let force = attitude::thrust_axis(&out.attitude_setpoint) * out.wrench.thrust_n;
            // The point mass under a held force: exact.
            let acc = force / vehicle.mass_kg - g;
            state.position_m += state.velocity_m_s * DT + acc * (0.5 * DT * DT);
            state.velocity_m_s += acc * DT;
        }
        eprintln!(
            "PID position step, {} kg: worst deviation from the closed form {worst:.2e} of the step",
            vehicle.mass_kg
        );
        assert!(worst < 0.01, "{worst}");
        assert!(worst < 3e-3, "{worst}");
    }
}

/// The attitude PD alone, on the yaw axis of a rigid body (`J_z ψ̈ = τ_z`, no gyroscopic or
/// drag term while the body turns about z only): `ψ̈ = kp (ψ_r - ψ) - kd ψ̇` is the designed
/// closed loop, `s² + 36 s + 400` by default (ζ = 0.9, ωn = 20 rad/s), whose step response is
/// `1 - e^{-ζωn t} (cos ωd t + ζωn/ωd sin ωd t)`. The quaternion error `2 sin(e/2)` differs from
/// `e` by `e²/24` (2e-5 for the 0.02 rad step); the 2 ms zero-order hold, at ωn dt = 0.04, moves
/// the response by 8.2e-3 of the step at most (measured); asserted within the 1 % the design
/// promises, 1.2 times the measurement. Also checks that `reset`
/// clears the integral: a PID reset after integrating an error answers like a fresh one.
#[test]
fn pid_attitude_step_follows_the_designed_closed_loop_and_reset_clears_the_integral() {
    let Gains::Pid(gains) = Gains::load(ControllerKind::Pid, None).unwrap() else {
        unreachable!("the PID's defaults are PID gains")
    };
    let (kp, kd) = (gains.attitude.kp[2], gains.attitude.kd[2]);
    let wn = kp.sqrt();
    let zeta = kd / (2.0 * wn);
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let closed_form =
        |t: f64| 1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin());
    let step_rad = 0.02;
    let reference = Trajectory::new(ReferenceSpec::Hover {
        position_m: [0.0; 3],
        yaw_rad: step_rad,
    });
    let hover = State::from_initial(
        &scenario::InitialState {
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            yaw_rad: 0.0,
        },
        VEHICLE.hover_rotor_speed_rad_s(),
    );
    let jz = VEHICLE.inertia_kg_m2[2];
    let mut controller = Pid::new(gains, &VEHICLE);
    let mut state = hover;
    let (mut yaw, mut rate) = (0.0_f64, 0.0_f64);
    let mut worst = 0.0_f64;
    for k in 0..1000 {
        let t = k as f64 * DT;
        worst = worst.max((yaw / step_rad - closed_form(t)).abs());
        state.attitude = attitude::from_yaw(yaw);
        state.body_rate_rad_s = Vector3::new(0.0, 0.0, rate);
        let r = reference.sample(t);
        let out = controller.update(&input(t, &state, &r));
        let torque = out.wrench.torque_n_m;
        assert!(
            torque.x.abs() < 1e-12 && torque.y.abs() < 1e-12,
            "{torque:?}"
        );
        let acc = torque.z / jz;
        yaw += rate * DT + 0.5 * acc * DT * DT;
        rate += acc * DT;
    }
    eprintln!("PID yaw step: worst deviation from the closed form {worst:.2e} of the step");
    assert!(worst < 0.01, "{worst}");
    assert!(
        (yaw / step_rad - 1.0).abs() < 1e-6,
        "settles at the step: {yaw}"
    );

    // reset: integrate a 1 cm error for a second (small enough for the rotors to give every
    // command, so the integral runs), reset, and answer as a fresh controller does.
    let away = Trajectory::new(ReferenceSpec::Hover {
        position_m: [0.01, -0.01, 0.01],
        yaw_rad: 0.0,
    });
    let mut used = Pid::new(gains, &VEHICLE);
    for k in 0..500 {
        let t = k as f64 * DT;
        used.update(&input(t, &hover, &away.sample(t)));
    }
    let r = away.sample(0.0);
    let fresh = Pid::new(gains, &VEHICLE).update(&input(0.0, &hover, &r));
    let wound = used.clone().update(&input(0.0, &hover, &r));
    assert!(
        (wound.wrench.thrust_n - fresh.wrench.thrust_n).abs() > 1e-3,
        "the integral ran"
    );
    used.reset();
    let again = used.update(&input(0.0, &hover, &r));
    assert_eq!(again.wrench, fresh.wrench);
}
