//! The paper's adaptive super-twisting sliding mode controller (Sec. III), position and attitude.

use nalgebra::Vector3;
use plant::Mixer;
use scenario::VehicleParams;

use crate::gains::AstsmcGains;
use crate::model::NominalModel;
use crate::{
    AdaptiveSuperTwisting, ControlInput, ControlOutput, Controller, Telemetry, thrust_and_attitude,
};

/// The scalar part of the error quaternion is floored here before `G(q_e)` is inverted: `G` is
/// singular only for a 180° error, where any torque direction is as good as another.
const ETA_FLOOR: f64 = 0.1;

/// Adaptive super-twisting SMC. Position (world x, y, z) and attitude (error quaternion q1, q2,
/// q3) each use the surface `σ = λ e + c ė` with `e` = desired - actual (eq. 23, 32); the
/// equivalent control makes `σ̇ = 0` exactly on the nominal model and the super-twisting term
/// makes `σ̇ = u_st`. See `docs/model.md` for the derivation.
#[derive(Debug, Clone)]
pub struct Astsmc {
    gains: AstsmcGains,
    model: NominalModel,
    position: [AdaptiveSuperTwisting; 3],
    attitude: [AdaptiveSuperTwisting; 3],
    max_tilt_tan: f64,
    /// The nominal vehicle's rotors: whether a command can be given as computed.
    mixer: Mixer,
    anti_windup: bool,
    /// Control periods whose command the nominal rotors could not give.
    saturated_periods: u64,
}

impl Astsmc {
    pub fn new(gains: AstsmcGains, vehicle: &VehicleParams) -> Astsmc {
        let st = |s: &crate::gains::SurfaceGains, i: usize| {
            AdaptiveSuperTwisting::new(s.alpha[i], s.beta[i], gains.adaptation)
        };
        Astsmc {
            position: [0, 1, 2].map(|i| st(&gains.position, i)),
            attitude: [0, 1, 2].map(|i| st(&gains.attitude, i)),
            model: NominalModel::new(vehicle),
            max_tilt_tan: gains.limits.max_tilt_tan(),
            mixer: Mixer::new(vehicle),
            anti_windup: true,
            saturated_periods: 0,
            gains,
        }
    }

    /// Turns the conditional integration off (`false`): the super-twisting integrators and
    /// adaptive gains then advance every period, saturated or not, as before it was added. For
    /// comparisons; the controller has it on.
    pub fn with_anti_windup(mut self, on: bool) -> Astsmc {
        self.anti_windup = on;
        self
    }

    /// Control periods so far whose command the nominal vehicle's rotors could not give, and
    /// during which the integrators held (with the anti-windup on).
    pub fn saturated_periods(&self) -> u64 {
        self.saturated_periods
    }

    pub fn gains(&self) -> &AstsmcGains {
        &self.gains
    }
}

impl Controller for Astsmc {
    fn update(&mut self, input: &ControlInput) -> ControlOutput {
        let (s, r, dt) = (input.state, input.reference, input.dt_s);
        let m = &self.model;
        let mut telemetry = Telemetry::default();

        // Position: σ̇ = λ ė + c (ẍd - ẍ) with m ẍ = F - C_d(v) - m g e3, so
        // F = m (ẍd + (λ/c) ė - u/c + g e3) + C_d(v) gives σ̇ = u.
        let (pg, e, e_dot) = (
            &self.gains.position,
            r.position_m - s.position_m,
            r.velocity_m_s - s.velocity_m_s,
        );
        let mut accel = Vector3::zeros();
        for i in 0..3 {
            let sigma = pg.lambda[i] * e[i] + pg.c[i] * e_dot[i];
            let u = self.position[i].output(sigma);
            accel[i] = r.acceleration_m_s2[i] + (pg.lambda[i] * e_dot[i] - u) / pg.c[i];
            telemetry.sigma[i] = sigma;
        }
        let force = m.force_for(&accel, &s.velocity_m_s);
        let (thrust, setpoint) = thrust_and_attitude(&force, r.yaw_rad, self.max_tilt_tan);

        // Attitude on the error quaternion q_e = q_d* ⊗ q = (η, ε), with ω_d = 0 over a period:
        // ε̇ = ½ G ω with G = η I + [ε×], and e = -ε is the paper's q_d - q.
        let qe = plant::attitude::error(&s.attitude, &setpoint);
        let (eta, eps, w) = (qe.w, qe.imag(), s.body_rate_rad_s);
        let eps_dot = 0.5 * (w * eta + eps.cross(&w));
        let ag = &self.gains.attitude;
        let mut eps_ddot = Vector3::zeros();
        for i in 0..3 {
            let (err, err_dot) = (-eps[i], -eps_dot[i]);
            let sigma = ag.lambda[i] * err + ag.c[i] * err_dot;
            let u = self.attitude[i].output(sigma);
            // σ̇ = λ ė + c ë = u.
            eps_ddot[i] = -(u - ag.lambda[i] * err_dot) / ag.c[i];
            telemetry.sigma[3 + i] = sigma;
        }
        // ε̈ = ½ (Ġ ω + G ω̇), Ġ = η̇ I + [ε̇×], η̇ = -½ εᵀω: solve for ω̇.
        let eta_dot = -0.5 * eps.dot(&w);
        let rhs = 2.0 * eps_ddot - (w * eta_dot + eps_dot.cross(&w));
        let angular_accel = g_inverse_times(eta, &eps, &rhs);
        let torque = m.torque_for(&angular_accel, &w, &s.rotor_speed_rad_s);
        let wrench = plant::Wrench::new(thrust, torque);

        // Conditional integration: while the nominal rotors cannot give this wrench (the plant's
        // allocation then gives up some of it), v and α hold, so they do not wind up on an error
        // the motors cannot correct and the return from saturation has no overshoot to unwind.
        let saturated = !self.mixer.is_feasible(&wrench);
        self.saturated_periods += u64::from(saturated);
        if !(saturated && self.anti_windup) {
            for i in 0..3 {
                self.position[i].advance(telemetry.sigma[i], dt);
                self.attitude[i].advance(telemetry.sigma[3 + i], dt);
            }
        }

        for i in 0..3 {
            telemetry.alpha[i] = self.position[i].alpha();
            telemetry.beta[i] = self.position[i].beta();
            telemetry.alpha[3 + i] = self.attitude[i].alpha();
            telemetry.beta[3 + i] = self.attitude[i].beta();
        }
        ControlOutput {
            wrench,
            attitude_setpoint: setpoint,
            telemetry: Some(telemetry),
        }
    }

    fn reset(&mut self) {
        self.position
            .iter_mut()
            .for_each(AdaptiveSuperTwisting::reset);
        self.attitude
            .iter_mut()
            .for_each(AdaptiveSuperTwisting::reset);
        self.saturated_periods = 0;
    }
}

/// `(η I + [ε×])⁻¹ x = (η² x + ε (εᵀx) - η ε × x) / (η (η² + |ε|²))`, with `η` floored.
#[inline]
fn g_inverse_times(eta: f64, eps: &Vector3<f64>, x: &Vector3<f64>) -> Vector3<f64> {
    let eta = eta.max(ETA_FLOOR);
    (x * (eta * eta) + eps * eps.dot(x) - eps.cross(x) * eta)
        / (eta * (eta * eta + eps.norm_squared()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControllerKind, Gains, ReferencePoint};
    use nalgebra::Quaternion;
    use plant::State;

    fn gains() -> AstsmcGains {
        let Gains::Astsmc(mut g) = Gains::load(ControllerKind::Astsmc, None).unwrap() else {
            unreachable!("ASTSMC defaults")
        };
        // A value of its own per channel, and no adaptation, so that each stays put.
        g.position.alpha = [1.1, 1.2, 1.3];
        g.position.beta = [0.11, 0.12, 0.13];
        g.attitude.alpha = [2.1, 2.2, 2.3];
        g.attitude.beta = [0.21, 0.22, 0.23];
        g.adaptation.omega = 0.0;
        g.adaptation.eta = 0.0;
        g
    }

    fn hover() -> State {
        let v = VehicleParams::PAPER;
        let at_rest = scenario::InitialState {
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            yaw_rad: 0.0,
        };
        State::from_initial(&at_rest, v.hover_rotor_speed_rad_s())
    }

    fn towards(position_m: [f64; 3]) -> ReferencePoint {
        ReferencePoint {
            position_m: position_m.into(),
            velocity_m_s: Vector3::zeros(),
            acceleration_m_s2: Vector3::zeros(),
            jerk_m_s3: Vector3::zeros(),
            yaw_rad: 0.0,
        }
    }

    fn update(c: &mut Astsmc, s: &State, r: &ReferencePoint) -> ControlOutput {
        c.update(&ControlInput {
            t_s: 0.0,
            dt_s: 0.002,
            state: s,
            reference: r,
        })
    }

    #[test]
    fn telemetry_gives_each_channel_its_own_gains_and_the_gains_are_the_given_ones() {
        let mut c = Astsmc::new(gains(), &VehicleParams::PAPER);
        assert_eq!(c.gains(), &gains());
        let t = update(&mut c, &hover(), &towards([0.1, -0.2, 0.3]))
            .telemetry
            .unwrap();
        let close = |a: [f64; 6], b: [f64; 6]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-15);
        assert!(
            close(t.alpha, [1.1, 1.2, 1.3, 2.1, 2.2, 2.3]),
            "{:?}",
            t.alpha
        );
        // β = 2 ε α with ε = β(0) / 2α(0): β(0) again, up to rounding.
        assert!(
            close(t.beta, [0.11, 0.12, 0.13, 0.21, 0.22, 0.23]),
            "{:?}",
            t.beta
        );
    }

    #[test]
    fn saturated_periods_are_counted_and_reset_forgets_the_flight() {
        let v = VehicleParams::PAPER;
        let (s, near, far) = (
            hover(),
            towards([0.01, 0.0, 0.0]),
            towards([0.0, 0.0, 500.0]),
        );
        let mut c = Astsmc::new(gains(), &v);
        for _ in 0..3 {
            update(&mut c, &s, &near);
        }
        assert_eq!(c.saturated_periods(), 0, "a 1 cm step is feasible");
        // 500 m above: the thrust asked for is beyond the rotors'.
        for _ in 0..7 {
            update(&mut c, &s, &far);
        }
        assert_eq!(c.saturated_periods(), 7);
        // After a reset it answers as a fresh controller does.
        for _ in 0..50 {
            update(&mut c, &s, &near);
        }
        c.reset();
        assert_eq!(c.saturated_periods(), 0);
        let fresh = update(&mut Astsmc::new(gains(), &v), &s, &near);
        assert_eq!(update(&mut c, &s, &near).wrench, fresh.wrench);
    }

    #[test]
    fn g_inverse_inverts_g() {
        let q = Quaternion::new(0.8, 0.3, -0.4, 0.331_662_479_035_54).normalize();
        let (eta, eps) = (q.w, q.imag());
        let x = Vector3::new(0.3, -1.2, 2.0);
        let gx = x * eta + eps.cross(&x);
        assert!((g_inverse_times(eta, &eps, &gx) - x).norm() < 1e-12);
    }

    #[test]
    fn near_a_half_turn_g_is_inverted_with_its_floored_scalar_part() {
        // η = 0.05 is floored to 0.1: the inverse is that of 0.1 I + [ε×], for which
        // η² + |ε|² is no longer 1.
        let q = Quaternion::new(0.05, 0.6, -0.7, 0.0).normalize();
        let (eta, eps) = (q.w, q.imag());
        let x = Vector3::new(0.3, -1.2, 2.0);
        let gx = x * ETA_FLOOR + eps.cross(&x);
        assert!((g_inverse_times(eta, &eps, &gx) - x).norm() < 1e-12);
    }
}
