//! The nominal vehicle model a controller designs with (the paper's `m = 1 kg`, Table VI).

use nalgebra::{Vector3, Vector4};
use scenario::{DragModel, VehicleParams};

/// The terms of the plant's equations that model-based controllers invert.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NominalModel {
    pub mass_kg: f64,
    gravity_m_s2: f64,
    pub inertia: Vector3<f64>,
    rotor_inertia: f64,
    drag_model: DragModel,
    drag: Vector3<f64>,
    pub rotational_drag: Vector3<f64>,
}

impl NominalModel {
    pub fn new(v: &VehicleParams) -> NominalModel {
        NominalModel {
            mass_kg: v.mass_kg,
            gravity_m_s2: v.gravity_m_s2,
            inertia: Vector3::from(v.inertia_kg_m2),
            rotor_inertia: v.rotor_inertia_kg_m2,
            drag_model: v.drag.model,
            drag: Vector3::from(v.drag.coefficients),
            rotational_drag: Vector3::from(v.rotational_drag_n_m_s),
        }
    }

    pub fn gravity_m_s2(&self) -> f64 {
        self.gravity_m_s2
    }

    /// Translational drag force the model predicts at `velocity`.
    #[inline]
    pub fn drag_force(&self, velocity: &Vector3<f64>) -> Vector3<f64> {
        match self.drag_model {
            DragModel::Linear => self.drag.component_mul(velocity),
            DragModel::Quadratic => self.drag.component_mul(velocity) * velocity.norm(),
        }
    }

    /// The thrust force that gives `acceleration` at `velocity`: `m (a + g e3) + C_d(v)`.
    #[inline]
    pub fn force_for(&self, acceleration: &Vector3<f64>, velocity: &Vector3<f64>) -> Vector3<f64> {
        (acceleration + Vector3::new(0.0, 0.0, self.gravity_m_s2)) * self.mass_kg
            + self.drag_force(velocity)
    }

    /// The torque that gives `angular_accel` at body rate `w` and rotor speeds `rotors`:
    /// `J ω̇ + ω × J ω - J_p Ω_r (q, -p, 0) + C_a ω`, the inverse of the plant's rotational
    /// dynamics (without the motor reaction, which is zero at steady rotor speeds).
    #[inline]
    pub fn torque_for(
        &self,
        angular_accel: &Vector3<f64>,
        w: &Vector3<f64>,
        rotors: &Vector4<f64>,
    ) -> Vector3<f64> {
        let omega_r = -rotors.x + rotors.y - rotors.z + rotors.w;
        let gyroscopic = Vector3::new(w.y, -w.x, 0.0) * (self.rotor_inertia * omega_r);
        self.inertia.component_mul(angular_accel) + w.cross(&self.inertia.component_mul(w))
            - gyroscopic
            + self.rotational_drag.component_mul(w)
    }

    /// `f` of the Euler-angle model `ẍ = f + u / J` used by backstepping, per body axis, with
    /// body rates standing in for Euler rates (Bouabdallah & Siegwart's near-hover model).
    #[inline]
    pub fn rotational_drift(&self, w: &Vector3<f64>, rotors: &Vector4<f64>) -> Vector3<f64> {
        let omega_r = -rotors.x + rotors.y - rotors.z + rotors.w;
        let j = &self.inertia;
        let gyroscopic = Vector3::new(w.y, -w.x, 0.0) * (self.rotor_inertia * omega_r);
        (-w.cross(&j.component_mul(w)) + gyroscopic - self.rotational_drag.component_mul(w))
            .component_div(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::TranslationalDrag;

    #[test]
    fn drag_is_linear_or_quadratic_in_the_speed_and_the_force_carries_the_weight() {
        let mut v = VehicleParams {
            mass_kg: 1.5,
            ..VehicleParams::PAPER
        };
        v.drag = TranslationalDrag {
            model: DragModel::Quadratic,
            coefficients: [0.1, 0.2, 0.3],
        };
        let m = NominalModel::new(&v);
        let vel = Vector3::new(3.0, 0.0, -4.0);
        // |v| = 5: C v |v|.
        assert!((m.drag_force(&vel) - Vector3::new(1.5, 0.0, -6.0)).amax() < 1e-15);
        let a = Vector3::new(1.0, 2.0, 0.5);
        let f = m.force_for(&a, &vel);
        let expected = Vector3::new(1.5 + 1.5, 3.0, 1.5 * (0.5 + 9.81) - 6.0);
        assert!((f - expected).amax() < 1e-12, "{f}");
        v.drag.model = DragModel::Linear;
        let linear = NominalModel::new(&v).drag_force(&vel);
        assert!(
            (linear - Vector3::new(0.3, 0.0, -1.2)).amax() < 1e-15,
            "{linear}"
        );
    }
}
