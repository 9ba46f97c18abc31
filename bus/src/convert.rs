//! Between the model's types and their wire form: the plant's state and mode. The model knows
//! nothing of the bus; this is the one place where its values meet their layout.

use controller::{ControllerKind, Gains};
use nalgebra::{Quaternion, Vector3, Vector4};
use plant::{Mode, State};

use crate::payload::{GainsSample, StateBody, mode};

impl From<&State> for StateBody {
    fn from(s: &State) -> StateBody {
        StateBody {
            position_m: s.position_m.into(),
            velocity_m_s: s.velocity_m_s.into(),
            attitude: [s.attitude.w, s.attitude.i, s.attitude.j, s.attitude.k],
            body_rate_rad_s: s.body_rate_rad_s.into(),
            rotor_speed_rad_s: s.rotor_speed_rad_s.into(),
        }
    }
}

impl From<&StateBody> for State {
    /// The exact same numbers: lockstep flights equal offline ones bit for bit.
    fn from(b: &StateBody) -> State {
        let [w, i, j, k] = b.attitude;
        State {
            position_m: Vector3::from(b.position_m),
            velocity_m_s: Vector3::from(b.velocity_m_s),
            attitude: Quaternion::new(w, i, j, k),
            body_rate_rad_s: Vector3::from(b.body_rate_rad_s),
            rotor_speed_rad_s: Vector4::from(b.rotor_speed_rad_s),
        }
    }
}

/// The wire number of a plant mode (`StateHeader::mode`).
pub fn mode_to_wire(m: Mode) -> u32 {
    match m {
        Mode::Normal => mode::NORMAL,
        Mode::Failsafe => mode::FAILSAFE,
        Mode::Handover => mode::HANDOVER,
    }
}

/// The plant mode a wire number stands for; `None` for a number no plant sends.
pub fn mode_from_wire(wire: u32) -> Option<Mode> {
    match wire {
        mode::NORMAL => Some(Mode::Normal),
        mode::FAILSAFE => Some(Mode::Failsafe),
        mode::HANDOVER => Some(Mode::Handover),
        _ => None,
    }
}

/// The wire number of a controller kind (`GainsSample::controller`).
pub fn kind_to_wire(kind: ControllerKind) -> u32 {
    match kind {
        ControllerKind::Astsmc => 0,
        ControllerKind::Pid => 1,
        ControllerKind::Bsmc => 2,
    }
}

/// The controller kind a wire number stands for; `None` for a number no sender uses.
pub fn kind_from_wire(wire: u32) -> Option<ControllerKind> {
    ControllerKind::ALL
        .into_iter()
        .find(|&k| kind_to_wire(k) == wire)
}

impl GainsSample {
    /// `gains` as a sample with `id` (nonzero: a controller applies each id once).
    pub fn new(id: u64, gains: &Gains) -> GainsSample {
        GainsSample {
            id,
            controller: kind_to_wire(gains.kind()),
            reserved: 0,
            values: gains.to_values(),
        }
    }

    /// The gains the sample carries, if its controller number is known; not validated (call
    /// [`Gains::check`]).
    pub fn gains(&self) -> Option<Gains> {
        kind_from_wire(self.controller).map(|k| Gains::from_values(k, &self.values))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mode_round_trips_through_its_wire_number() {
        for m in [Mode::Normal, Mode::Failsafe, Mode::Handover] {
            assert_eq!(mode_from_wire(mode_to_wire(m)), Some(m));
        }
        assert_eq!(mode_from_wire(7), None);
    }

    #[test]
    fn every_controllers_gains_round_trip_through_a_sample() {
        for kind in ControllerKind::ALL {
            let gains = Gains::load(kind, None).unwrap();
            let sample = GainsSample::new(9, &gains);
            assert_eq!(sample.gains(), Some(gains));
            assert_eq!(kind_from_wire(kind_to_wire(kind)), Some(kind));
        }
        assert_eq!(kind_from_wire(3), None);
    }
}
