//! Bad input at the physical edge: every scenario field has an accepted range
//! (`scenario::ranges`, `docs/model.md`), values outside it are rejected naming the field, and
//! the shipped scenarios, the boundary values and every real quadrotor's parameters pass.

use scenario::ranges::{self, Range};
use scenario::{Check, ConfigError, Disturbance, ReferenceSpec, Scenario, Validate};

fn nominal() -> Scenario {
    Scenario::builtin("nominal").unwrap()
}

fn check(s: &Scenario) -> Result<(), ConfigError> {
    s.validate(&mut Check::new("test"))
}

fn nominal_toml_with(from: &str, to: &str) -> Result<Scenario, ConfigError> {
    let text = include_str!("../../scenarios/nominal.toml");
    assert!(text.contains(from), "{from}");
    Scenario::from_toml(&text.replacen(from, to, 1), "edited.toml")
}

#[test]
fn every_shipped_scenario_loads() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios");
    let mut loaded = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        // A distribution of scenarios, not a scenario: `monte_carlo.rs` tests its loading.
        let distribution = path.file_name().is_some_and(|n| n == "monte-carlo.toml");
        if !distribution && path.extension().is_some_and(|e| e == "toml") {
            Scenario::load(path.to_str().unwrap())
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            loaded += 1;
        }
    }
    assert_eq!(loaded, scenario::BUILTIN_NAMES.len());
    for name in scenario::BUILTIN_NAMES {
        Scenario::builtin(name).unwrap();
    }
}

#[test]
fn the_absurd_values_of_issue_10_are_rejected_with_their_field() {
    let cases = [
        (
            "gravity_m_s2 = 9.81",
            "gravity_m_s2 = 1e300",
            "vehicle.gravity_m_s2",
        ),
        (
            "gravity_m_s2 = 9.81",
            "gravity_m_s2 = 0.0",
            "vehicle.gravity_m_s2",
        ),
        ("radius_m = 1.0", "radius_m = 1e308", "reference.radius_m"),
        (
            "inertia_kg_m2 = [8.1e-3, 8.1e-3, 14.23e-3]",
            "inertia_kg_m2 = [8.1e-3, 8.1e-3, 1e-300]",
            "vehicle.inertia_kg_m2[2]",
        ),
        ("duration_s = 10.0", "duration_s = 1e12", "duration_s"),
        (
            "mass_kg = 1.0\ngravity",
            "mass_kg = 1e4\ngravity",
            "vehicle.mass_kg",
        ),
    ];
    for (from, to, field) in cases {
        let err = nominal_toml_with(from, to).unwrap_err();
        assert_eq!(err.field(), Some(field), "{to}: {err}");
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("`{field}`")) && msg.contains("must be within"),
            "{msg}"
        );
    }
    let err = nominal_toml_with("gravity_m_s2 = 9.81", "gravity_m_s2 = 1e300").unwrap_err();
    assert_eq!(
        err.to_string(),
        "edited.toml: field `vehicle.gravity_m_s2` must be within (0, 100] m/s², got 1e300"
    );
}

#[test]
fn duration_override_is_at_most_a_day() {
    let day = nominal().with_duration(86_400.0).unwrap();
    assert_eq!(day.steps(), 43_200_000);
    for too_long in [86_400.002, 1e12, f64::INFINITY] {
        let err = nominal().with_duration(too_long).unwrap_err();
        assert_eq!(err.field(), Some("duration_s"), "{too_long}: {err}");
    }
    let err = nominal().with_duration(1e12).unwrap_err();
    assert!(err.to_string().contains("(0, 86400] s"), "{err}");
}

/// A field, its range and how to set it on a scenario.
struct Case {
    field: &'static str,
    range: Range,
    set: fn(&mut Scenario, f64),
    /// Values just inside the range: its bounds (the smallest positive one for an exclusive
    /// lower bound), unless the field's other rules need another.
    inside: [f64; 2],
}

fn case(field: &'static str, range: Range, set: fn(&mut Scenario, f64)) -> Case {
    let low = if range.min_exclusive {
        range.min.next_up()
    } else {
        range.min
    };
    Case {
        field,
        range,
        set,
        inside: [low, range.max],
    }
}

fn helix(s: &mut Scenario) -> (&mut f64, &mut f64, &mut f64, &mut f64) {
    match &mut s.reference {
        ReferenceSpec::Helix {
            radius_m,
            angular_rate_rad_s,
            climb_rate_m_s,
            yaw_rad,
        } => (radius_m, angular_rate_rad_s, climb_rate_m_s, yaw_rad),
        _ => unreachable!("the nominal reference is the helix"),
    }
}

fn disturbance(s: &mut Scenario) -> (&mut [f64; 3], &mut [f64; 3], &mut f64) {
    if s.disturbance == Disturbance::None {
        s.disturbance = Disturbance::PAPER;
    }
    match &mut s.disturbance {
        Disturbance::OneMinusCos {
            linear_m_s2,
            angular_rad_s2,
            frequency_rad_s,
        } => (linear_m_s2, angular_rad_s2, frequency_rad_s),
        Disturbance::None => unreachable!(),
    }
}

fn hover(s: &mut Scenario) -> (&mut [f64; 3], &mut f64) {
    s.reference = ReferenceSpec::Hover {
        position_m: [0.0, 0.0, 1.0],
        yaw_rad: 0.0,
    };
    match &mut s.reference {
        ReferenceSpec::Hover {
            position_m,
            yaw_rad,
        } => (position_m, yaw_rad),
        _ => unreachable!(),
    }
}

fn step(s: &mut Scenario) -> (&mut [f64; 3], &mut f64) {
    s.reference = ReferenceSpec::Step {
        from_m: [0.0; 3],
        to_m: [1.0, 0.0, 1.0],
        at_s: 1.0,
        yaw_rad: 0.0,
    };
    match &mut s.reference {
        ReferenceSpec::Step { to_m, at_s, .. } => (to_m, at_s),
        _ => unreachable!(),
    }
}

fn figure_eight(s: &mut Scenario) -> (&mut [f64; 2], &mut f64, &mut f64) {
    s.reference = ReferenceSpec::FigureEight {
        amplitude_m: [2.0, 1.0],
        period_s: 10.0,
        altitude_m: 1.0,
        yaw_rad: 0.0,
    };
    match &mut s.reference {
        ReferenceSpec::FigureEight {
            amplitude_m,
            period_s,
            altitude_m,
            ..
        } => (amplitude_m, period_s, altitude_m),
        _ => unreachable!(),
    }
}

fn cases() -> Vec<Case> {
    use ranges::*;
    let mut duration = case("duration_s", DURATION_S, |s, v| s.duration_s = v);
    // The duration must also be a whole number of periods: the shortest is one period.
    duration.inside[0] = nominal().dt_s;
    let mut rotor_min = case(
        "vehicle.rotor_speed_min_rad_s",
        ROTOR_SPEED_RAD_S,
        |s, v| {
            s.vehicle.rotor_speed_min_rad_s = v;
            s.vehicle.rotor_speed_max_rad_s = ROTOR_SPEED_RAD_S.max;
        },
    );
    // The minimum must stay below the maximum.
    rotor_min.inside[1] = ROTOR_SPEED_RAD_S.max.next_down();
    let mut rotor_max = case(
        "vehicle.rotor_speed_max_rad_s",
        ROTOR_SPEED_RAD_S,
        |s, v| {
            s.vehicle.rotor_speed_min_rad_s = 0.0;
            s.vehicle.rotor_speed_max_rad_s = v;
        },
    );
    rotor_max.inside[0] = ROTOR_SPEED_RAD_S.min.next_up();
    vec![
        duration,
        case("dt_s", DT_S, |s, v| s.dt_s = v),
        case("vehicle.mass_kg", MASS_KG, |s, v| s.vehicle.mass_kg = v),
        case("vehicle.gravity_m_s2", GRAVITY_M_S2, |s, v| {
            s.vehicle.gravity_m_s2 = v
        }),
        case("vehicle.inertia_kg_m2[0]", INERTIA_KG_M2, |s, v| {
            s.vehicle.inertia_kg_m2[0] = v
        }),
        case("vehicle.inertia_kg_m2[2]", INERTIA_KG_M2, |s, v| {
            s.vehicle.inertia_kg_m2[2] = v
        }),
        case("vehicle.arm_m", ARM_M, |s, v| s.vehicle.arm_m = v),
        case("vehicle.thrust_coeff_n_s2", THRUST_COEFF_N_S2, |s, v| {
            s.vehicle.thrust_coeff_n_s2 = v
        }),
        case(
            "vehicle.drag_torque_coeff_n_m_s2",
            DRAG_TORQUE_COEFF_N_M_S2,
            |s, v| s.vehicle.drag_torque_coeff_n_m_s2 = v,
        ),
        case(
            "vehicle.rotor_inertia_kg_m2",
            ROTOR_INERTIA_KG_M2,
            |s, v| s.vehicle.rotor_inertia_kg_m2 = v,
        ),
        case(
            "vehicle.drag.coefficients[1]",
            TRANSLATIONAL_DRAG,
            |s, v| s.vehicle.drag.coefficients[1] = v,
        ),
        case(
            "vehicle.rotational_drag_n_m_s[0]",
            ROTATIONAL_DRAG_N_M_S,
            |s, v| s.vehicle.rotational_drag_n_m_s[0] = v,
        ),
        rotor_min,
        rotor_max,
        case(
            "vehicle.motor_time_constant_s",
            MOTOR_TIME_CONSTANT_S,
            |s, v| s.vehicle.motor_time_constant_s = v,
        ),
        case("variation.mass_kg", MASS_KG, |s, v| s.variation.mass_kg = v),
        case(
            "disturbance.linear_m_s2[2]",
            DISTURBANCE_LINEAR_M_S2,
            |s, v| disturbance(s).0[2] = v,
        ),
        case(
            "disturbance.angular_rad_s2[0]",
            DISTURBANCE_ANGULAR_RAD_S2,
            |s, v| disturbance(s).1[0] = v,
        ),
        case(
            "disturbance.frequency_rad_s",
            DISTURBANCE_FREQUENCY_RAD_S,
            |s, v| *disturbance(s).2 = v,
        ),
        case("reference.radius_m", EXTENT_M, |s, v| *helix(s).0 = v),
        case(
            "reference.angular_rate_rad_s",
            ANGULAR_RATE_RAD_S,
            |s, v| *helix(s).1 = v,
        ),
        case("reference.climb_rate_m_s", SPEED_M_S, |s, v| {
            *helix(s).2 = v
        }),
        case("reference.yaw_rad", YAW_RAD, |s, v| *helix(s).3 = v),
        case("reference.position_m[1]", POSITION_M, |s, v| {
            hover(s).0[1] = v
        }),
        case("reference.yaw_rad", YAW_RAD, |s, v| *hover(s).1 = v),
        case("reference.to_m[2]", POSITION_M, |s, v| step(s).0[2] = v),
        case("reference.at_s", STEP_TIME_S, |s, v| *step(s).1 = v),
        case("reference.amplitude_m[0]", EXTENT_M, |s, v| {
            figure_eight(s).0[0] = v
        }),
        case("reference.period_s", PERIOD_S, |s, v| {
            *figure_eight(s).1 = v
        }),
        case("reference.altitude_m", POSITION_M, |s, v| {
            *figure_eight(s).2 = v
        }),
        case("initial.position_m[0]", POSITION_M, |s, v| {
            s.initial.position_m[0] = v
        }),
        case("initial.velocity_m_s[1]", SPEED_M_S, |s, v| {
            s.initial.velocity_m_s[1] = v
        }),
        case("initial.yaw_rad", YAW_RAD, |s, v| s.initial.yaw_rad = v),
    ]
}

#[test]
fn values_just_inside_every_range_are_accepted() {
    for c in cases() {
        for v in c.inside {
            let mut s = nominal();
            (c.set)(&mut s, v);
            check(&s).unwrap_or_else(|e| panic!("{} = {v} within {}: {e}", c.field, c.range));
        }
    }
}

#[test]
fn values_just_outside_every_range_are_rejected_with_their_field() {
    for c in cases() {
        let below = if c.range.min_exclusive {
            c.range.min
        } else {
            c.range.min.next_down()
        };
        for v in [
            below,
            c.range.max.next_up(),
            1e300,
            -1e300,
            1e-300,
            f64::NAN,
        ] {
            if c.range.contains(v) {
                continue;
            }
            let mut s = nominal();
            (c.set)(&mut s, v);
            let err = check(&s).expect_err(&format!("{} = {v} outside {}", c.field, c.range));
            assert_eq!(err.field(), Some(c.field), "{v}: {err}");
        }
    }
}

#[test]
fn every_real_quadrotor_from_a_crazyflie_to_100_kg_is_accepted() {
    let mut crazyflie = nominal();
    // Crazyflie 2.1 (Förster 2015, Bitcraze): 27 g, kf = 3.16e-10 N/rpm², d = 7.94e-12 N m/rpm².
    let v = &mut crazyflie.vehicle;
    v.mass_kg = 0.027;
    v.inertia_kg_m2 = [1.4e-5, 1.4e-5, 2.17e-5];
    v.arm_m = 0.0325;
    v.thrust_coeff_n_s2 = 2.88e-8;
    v.drag_torque_coeff_n_m_s2 = 7.24e-10;
    v.rotor_inertia_kg_m2 = 1e-8;
    v.rotor_speed_max_rad_s = 2_600.0;
    v.motor_time_constant_s = 0.02;
    crazyflie.variation.mass_kg = 0.027;
    check(&crazyflie).unwrap();

    let mut heavy = nominal();
    // A 100 kg octocopter-class lifter reduced to four rotors: 1.5 m moment arm, slow big
    // rotors.
    let v = &mut heavy.vehicle;
    v.mass_kg = 100.0;
    v.inertia_kg_m2 = [60.0, 60.0, 110.0];
    v.arm_m = 1.5;
    v.thrust_coeff_n_s2 = 0.07;
    v.drag_torque_coeff_n_m_s2 = 2e-3;
    v.rotor_inertia_kg_m2 = 0.2;
    v.rotor_speed_max_rad_s = 120.0;
    v.motor_time_constant_s = 0.3;
    heavy.variation.mass_kg = 150.0;
    check(&heavy).unwrap();
}

#[test]
fn only_a_regular_file_is_read_so_a_fifo_cannot_block_the_launch() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let fifo = dir.join("fifo.toml");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    // Opening the FIFO would block until a writer came: none ever does.
    let fifo_err = Scenario::load(fifo.to_str().unwrap()).unwrap_err();
    let dir_err = Scenario::load(dir.join(".").to_str().unwrap()).unwrap_err();
    for err in [fifo_err, dir_err] {
        assert!(err.to_string().contains("not a regular file"), "{err}");
    }
}

#[test]
fn a_name_is_short_and_printable_and_a_file_is_small() {
    let at_limit = "n".repeat(ranges::NAME_CHARS);
    let name_line = |name: &str| format!("name = {}", toml::Value::String(name.to_string()));
    assert!(nominal_toml_with("name = \"nominal\"", &name_line(&at_limit)).is_ok());
    assert!(nominal_toml_with("name = \"nominal\"", &name_line("mass-inertial_2.b")).is_ok());
    for (name, why) in [
        (format!("{at_limit}n"), "at most 64 characters"),
        ("x".repeat(5 << 20), "at most 64 characters"),
        ("tab\tname".to_string(), "ASCII letters"),
        // It names files: no way out of the output directory, no hidden file.
        ("../../escape".to_string(), "ASCII letters"),
        ("a/b".to_string(), "ASCII letters"),
        (".hidden".to_string(), "not starting with `.`"),
        ("r\u{202e}txt".to_string(), "ASCII letters"),
    ] {
        let err = nominal_toml_with("name = \"nominal\"", &name_line(&name)).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("`name`") && text.contains(why), "{text}");
    }

    // A file above the limit is refused before it is read, whatever it holds.
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let big = dir.join("big.toml");
    let text = include_str!("../../scenarios/nominal.toml");
    let padding = "#".repeat(ranges::CONFIG_FILE_BYTES as usize - text.len());
    std::fs::write(&big, format!("{text}{padding}")).unwrap();
    let at_limit_loads = Scenario::load(big.to_str().unwrap());
    std::fs::write(&big, format!("{text}{padding}#")).unwrap();
    let above_err = Scenario::load(big.to_str().unwrap()).unwrap_err();
    assert!(at_limit_loads.is_ok(), "{:?}", at_limit_loads.err());
    assert!(
        above_err
            .to_string()
            .contains("a configuration file may have"),
        "{above_err}"
    );
}

#[test]
fn a_flight_is_at_least_one_period() {
    // 1e-9 s passed the whole-number check (its rounding tolerance) and flew no period.
    for d in [1e-9, 1e-300] {
        let err = nominal().with_duration(d).unwrap_err().to_string();
        assert!(err.contains("at least one period"), "{err}");
    }
    assert_eq!(nominal().with_duration(0.002).unwrap().steps(), 1);
}
