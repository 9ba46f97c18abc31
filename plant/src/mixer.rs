//! Eq. 15 and its inverse: rotor speeds to `U1..U4` and back, with motor speed limits and a
//! prioritised desaturation when the motors cannot give the whole wrench.

use nalgebra::{Vector3, Vector4};
use scenario::VehicleParams;

use crate::Wrench;

/// The signs of each wrench component in the rotors' `Ω²` (rows of eq. 15's inverse).
const ROLL: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
const PITCH: [f64; 4] = [1.0, 1.0, -1.0, -1.0];
const YAW: [f64; 4] = [-1.0, 1.0, -1.0, 1.0];

/// The X-frame mixer of eq. 15 (with the print's `U^2`, `U^3` read as `U2`, `U3`):
///
/// ```text
/// U1 = kf   (Ω1² + Ω2² + Ω3² + Ω4²)
/// U2 = kf l (Ω1² - Ω2² - Ω3² + Ω4²)
/// U3 = kf l (Ω1² + Ω2² - Ω3² - Ω4²)
/// U4 = d    (-Ω1² + Ω2² - Ω3² + Ω4²)
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Mixer {
    kf: f64,
    kf_l: f64,
    d: f64,
    speed_min_rad_s: f64,
    speed_max_rad_s: f64,
}

/// The rotor speeds that realise a requested wrench, after the motor limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    pub rotor_speed_rad_s: Vector4<f64>,
    /// Bit `i` set: eq. 15 asked rotor `i + 1` for less than its minimum speed (or a negative
    /// Ω²), so the request could not be given as it was.
    pub saturated_low: u8,
    /// Bit `i` set: eq. 15 asked rotor `i + 1` for more than its maximum speed.
    pub saturated_high: u8,
    /// The share of the requested roll and pitch torque given (1 unless the motors' range is too
    /// narrow for it alone; both are scaled together so the torque keeps its direction).
    pub roll_pitch_scale: f64,
    /// The share of the requested yaw torque given, after roll and pitch.
    pub yaw_scale: f64,
}

impl Allocation {
    /// The motors could not give the requested wrench: some of it was given up.
    pub fn is_saturated(&self) -> bool {
        self.saturated_low | self.saturated_high != 0
    }
}

impl Mixer {
    pub fn new(vehicle: &VehicleParams) -> Mixer {
        Mixer {
            kf: vehicle.thrust_coeff_n_s2,
            kf_l: vehicle.thrust_coeff_n_s2 * vehicle.arm_m,
            d: vehicle.drag_torque_coeff_n_m_s2,
            speed_min_rad_s: vehicle.rotor_speed_min_rad_s,
            speed_max_rad_s: vehicle.rotor_speed_max_rad_s,
        }
    }

    /// The wrench produced by rotors turning at `Ω²` = `speed_sq`.
    #[inline]
    pub fn wrench(&self, speed_sq: &Vector4<f64>) -> Wrench {
        let [w1, w2, w3, w4] = [speed_sq.x, speed_sq.y, speed_sq.z, speed_sq.w];
        Wrench {
            thrust_n: self.kf * (w1 + w2 + w3 + w4),
            torque_n_m: Vector3::new(
                self.kf_l * (w1 - w2 - w3 + w4),
                self.kf_l * (w1 + w2 - w3 - w4),
                self.d * (-w1 + w2 - w3 + w4),
            ),
        }
    }

    /// The inverse of [`Mixer::wrench`], without limits: the `Ω²` that eq. 15 puts under its
    /// square roots. Entries may be negative (a wrench no rotor set can produce).
    #[inline]
    pub fn speed_sq(&self, wrench: &Wrench) -> Vector4<f64> {
        let t = wrench.thrust_n / (4.0 * self.kf);
        let r = wrench.torque_n_m.x / (4.0 * self.kf_l);
        let p = wrench.torque_n_m.y / (4.0 * self.kf_l);
        let y = wrench.torque_n_m.z / (4.0 * self.d);
        Vector4::new(t + r + p - y, t - r + p + y, t - r - p - y, t + r - p + y)
    }

    /// Whether the motors can give `wrench` exactly (every `Ω²` of eq. 15 within the limits).
    #[inline]
    pub fn is_feasible(&self, wrench: &Wrench) -> bool {
        let (min_sq, max_sq) = self.limits_sq();
        self.speed_sq(wrench)
            .iter()
            .all(|&w| (min_sq..=max_sq).contains(&w))
    }

    fn limits_sq(&self) -> (f64, f64) {
        (
            self.speed_min_rad_s * self.speed_min_rad_s,
            self.speed_max_rad_s * self.speed_max_rad_s,
        )
    }

    /// Rotor speeds for `wrench`. Inside the limits they are eq. 15's exactly. Otherwise the
    /// wrench is desaturated by priority, as PX4's control allocator does in airmode: roll and
    /// pitch torque first (scaled together, keeping their direction, only if the motors' whole
    /// range cannot hold them), then yaw torque (the largest share that still fits beside them),
    /// then the thrust, which moves up or down as little as possible to bring every rotor within
    /// its limits. Attitude is what keeps a multirotor flying; a thrust error only costs height
    /// for a moment, while clamping each motor on its own turns a large torque request into a
    /// torque of another size and direction, and a thrust request at the limit into a torque.
    /// The flags say which rotor was asked for too much or too little; a non-finite request
    /// gives the minimum speed on every rotor.
    #[inline]
    pub fn allocate(&self, wrench: &Wrench) -> Allocation {
        let (min_sq, max_sq) = self.limits_sq();
        let wanted = self.speed_sq(wrench);
        let mut allocation = Allocation {
            rotor_speed_rad_s: Vector4::repeat(self.speed_min_rad_s),
            saturated_low: 0,
            saturated_high: 0,
            roll_pitch_scale: 1.0,
            yaw_scale: 1.0,
        };
        for (i, &w) in wanted.iter().enumerate() {
            if w.is_nan() || w < min_sq {
                allocation.saturated_low |= 1 << i;
            } else if w > max_sq {
                allocation.saturated_high |= 1 << i;
            }
        }
        if !allocation.is_saturated() {
            allocation.rotor_speed_rad_s = wanted.map(f64::sqrt);
            return allocation;
        }
        if !wanted.iter().all(|w| w.is_finite()) {
            allocation.saturated_low = 0b1111;
            allocation.roll_pitch_scale = 0.0;
            allocation.yaw_scale = 0.0;
            return allocation;
        }
        let range = max_sq - min_sq;
        let t = wrench.thrust_n / (4.0 * self.kf);
        let r = wrench.torque_n_m.x / (4.0 * self.kf_l);
        let p = wrench.torque_n_m.y / (4.0 * self.kf_l);
        let y = wrench.torque_n_m.z / (4.0 * self.d);

        // Roll and pitch alone span 2 (|r| + |p|) of Ω² between the rotors.
        let rp_spread = 2.0 * (r.abs() + p.abs());
        let rp_scale = if rp_spread > range {
            range / rp_spread
        } else {
            1.0
        };
        let rp: [f64; 4] = std::array::from_fn(|i| rp_scale * (r * ROLL[i] + p * PITCH[i]));

        // The largest yaw share s with max_i (rp_i + s y_i) - min_j (rp_j + s y_j) <= range:
        // each pair (i, j) whose spread grows with s bounds it.
        let mut yaw_scale: f64 = 1.0;
        for i in 0..4 {
            for j in 0..4 {
                let growth = y * (YAW[i] - YAW[j]);
                if growth > 0.0 {
                    let room = (range - (rp[i] - rp[j])).max(0.0);
                    yaw_scale = yaw_scale.min(room / growth);
                }
            }
        }
        let torque: [f64; 4] = std::array::from_fn(|i| rp[i] + yaw_scale * y * YAW[i]);

        // The thrust nearest the request that keeps every rotor within its limits.
        let (low, high) = torque.iter().fold((f64::MIN, f64::MAX), |(lo, hi), &c| {
            (lo.max(min_sq - c), hi.min(max_sq - c))
        });
        let thrust = if low <= high {
            t.clamp(low, high)
        } else {
            0.5 * (low + high)
        };
        allocation.rotor_speed_rad_s =
            Vector4::from_fn(|i, _| (thrust + torque[i]).clamp(min_sq, max_sq).sqrt());
        allocation.roll_pitch_scale = rp_scale;
        allocation.yaw_scale = yaw_scale;
        allocation
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    fn mixer() -> Mixer {
        Mixer::new(&VehicleParams::PAPER)
    }

    /// The paper's vehicle with idling rotors: a lower limit that is not 0.
    fn idling() -> Mixer {
        Mixer::new(&VehicleParams {
            rotor_speed_min_rad_s: 100.0,
            ..VehicleParams::PAPER
        })
    }

    fn even(m: &Mixer, speed_sq: f64) -> Wrench {
        m.wrench(&Vector4::repeat(speed_sq))
    }

    #[test]
    fn feasible_is_every_rotor_within_its_limits_edges_included() {
        let (m, idle) = (mixer(), idling());
        let max_sq = 450.0_f64 * 450.0;
        for (mixer, min_sq) in [(&m, 0.0), (&idle, 100.0 * 100.0)] {
            for w in [min_sq, 0.5 * (min_sq + max_sq), max_sq] {
                let wrench = even(mixer, w);
                assert!(mixer.is_feasible(&wrench), "Ω² = {w}");
                let a = mixer.allocate(&wrench);
                assert!(!a.is_saturated(), "Ω² = {w}: {a:?}");
                assert!((a.rotor_speed_rad_s - Vector4::repeat(w.sqrt())).amax() < 1e-9);
            }
            assert!(!mixer.is_feasible(&even(mixer, 1.001 * max_sq)));
            assert!(!mixer.is_feasible(&even(mixer, min_sq - 1.0)));
        }
        // Between 2 Ω_min and Ω_min²: below the idling limit.
        assert!(!idle.is_feasible(&even(&idle, 5000.0)));
    }

    #[test]
    fn with_idling_rotors_the_yaw_share_is_what_the_range_above_idle_holds() {
        // Yaw spreads Ω² between the rotor pairs by 2 |y|: 0.9 of the range above idle
        // (Ω_max² - Ω_min²) is given whole once the thrust moves up; 1.5 of it is given 2/3.
        let idle = idling();
        let (min_sq, max_sq) = (100.0_f64 * 100.0, 450.0_f64 * 450.0);
        let range = max_sq - min_sq;
        for (spread, share) in [(0.9, 1.0), (1.5, 2.0 / 3.0)] {
            let y = 0.5 * spread * range;
            let yaw = Wrench::new(
                even(&idle, min_sq).thrust_n,
                Vector3::new(
                    0.0,
                    0.0,
                    y * 4.0 * VehicleParams::PAPER.drag_torque_coeff_n_m_s2,
                ),
            );
            let a = idle.allocate(&yaw);
            assert!(a.is_saturated());
            assert_eq!(a.roll_pitch_scale, 1.0);
            assert!((a.yaw_scale - share).abs() < 1e-12, "{spread}: {a:?}");
            let given = idle.wrench(&a.rotor_speed_rad_s.map(|w| w * w));
            let asked = yaw.torque_n_m.z * share;
            assert!(
                (given.torque_n_m.z - asked).abs() < 1e-9 * asked,
                "{given:?}"
            );
            for w in a.rotor_speed_rad_s.iter() {
                assert!((100.0 - 1e-9..=450.0 + 1e-9).contains(w), "{w}");
            }
        }
    }

    #[test]
    fn beside_roll_the_yaw_share_fills_exactly_the_range_left() {
        // Roll spreads the rotors' Ω² by 0.3 of the range above idle, yaw would by 1.2: the yaw
        // share is the largest that fits beside the roll, (1 - 0.3) / 1.2, so the spread is the
        // whole range, and both torques are given exactly in their shares (no rotor clamped).
        let idle = idling();
        let (min_sq, max_sq) = (100.0_f64 * 100.0, 450.0_f64 * 450.0);
        let range = max_sq - min_sq;
        let v = VehicleParams::PAPER;
        let r = 0.15 * range;
        let y = 0.6 * range;
        let asked = Wrench::new(
            even(&idle, 0.5 * (min_sq + max_sq)).thrust_n,
            Vector3::new(
                r * 4.0 * v.thrust_coeff_n_s2 * v.arm_m,
                0.0,
                y * 4.0 * v.drag_torque_coeff_n_m_s2,
            ),
        );
        let a = idle.allocate(&asked);
        assert_eq!(a.roll_pitch_scale, 1.0);
        assert!((a.yaw_scale - 0.7 / 1.2).abs() < 1e-12, "{a:?}");
        let sq = a.rotor_speed_rad_s.map(|w| w * w);
        assert!((sq.max() - sq.min() - range).abs() < 1e-6 * range, "{sq:?}");
        let given = idle.wrench(&sq);
        let t = asked.torque_n_m;
        assert!((given.torque_n_m.x - t.x).abs() < 1e-9 * t.x, "{given:?}");
        assert!(
            (given.torque_n_m.z - a.yaw_scale * t.z).abs() < 1e-9 * t.z,
            "{given:?}"
        );
    }

    #[test]
    fn mixer_after_allocation_is_identity_inside_the_limits() {
        let m = mixer();
        for wrench in [
            Wrench::new(9.81, Vector3::zeros()),
            Wrench::new(12.0, Vector3::new(0.3, -0.2, 0.05)),
            Wrench::new(5.0, Vector3::new(-0.1, 0.1, -0.02)),
        ] {
            let a = m.allocate(&wrench);
            assert!(!a.is_saturated(), "{wrench:?}");
            let back = m.wrench(&a.rotor_speed_rad_s.map(|s| s * s));
            assert!((back.thrust_n - wrench.thrust_n).abs() < 1e-12);
            assert!((back.torque_n_m - wrench.torque_n_m).norm() < 1e-12);
        }
    }

    fn produced(m: &Mixer, a: &Allocation) -> Wrench {
        m.wrench(&a.rotor_speed_rad_s.map(|s| s * s))
    }

    #[test]
    fn yaw_beyond_the_low_limit_raises_the_thrust_and_keeps_the_torque() {
        // At 2 N this yaw torque asks rotors 1 and 3 for a negative Ω²; yaw outranks thrust,
        // so the thrust goes up until they sit at their minimum and the torque is given whole.
        let m = mixer();
        let request = Wrench::new(2.0, Vector3::new(0.0, 0.0, 0.1));
        let a = m.allocate(&request);
        assert_eq!(a.saturated_low, 0b0101);
        assert_eq!(a.saturated_high, 0);
        assert_eq!((a.roll_pitch_scale, a.yaw_scale), (1.0, 1.0));
        let v = VehicleParams::PAPER;
        assert_eq!(a.rotor_speed_rad_s.x, v.rotor_speed_min_rad_s);
        assert_eq!(a.rotor_speed_rad_s.z, v.rotor_speed_min_rad_s);
        let w = produced(&m, &a);
        assert!((w.torque_n_m - request.torque_n_m).norm() < 1e-12, "{w:?}");
        // The least thrust that carries 0.1 N m of yaw: 2 kf (0.1 / 2d) = 4.93 N.
        let least = 2.0 * v.thrust_coeff_n_s2 * 0.1 / (2.0 * v.drag_torque_coeff_n_m_s2);
        assert!(
            (w.thrust_n - least).abs() < 1e-9,
            "{} vs {least}",
            w.thrust_n
        );
    }

    #[test]
    fn roll_and_pitch_come_first_then_yaw_then_thrust() {
        let m = mixer();
        let v = VehicleParams::PAPER;
        let hover = v.mass_kg * v.gravity_m_s2;
        // Roll and pitch fit, yaw does not beside them: the roll and pitch torque is given
        // exactly, the yaw only in part, and the motors then span their whole range.
        let request = Wrench::new(hover, Vector3::new(1.2, -0.8, 0.4));
        let a = m.allocate(&request);
        let w = produced(&m, &a);
        assert_eq!(a.roll_pitch_scale, 1.0);
        assert!(a.yaw_scale > 0.0 && a.yaw_scale < 1.0, "{a:?}");
        assert!(
            (w.torque_n_m.xy() - request.torque_n_m.xy()).norm() < 1e-9,
            "{w:?}"
        );
        assert!((w.torque_n_m.z - a.yaw_scale * 0.4).abs() < 1e-12);
        let (lo, hi) = (a.rotor_speed_rad_s.min(), a.rotor_speed_rad_s.max());
        assert!(lo.abs() < 1e-9 && (hi - v.rotor_speed_max_rad_s).abs() < 1e-9);
        // Roll and pitch beyond what the whole range gives: scaled together, direction kept.
        let request = Wrench::new(hover, Vector3::new(6.0, 3.0, 0.05));
        let a = m.allocate(&request);
        let w = produced(&m, &a);
        assert!(a.roll_pitch_scale < 1.0, "{a:?}");
        let cos = w
            .torque_n_m
            .xy()
            .normalize()
            .dot(&request.torque_n_m.xy().normalize());
        assert!((cos - 1.0).abs() < 1e-12, "direction kept: cos = {cos}");
        assert!((w.torque_n_m.x - a.roll_pitch_scale * 6.0).abs() < 1e-9);
        // Full thrust with a roll torque: the torque is kept, the thrust comes down.
        let request = Wrench::new(v.max_thrust_n(), Vector3::new(0.5, 0.0, 0.0));
        let a = m.allocate(&request);
        let w = produced(&m, &a);
        assert_eq!(a.saturated_high, 0b1001);
        assert!((w.torque_n_m - request.torque_n_m).norm() < 1e-9, "{w:?}");
        assert!(w.thrust_n < request.thrust_n);
    }

    /// Over many wrenches in and out of the limits: the rotors stay within them, the
    /// priorities hold, and each lower-priority part is given as much as the higher ones leave.
    #[test]
    fn desaturation_is_within_limits_and_gives_each_part_all_that_fits() {
        let m = mixer();
        let v = VehicleParams::PAPER;
        let (min_sq, max_sq) = (0.0, v.rotor_speed_max_rad_s.powi(2));
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut uniform = |lo: f64, hi: f64| {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
        };
        let mut saturated = 0;
        for _ in 0..20_000 {
            let request = Wrench::new(
                uniform(-5.0, 1.2 * v.max_thrust_n()),
                Vector3::new(uniform(-4.0, 4.0), uniform(-4.0, 4.0), uniform(-0.6, 0.6)),
            );
            let a = m.allocate(&request);
            let sq = a.rotor_speed_rad_s.map(|s| s * s);
            assert!(
                sq.iter()
                    .all(|&w| (min_sq..=max_sq * (1.0 + 1e-12)).contains(&w))
            );
            let w = produced(&m, &a);
            let tol = 1e-9 * (1.0 + request.torque_n_m.norm());
            if !a.is_saturated() {
                assert!((w.thrust_n - request.thrust_n).abs() < 1e-9);
                assert!((w.torque_n_m - request.torque_n_m).norm() < tol);
                continue;
            }
            saturated += 1;
            assert!(
                (w.torque_n_m.xy() - request.torque_n_m.xy() * a.roll_pitch_scale).norm() < tol
            );
            assert!((w.torque_n_m.z - request.torque_n_m.z * a.yaw_scale).abs() < tol);
            let spread = sq.max() - sq.min();
            let full = (spread - max_sq).abs() < 1e-6 * max_sq;
            // Roll and pitch are cut only when they alone fill the range, yaw only when the range
            // is full; the thrust moves only as far as a rotor's limit.
            assert!(a.roll_pitch_scale == 1.0 || full, "{a:?}");
            assert!(a.yaw_scale == 1.0 || full, "{a:?} {spread}");
            let at_limit = sq.min() < 1e-6 * max_sq || sq.max() > max_sq * (1.0 - 1e-9);
            assert!((w.thrust_n - request.thrust_n).abs() < 1e-9 || at_limit);
        }
        assert!(
            saturated > 5_000 && saturated < 19_000,
            "{saturated} saturated"
        );
    }

    /// Clamping each motor on its own, as quadloop did before: the torque it gives can point
    /// elsewhere than the request. The desaturation keeps the direction.
    #[test]
    fn clamping_each_motor_turns_the_torque_desaturation_does_not() {
        let m = mixer();
        let clamp_each = |w: &Wrench| {
            m.speed_sq(w)
                .map(|s| s.clamp(0.0, VehicleParams::PAPER.rotor_speed_max_rad_s.powi(2)))
        };
        let request = Wrench::new(3.0, Vector3::new(0.8, 0.2, 0.0));
        let clamped = m.wrench(&clamp_each(&request));
        let ours = produced(&m, &m.allocate(&request));
        let angle = |w: &Wrench| {
            w.torque_n_m
                .xy()
                .normalize()
                .dot(&request.torque_n_m.xy().normalize())
                .clamp(-1.0, 1.0)
                .acos()
        };
        assert!(angle(&clamped) > 0.05, "{}", angle(&clamped));
        // acos near 1 turns the last bit of the cosine into ~1e-8 rad.
        assert!(angle(&ours) < 1e-7, "{}", angle(&ours));
        assert!((ours.torque_n_m - request.torque_n_m).norm() < 1e-9);
        assert!(clamped.torque_n_m.norm() < 0.9 * request.torque_n_m.norm());
    }

    #[test]
    fn excessive_request_clamps_to_maximum_and_is_flagged() {
        let v = VehicleParams::PAPER;
        let a = mixer().allocate(&Wrench::new(2.0 * v.max_thrust_n(), Vector3::zeros()));
        assert_eq!(a.saturated_high, 0b1111);
        assert!(
            a.rotor_speed_rad_s
                .iter()
                .all(|&s| s == v.rotor_speed_max_rad_s)
        );
    }

    #[test]
    fn non_finite_request_idles_the_motors() {
        let a = mixer().allocate(&Wrench::new(f64::NAN, Vector3::zeros()));
        assert_eq!(a.saturated_low, 0b1111);
        assert!(a.rotor_speed_rad_s.iter().all(|s| s.is_finite()));
    }
}
