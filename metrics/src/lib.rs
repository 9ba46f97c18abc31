//! The figures every part of quadloop reports, computed by one piece of code: the offline episode
//! runner, the PSO fitness and the monitor process all call these, so their numbers agree to the
//! last bit for the same samples.
//!
//! - [`TrackingError`]: position, attitude (the paper's `e_q`) and yaw error at one instant.
//! - [`Itae`]: the integral of time-weighted absolute error, eq. 35 and 36, over the horizon.
//! - [`ControlStats`]: peak, mean, RMS and total variation of `U1..U4`.

use nalgebra::{Quaternion, Vector3};
use plant::attitude;
use serde::{Deserialize, Serialize};

/// Tracking error at one instant, desired minus actual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingError {
    pub position_m: Vector3<f64>,
    /// The vector part of `q* ⊗ q_d`: the paper's `e_q = q_d - q` (eq. 31) made rotation-correct.
    pub attitude: Vector3<f64>,
    /// `ψ_d - ψ`, wrapped to `(-π, π]`.
    pub yaw_rad: f64,
}

impl TrackingError {
    pub fn new(
        position_m: &Vector3<f64>,
        reference_m: &Vector3<f64>,
        attitude_q: &Quaternion<f64>,
        setpoint_q: &Quaternion<f64>,
        reference_yaw_rad: f64,
    ) -> TrackingError {
        let yaw = attitude::yaw_rad(attitude_q);
        TrackingError {
            position_m: reference_m - position_m,
            attitude: -attitude::error(attitude_q, setpoint_q).imag(),
            yaw_rad: attitude::wrap_angle(reference_yaw_rad - yaw),
        }
    }
}

/// `∫ t |e(t)| dt` per channel, by the rectangle rule over the control samples `t_k = k dt`.
/// The paper integrates to ∞ (eq. 35, 36); we integrate over the simulated horizon.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Itae {
    /// x, y, z, m s².
    pub position: [f64; 3],
    /// q1, q2, q3, s².
    pub attitude: [f64; 3],
    /// rad s².
    pub yaw: f64,
}

impl Itae {
    #[inline]
    pub fn add(&mut self, t_s: f64, dt_s: f64, e: &TrackingError) {
        let w = t_s * dt_s;
        for i in 0..3 {
            self.position[i] += w * e.position_m[i].abs();
            self.attitude[i] += w * e.attitude[i].abs();
        }
        self.yaw += w * e.yaw_rad.abs();
    }

    /// Eq. 35: the position-tuning objective.
    pub fn position_total(&self) -> f64 {
        self.position.iter().sum()
    }

    /// Eq. 36: the attitude-tuning objective.
    pub fn attitude_total(&self) -> f64 {
        self.attitude.iter().sum()
    }
}

/// Statistics of one control input over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ChannelStats {
    /// Largest `|u|`.
    pub peak: f64,
    pub mean: f64,
    pub rms: f64,
    /// `Σ |u_k - u_{k-1}|`: how much the input moves, a measure of chattering.
    pub total_variation: f64,
}

/// Running statistics of `U1..U4`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlStats {
    count: u64,
    peak: [f64; 4],
    sum: [f64; 4],
    sum_sq: [f64; 4],
    total_variation: [f64; 4],
    last: [f64; 4],
}

impl ControlStats {
    #[inline]
    pub fn add(&mut self, u: &[f64; 4]) {
        let first = self.count == 0;
        for (i, &v) in u.iter().enumerate() {
            self.peak[i] = self.peak[i].max(v.abs());
            self.sum[i] += v;
            self.sum_sq[i] += v * v;
            if !first {
                self.total_variation[i] += (v - self.last[i]).abs();
            }
        }
        self.last = *u;
        self.count += 1;
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// `U1..U4`.
    pub fn channels(&self) -> [ChannelStats; 4] {
        let n = self.count.max(1) as f64;
        std::array::from_fn(|i| ChannelStats {
            peak: self.peak[i],
            mean: self.sum[i] / n,
            rms: (self.sum_sq[i] / n).sqrt(),
            total_variation: self.total_variation[i],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn itae_of_a_constant_error_is_e_t_squared_over_two() {
        let mut itae = Itae::default();
        let e = TrackingError {
            position_m: Vector3::new(0.1, -0.2, 0.0),
            attitude: Vector3::new(0.0, 0.0, 0.05),
            yaw_rad: -0.3,
        };
        let dt = 0.002;
        for k in 0..5000 {
            itae.add(k as f64 * dt, dt, &e);
        }
        // Rectangle rule: Σ k dt² = dt² n(n-1)/2 = 49.99 for T = 10 s.
        let w = dt * dt * 5000.0 * 4999.0 / 2.0;
        assert!((itae.position[0] - 0.1 * w).abs() < 1e-9);
        assert!((itae.position[1] - 0.2 * w).abs() < 1e-9);
        assert_eq!(itae.position[2], 0.0);
        assert!((itae.position_total() - 0.3 * w).abs() < 1e-9);
        assert!((itae.attitude_total() - 0.05 * w).abs() < 1e-9);
        assert!((itae.yaw - 0.3 * w).abs() < 1e-9);
    }

    #[test]
    fn attitude_error_matches_the_papers_small_error_form() {
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.01, 0.0, 0.0).into_inner();
        let e = TrackingError::new(
            &Vector3::zeros(),
            &Vector3::zeros(),
            &q,
            &Quaternion::identity(),
            0.0,
        );
        // q_d - q ≈ (0, -0.005, 0, 0) in vector part.
        assert!((e.attitude.x + 0.005).abs() < 1e-6);
    }

    #[test]
    fn control_stats() {
        let mut s = ControlStats::default();
        for u in [[1.0, -2.0, 0.0, 0.0], [3.0, 2.0, 0.0, 0.0]] {
            s.add(&u);
        }
        let c = s.channels();
        assert_eq!(c[0].peak, 3.0);
        assert_eq!(c[0].mean, 2.0);
        assert!((c[0].rms - 5.0_f64.sqrt()).abs() < 1e-12);
        assert_eq!(c[1].total_variation, 4.0);
        assert_eq!(c[1].mean, 0.0);
        assert_eq!(s.count(), 2);
        // No input yet: zeros, not the NaN of 0 / 0.
        assert_eq!(
            ControlStats::default().channels()[0],
            ChannelStats::default()
        );
    }
}
