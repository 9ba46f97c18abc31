//! The vehicle's physical parameters: the paper's Table VI plus the values it leaves open.

use serde::{Deserialize, Serialize};

use crate::ranges::{
    ARM_M, DRAG_TORQUE_COEFF_N_M_S2, GRAVITY_M_S2, INERTIA_KG_M2, MASS_KG, MOTOR_TIME_CONSTANT_S,
    ROTATIONAL_DRAG_N_M_S, ROTOR_INERTIA_KG_M2, ROTOR_SPEED_RAD_S, THRUST_COEFF_N_S2,
    TRANSLATIONAL_DRAG,
};
use crate::{Check, ConfigError, Validate};

/// How translational drag depends on the velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DragModel {
    /// `F = -C v` per world axis, `C` in N s/m (the paper's eq. 14).
    Linear,
    /// `F = -C |v| v` per world axis, `C` in N s²/m² (the paper's eq. 7, made sign-correct).
    Quadratic,
}

/// Translational drag: model and per-axis coefficients (world x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TranslationalDrag {
    pub model: DragModel,
    /// N s/m for [`DragModel::Linear`], N s²/m² for [`DragModel::Quadratic`].
    pub coefficients: [f64; 3],
}

/// Physical parameters of a quadrotor in the paper's X layout (eq. 15).
///
/// Rotor `i` sits at body `(x, y)`: 1 `(-, +)`, 2 `(-, -)`, 3 `(+, -)`, 4 `(+, +)`, each
/// `arm_m` from the roll and pitch axes; rotors 1 and 3 spin counter-clockwise seen from above,
/// 2 and 4 clockwise (what eq. 15's yaw row implies). See `docs/model.md`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub gravity_m_s2: f64,
    /// Diagonal of the body inertia `J`: `[Jxx, Jyy, Jzz]`.
    pub inertia_kg_m2: [f64; 3],
    /// The moment arm `l` of eq. 15: distance from each rotor to the roll and pitch axes.
    pub arm_m: f64,
    /// `kf`: rotor thrust `kf Ω²`.
    pub thrust_coeff_n_s2: f64,
    /// `d`: rotor drag torque `d Ω²`.
    pub drag_torque_coeff_n_m_s2: f64,
    /// `J_p`: inertia of one rotor (propeller and motor bell) about its spin axis.
    pub rotor_inertia_kg_m2: f64,
    pub drag: TranslationalDrag,
    /// `C_a`: aerodynamic friction moment `-C_a ω` per body axis.
    pub rotational_drag_n_m_s: [f64; 3],
    pub rotor_speed_min_rad_s: f64,
    pub rotor_speed_max_rad_s: f64,
    /// First-order motor lag; `0` means the rotors reach their commanded speed at once.
    pub motor_time_constant_s: f64,
}

impl VehicleParams {
    /// Table VI of the paper, with the open values chosen in `docs/model.md`.
    pub const PAPER: VehicleParams = VehicleParams {
        mass_kg: 1.0,
        gravity_m_s2: 9.81,
        inertia_kg_m2: [8.1e-3, 8.1e-3, 14.23e-3],
        arm_m: 0.24,
        thrust_coeff_n_s2: 54.2e-6,
        drag_torque_coeff_n_m_s2: 1.1e-6,
        rotor_inertia_kg_m2: 104e-6,
        drag: TranslationalDrag {
            model: DragModel::Linear,
            coefficients: [0.25, 0.25, 0.25],
        },
        rotational_drag_n_m_s: [0.01, 0.01, 0.01],
        rotor_speed_min_rad_s: 0.0,
        rotor_speed_max_rad_s: 450.0,
        motor_time_constant_s: 0.0,
    };

    /// Rotor speed at which four rotors carry the weight, rad/s.
    pub fn hover_rotor_speed_rad_s(&self) -> f64 {
        (self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff_n_s2)).sqrt()
    }

    /// Largest total thrust the rotors can give, N.
    pub fn max_thrust_n(&self) -> f64 {
        4.0 * self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s.powi(2)
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::PAPER
    }
}

impl Validate for VehicleParams {
    fn validate(&self, c: &mut Check) -> Result<(), ConfigError> {
        c.within("mass_kg", self.mass_kg, MASS_KG)?;
        c.within("gravity_m_s2", self.gravity_m_s2, GRAVITY_M_S2)?;
        c.each_within("inertia_kg_m2", &self.inertia_kg_m2, INERTIA_KG_M2)?;
        c.within("arm_m", self.arm_m, ARM_M)?;
        c.within(
            "thrust_coeff_n_s2",
            self.thrust_coeff_n_s2,
            THRUST_COEFF_N_S2,
        )?;
        c.within(
            "drag_torque_coeff_n_m_s2",
            self.drag_torque_coeff_n_m_s2,
            DRAG_TORQUE_COEFF_N_M_S2,
        )?;
        c.within(
            "rotor_inertia_kg_m2",
            self.rotor_inertia_kg_m2,
            ROTOR_INERTIA_KG_M2,
        )?;
        c.each_within(
            "drag.coefficients",
            &self.drag.coefficients,
            TRANSLATIONAL_DRAG,
        )?;
        c.each_within(
            "rotational_drag_n_m_s",
            &self.rotational_drag_n_m_s,
            ROTATIONAL_DRAG_N_M_S,
        )?;
        c.within(
            "rotor_speed_min_rad_s",
            self.rotor_speed_min_rad_s,
            ROTOR_SPEED_RAD_S,
        )?;
        c.within(
            "rotor_speed_max_rad_s",
            self.rotor_speed_max_rad_s,
            ROTOR_SPEED_RAD_S,
        )?;
        if self.rotor_speed_max_rad_s <= self.rotor_speed_min_rad_s {
            return Err(c.invalid(
                "rotor_speed_max_rad_s",
                format!(
                    "must exceed rotor_speed_min_rad_s ({}), got {}",
                    self.rotor_speed_min_rad_s, self.rotor_speed_max_rad_s
                ),
            ));
        }
        c.within(
            "motor_time_constant_s",
            self.motor_time_constant_s,
            MOTOR_TIME_CONSTANT_S,
        )
    }
}
