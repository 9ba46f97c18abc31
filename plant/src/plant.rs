use nalgebra::Vector4;
use scenario::{Disturbance, Scenario, VehicleParams};

use crate::dynamics::Model;
use crate::{Allocation, State, Wrench};

/// The vehicle in its world: true parameters, disturbance and state.
#[derive(Debug, Clone)]
pub struct Plant {
    model: Model,
    disturbance: Disturbance,
    substeps: u32,
    state: State,
}

/// What one [`Plant::step`] did with the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The rotor speeds the command asked for, after the motor limits.
    pub allocation: Allocation,
}

impl Plant {
    /// A plant flying `vehicle` from `state`, with `substeps` RK4 steps per [`Plant::step`].
    pub fn new(
        vehicle: &VehicleParams,
        disturbance: Disturbance,
        substeps: u32,
        state: State,
    ) -> Plant {
        Plant {
            model: Model::new(vehicle),
            disturbance,
            substeps: substeps.max(1),
            state,
        }
    }

    /// The scenario's plant: its true vehicle (varied mass), its disturbance, at its initial
    /// state with the rotors at hover speed.
    pub fn for_scenario(scenario: &Scenario) -> Plant {
        let vehicle = scenario.plant_vehicle();
        let state = State::from_initial(&scenario.initial, vehicle.hover_rotor_speed_rad_s());
        Plant::new(&vehicle, scenario.disturbance, scenario.substeps, state)
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    pub fn set_state(&mut self, state: State) {
        self.state = state;
    }

    /// Advances from `t_s` to `t_s + dt_s` holding `command` (zero-order hold): the command is
    /// allocated to rotor speeds once, then `substeps` RK4 steps integrate the model, each
    /// followed by a renormalisation of the quaternion. Without motor lag the rotors take the
    /// commanded speeds at once; with it they follow them with the motor time constant.
    #[inline]
    pub fn step(&mut self, t_s: f64, dt_s: f64, command: &Wrench) -> StepReport {
        let allocation = self.model.mixer.allocate(command);
        let target = allocation.rotor_speed_rad_s;
        if !self.model.has_motor_lag() {
            self.state.rotor_speed_rad_s = target;
        }
        let h = dt_s / f64::from(self.substeps);
        for i in 0..self.substeps {
            self.rk4(t_s + f64::from(i) * h, h, &target);
        }
        StepReport { allocation }
    }

    #[inline]
    fn rk4(&mut self, t: f64, h: f64, target: &Vector4<f64>) {
        let x = self.state;
        let [d_start, d_mid, d_end] = self.disturbance.at_rk4_stages(t, h);
        let m = &self.model;
        // Without lag the rotor speeds are constant over the step: evaluate their terms once.
        let lagged = m.has_motor_lag();
        let at = |s: &State| m.rotor_terms(&s.rotor_speed_rad_s, target);
        let fixed = at(&x);
        let rotors = |s: &State| if lagged { at(s) } else { fixed };
        let k1 = m.derivative(&x, &fixed, &d_start);
        let x2 = x.advanced(&k1, 0.5 * h);
        let k2 = m.derivative(&x2, &rotors(&x2), &d_mid);
        let x3 = x.advanced(&k2, 0.5 * h);
        let k3 = m.derivative(&x3, &rotors(&x3), &d_mid);
        let x4 = x.advanced(&k3, h);
        let k4 = m.derivative(&x4, &rotors(&x4), &d_end);
        let mut next = x
            .advanced(&k1, h / 6.0)
            .advanced(&k2, h / 3.0)
            .advanced(&k3, h / 3.0)
            .advanced(&k4, h / 6.0);
        let norm = next.attitude.norm();
        if norm > 0.0 {
            next.attitude /= norm;
        }
        self.state = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, Vector3};

    #[test]
    fn a_state_set_is_the_state_flown_and_a_collapsed_quaternion_stays_finite() {
        let v = VehicleParams::PAPER;
        let at_rest = scenario::InitialState {
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            yaw_rad: 0.0,
        };
        let mut s = State::from_initial(&at_rest, v.hover_rotor_speed_rad_s());
        let mut plant = Plant::new(&v, Disturbance::None, 1, s);
        s.position_m = Vector3::new(1.0, 2.0, 3.0);
        plant.set_state(s);
        assert_eq!(plant.state(), &s);
        // A zero quaternion (a forged or corrupted state) is left as it is, not divided by 0.
        s.attitude = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        plant.set_state(s);
        plant.step(0.0, 0.002, &Wrench::default());
        assert!(plant.state().attitude.coords.iter().all(|c| c.is_finite()));
    }
}
