//! The classical baseline: cascaded position PID and quaternion attitude PD.

use nalgebra::Vector3;
use scenario::VehicleParams;

use crate::gains::PidGains;
use crate::model::NominalModel;
use plant::{Mixer, attitude};

use crate::{ControlInput, ControlOutput, Controller, thrust_and_attitude};

/// Position PID with acceleration feed-forward and hover-thrust compensation, feeding a
/// quaternion attitude PD (the structure of PX4's multicopter cascade, without its rate loop).
/// It knows the nominal mass and inertia but none of the drag, gyroscopic or friction terms.
#[derive(Debug, Clone)]
pub struct Pid {
    gains: PidGains,
    model: NominalModel,
    integral: Vector3<f64>,
    max_tilt_tan: f64,
    /// The nominal vehicle's rotors: whether a command can be given as computed.
    mixer: Mixer,
    anti_windup: bool,
}

impl Pid {
    pub fn new(gains: PidGains, vehicle: &VehicleParams) -> Pid {
        Pid {
            max_tilt_tan: gains.limits.max_tilt_tan(),
            gains,
            model: NominalModel::new(vehicle),
            integral: Vector3::zeros(),
            mixer: Mixer::new(vehicle),
            anti_windup: true,
        }
    }

    /// Turns the conditional integration off (`false`): the integral then advances every
    /// period, saturated or not (it is still clamped to `integral_limit_m_s`). For comparisons.
    pub fn with_anti_windup(mut self, on: bool) -> Pid {
        self.anti_windup = on;
        self
    }
}

impl Controller for Pid {
    fn update(&mut self, input: &ControlInput) -> ControlOutput {
        let (s, r, dt) = (input.state, input.reference, input.dt_s);
        let g = &self.gains;
        let e = r.position_m - s.position_m;
        let e_dot = r.velocity_m_s - s.velocity_m_s;
        let limit = Vector3::from(g.position.integral_limit_m_s);
        let held = self.integral;
        self.integral = (self.integral + e * dt).zip_map(&limit, |v, l| v.clamp(-l, l));
        let accel = r.acceleration_m_s2
            + Vector3::from(g.position.kp).component_mul(&e)
            + Vector3::from(g.position.kd).component_mul(&e_dot)
            + Vector3::from(g.position.ki).component_mul(&self.integral);
        let force =
            (accel + Vector3::new(0.0, 0.0, self.model.gravity_m_s2())) * self.model.mass_kg;
        let (thrust, setpoint) = thrust_and_attitude(&force, r.yaw_rad, self.max_tilt_tan);

        // -2ε is the rotation vector from the actual to the desired attitude, for small errors.
        let qe = attitude::error(&s.attitude, &setpoint);
        let angle_error = -2.0 * qe.imag();
        let angular_accel = Vector3::from(g.attitude.kp).component_mul(&angle_error)
            - Vector3::from(g.attitude.kd).component_mul(&s.body_rate_rad_s);
        let torque = self.model.inertia.component_mul(&angular_accel);
        let wrench = plant::Wrench::new(thrust, torque);
        // Conditional integration: the period's integral step is taken back while the nominal
        // rotors cannot give the command, so the integral does not wind up during saturation.
        if self.anti_windup && !self.mixer.is_feasible(&wrench) {
            self.integral = held;
        }
        ControlOutput {
            wrench,
            attitude_setpoint: setpoint,
            telemetry: None,
        }
    }

    fn reset(&mut self) {
        self.integral = Vector3::zeros();
    }
}
