//! The super-twisting algorithm with the adaptive gain law of Shtessel, Taleb and Plestan (2012).

use serde::{Deserialize, Serialize};

/// The gain adaptation of Shtessel, Taleb & Plestan, "A novel adaptive-gain supertwisting sliding
/// mode controller", Automatica 48 (2012), the paper's ref. [17] and Table IV:
///
/// ```text
/// α̇ = ω √(γ/2) sign(|σ| - μ)   if α > α_m
/// α̇ = η                        otherwise
/// β = 2 ε α
/// ```
///
/// `α` grows while `|σ|` is outside the band `μ` and shrinks inside it; `α_m` keeps it positive.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptationLaw {
    /// `ω`, the adaptation rate (Table IV's `ω_λ`).
    pub omega: f64,
    /// `α_m`, the floor below which `α` is pushed back up at rate `η`.
    pub alpha_min: f64,
    pub eta: f64,
    pub gamma: f64,
    /// `μ`, the width of the real-sliding band.
    pub mu: f64,
}

impl AdaptationLaw {
    /// Table IV: `ω = 0.0001, α_m = 0.01, η = 0.01, γ = 2, μ = 0.7`.
    pub const PAPER: AdaptationLaw = AdaptationLaw {
        omega: 0.0001,
        alpha_min: 0.01,
        eta: 0.01,
        gamma: 2.0,
        mu: 0.7,
    };

    /// `α̇` at gain `alpha` and surface `sigma`.
    #[inline]
    pub fn alpha_rate(&self, alpha: f64, sigma: f64) -> f64 {
        if alpha > self.alpha_min {
            self.omega * (0.5 * self.gamma).sqrt() * sign(sigma.abs() - self.mu)
        } else {
            self.eta
        }
    }
}

/// `sign` with `sign(0) = 0`, as the super-twisting law needs at `σ = 0`.
#[inline]
pub(crate) fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// One channel of adaptive super-twisting, in the standard form
///
/// ```text
/// u = -α √|σ| sign σ + v,    v̇ = -β sign σ
/// ```
///
/// which makes `σ̇ = u` converge to `σ = 0` in finite time. The paper's `a` is `α` and its
/// `β / 2` (eq. 25, Sec. III-F) is `β` here. `β` tracks `α` with the fixed ratio
/// `ε = β(0) / (2 α(0))`, so `β = 2 ε α` holds from the start (the paper lists no `ε`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSuperTwisting {
    law: AdaptationLaw,
    alpha0: f64,
    epsilon: f64,
    alpha: f64,
    v: f64,
}

impl AdaptiveSuperTwisting {
    pub fn new(alpha0: f64, beta0: f64, law: AdaptationLaw) -> Self {
        let epsilon = if alpha0 > 0.0 {
            beta0 / (2.0 * alpha0)
        } else {
            0.0
        };
        AdaptiveSuperTwisting {
            law,
            alpha0,
            epsilon,
            alpha: alpha0,
            v: 0.0,
        }
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn beta(&self) -> f64 {
        2.0 * self.epsilon * self.alpha
    }

    /// The integral state `v`.
    pub fn integral(&self) -> f64 {
        self.v
    }

    pub fn reset(&mut self) {
        self.alpha = self.alpha0;
        self.v = 0.0;
    }

    /// `u` for surface `sigma`, then advances `v` and `α` by `dt_s` (forward Euler, as a discrete
    /// controller would).
    #[inline]
    pub fn update(&mut self, sigma: f64, dt_s: f64) -> f64 {
        let u = self.output(sigma);
        self.advance(sigma, dt_s);
        u
    }

    /// `u = -α √|σ| sign σ + v` for surface `sigma`, leaving the state as it is.
    #[inline]
    pub fn output(&self, sigma: f64) -> f64 {
        -self.alpha * sigma.abs().sqrt() * sign(sigma) + self.v
    }

    /// Advances `v` and `α` by `dt_s` at surface `sigma`. A controller whose command the motors
    /// cannot give skips this (conditional integration): neither `v` nor `α` then winds up on an
    /// error the actuators are not allowed to correct.
    #[inline]
    pub fn advance(&mut self, sigma: f64, dt_s: f64) {
        self.v -= self.beta() * sign(sigma) * dt_s;
        self.alpha = (self.alpha + self.law.alpha_rate(self.alpha, sigma) * dt_s).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fixed gains: no adaptation.
    const FIXED: AdaptationLaw = AdaptationLaw {
        omega: 0.0,
        ..AdaptationLaw::PAPER
    };

    #[test]
    fn drives_a_perturbed_integrator_to_zero() {
        // σ̇ = u + d(t) with a bounded, Lipschitz disturbance: super-twisting rejects it exactly.
        // d = 0.5 sin t + 0.3, |ḋ| ≤ C = 0.5. Levant's sufficient conditions (Shtessel et al.,
        // Sliding Mode Control and Observation, 2014, sec. 4.3): β > C and
        // α² ≥ 4 C (β + C) / (β - C).
        let (alpha, beta, c) = (3.0, 4.0, 0.5);
        assert!(beta > c && alpha * alpha >= 4.0 * c * (beta + c) / (beta - c));
        let mut st = AdaptiveSuperTwisting::new(alpha, beta, FIXED);
        let (mut sigma, dt) = (1.0_f64, 1e-4);
        let mut worst_late: f64 = 0.0;
        for k in 0..100_000 {
            let t = k as f64 * dt;
            let u = st.update(sigma, dt);
            sigma += (u + 0.5 * t.sin() + 0.3) * dt;
            if t >= 5.0 {
                worst_late = worst_late.max(sigma.abs());
            }
        }
        // The discrete super-twisting's accuracy is O(dt²) in σ and O(dt) in σ̇ (Levant 1993):
        // measured |σ(10)| = 2.1e-8, max |σ| over t ≥ 5 s 6.0e-8 (β dt² = 4e-8). Bounds about
        // 5 and 3 times those.
        assert!(sigma.abs() < 1e-7, "σ = {sigma}");
        assert!(worst_late < 2e-7, "|σ| up to {worst_late} after 5 s");
        // v has learned the disturbance: v ≈ -(0.5 sin t + 0.3); measured error 1.06e-5, the
        // O(dt) chattering of v (β dt = 4e-4 per step); bound about 5 times that.
        let t: f64 = 10.0;
        let v_error = (st.integral() + 0.5 * t.sin() + 0.3).abs();
        eprintln!("perturbed: σ(10) = {sigma:e}, late max |σ| {worst_late:e}, v error {v_error:e}");
        assert!(v_error < 5e-5, "v error {v_error}");
    }

    /// `u = -α √|σ| sign σ + v` and `v̇ = -β sign σ` exactly, at values of `σ` where `√|σ|` and
    /// `|σ|` differ by orders of magnitude.
    #[test]
    fn the_law_is_minus_alpha_root_sigma_plus_v() {
        let (alpha, beta, dt) = (2.5, 3.0, 0.01);
        let mut st = AdaptiveSuperTwisting::new(alpha, beta, FIXED);
        let mut v = 0.0;
        for sigma in [1e-6, 0.04, -0.25, 9.0, -1e-4, 0.0, 2.0] {
            let expected = -alpha * f64::sqrt(f64::abs(sigma)) * sign(sigma) + v;
            let u = st.update(sigma, dt);
            assert!(
                (u - expected).abs() <= 1e-15 * expected.abs().max(1.0),
                "σ = {sigma}: u = {u}, expected {expected}"
            );
            v -= beta * sign(sigma) * dt;
            assert!((st.integral() - v).abs() < 1e-15);
        }
    }

    /// The unperturbed super-twisting `σ̇ = -k1 √|σ| sign σ + v`, `v̇ = -k2 sign σ` (k1 = α,
    /// k2 = β) with the strict Lyapunov function of Moreno & Osorio, "Strict Lyapunov functions
    /// for the super-twisting algorithm", IEEE TAC 57 (2012): with `ζ = (√|σ| sign σ, v)`,
    /// `V = ζᵀ P ζ`, `P = ½ [[4 k2 + k1², -k1], [-k1, 2]]`, `V̇ = -ζᵀ Q ζ / √|σ|`,
    /// `Q = (k1/2) [[2 k2 + k1², -k1], [-k1, 1]]` (checked symbolically), hence
    /// `V̇ ≤ -γ √V` with `γ = λmin(Q) √λmin(P) / λmax(P)` and the origin is reached before
    /// `T = 2 √V(0) / γ`, for any k1, k2 > 0.
    ///
    /// Finite time, not asymptotic: the state enters the discrete algorithm's O(dt²) band at
    /// nearly the same time at dt = 1e-4 and 1e-5 (an exponential approach would need
    /// ln(100) / rate longer for the 100 times narrower band), and V decreases all the way.
    #[test]
    fn reaches_zero_in_finite_time_within_the_moreno_osorio_bound() {
        fn eig(m: [[f64; 2]; 2]) -> (f64, f64) {
            let (h, det) = (
                0.5 * (m[0][0] + m[1][1]),
                m[0][0] * m[1][1] - m[0][1] * m[1][0],
            );
            let r = (h * h - det).sqrt();
            (h - r, h + r)
        }
        for (k1, k2, sigma0, v0) in [
            (3.0, 4.0, 1.0, 0.0),
            (1.5, 1.1, -2.0, 1.0),
            (5.0, 2.0, 0.3, -3.0),
        ] {
            let p = [[0.5 * (4.0 * k2 + k1 * k1), -0.5 * k1], [-0.5 * k1, 1.0]];
            let q = [
                [0.5 * k1 * (2.0 * k2 + k1 * k1), -0.5 * k1 * k1],
                [-0.5 * k1 * k1, 0.5 * k1],
            ];
            let ((p_min, p_max), (q_min, _)) = (eig(p), eig(q));
            let gamma = q_min * p_min.sqrt() / p_max;
            let lyapunov = |sigma: f64, v: f64| {
                let z = [sigma.abs().sqrt() * sign(sigma), v];
                p[0][0] * z[0] * z[0] + 2.0 * p[0][1] * z[0] * z[1] + p[1][1] * z[1] * z[1]
            };
            let bound = 2.0 * lyapunov(sigma0, v0).sqrt() / gamma;

            // The time after which (σ, v) stays in the band |σ| ≤ 10 k2 dt², |v| ≤ 10 k2 dt, up
            // to a horizon within the bound (the bound is conservative: 146 s, 76 s and 610 s
            // for reaching times of 0.87 s, 2.98 s and 1.62 s).
            let horizon = bound.min(10.0);
            let reach = |dt: f64| {
                let mut st = AdaptiveSuperTwisting::new(k1, k2, FIXED);
                st.v = v0;
                let (mut sigma, mut entered, mut v_prev) = (sigma0, None, lyapunov(sigma0, v0));
                let steps = (horizon / dt) as usize;
                for k in 0..steps {
                    let t = k as f64 * dt;
                    let inside = sigma.abs() <= 10.0 * k2 * dt * dt && st.v.abs() <= 10.0 * k2 * dt;
                    match (inside, entered) {
                        (true, None) => entered = Some(t),
                        (false, Some(_)) => entered = None,
                        _ => {}
                    }
                    // V decreases along the flow until the band (to the Euler step's error).
                    let v_now = lyapunov(sigma, st.v);
                    if entered.is_none() {
                        assert!(v_now <= v_prev + 1e-9, "V grew at t = {t}");
                    }
                    v_prev = v_now;
                    sigma += st.update(sigma, dt) * dt;
                }
                entered.expect("the band is reached and kept")
            };
            let (coarse, fine) = (reach(1e-4), reach(1e-5));
            eprintln!(
                "k1 = {k1}, k2 = {k2}: reached at {fine:.4} s (dt 1e-5), {coarse:.4} s \
                 (dt 1e-4); Moreno-Osorio bound {bound:.3} s"
            );
            assert!(fine < horizon && coarse < horizon && horizon <= bound);
            // Measured: the two reaching times differ by at most 0.05 %.
            assert!((coarse - fine).abs() < 5e-3 * fine, "{coarse} vs {fine}");
        }
    }

    #[test]
    fn alpha_grows_outside_the_band_and_shrinks_inside() {
        let law = AdaptationLaw {
            omega: 1.0,
            gamma: 2.0,
            ..AdaptationLaw::PAPER
        };
        let mut st = AdaptiveSuperTwisting::new(1.0, 0.5, law);
        st.update(5.0, 0.1);
        assert!((st.alpha() - 1.1).abs() < 1e-12);
        assert!(
            (st.beta() - 2.0 * 0.25 * 1.1).abs() < 1e-12,
            "β keeps the ratio β0/α0"
        );
        st.update(0.1, 0.1);
        assert!((st.alpha() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn on_the_surface_the_integral_holds() {
        // sign(0) = 0: at σ = 0 the law gives v and leaves v where it is.
        assert_eq!([sign(-0.5), sign(0.0), sign(2.0)], [-1.0, 0.0, 1.0]);
        let mut st = AdaptiveSuperTwisting::new(1.0, 0.5, AdaptationLaw::PAPER);
        st.update(1.0, 0.01);
        let v = st.integral();
        assert!(v < 0.0);
        assert_eq!(st.update(0.0, 0.01), v);
        assert_eq!(st.integral(), v);
    }

    #[test]
    fn the_adaptation_rate_is_omega_root_half_gamma_signed_by_the_band() {
        let law = AdaptationLaw {
            omega: 0.3,
            gamma: 8.0,
            ..AdaptationLaw::PAPER
        };
        let above = 2.0 * law.alpha_min;
        // ω √(γ/2) = 0.3 · 2 outside the band |σ| > μ, its negative inside, 0 on its edge.
        assert!((law.alpha_rate(above, law.mu + 0.5) - 0.6).abs() < 1e-15);
        assert!((law.alpha_rate(above, -law.mu - 0.5) - 0.6).abs() < 1e-15);
        assert!((law.alpha_rate(above, 0.5 * law.mu) + 0.6).abs() < 1e-15);
        assert_eq!(law.alpha_rate(above, law.mu), 0.0);
        // At the floor itself (and below) α is pushed up at η, whatever σ.
        assert_eq!(law.alpha_rate(law.alpha_min, 10.0), law.eta);
        assert_eq!(law.alpha_rate(0.5 * law.alpha_min, 0.0), law.eta);
    }

    #[test]
    fn alpha_is_pushed_back_above_its_floor() {
        let mut st = AdaptiveSuperTwisting::new(0.0, 0.0, AdaptationLaw::PAPER);
        st.update(0.0, 1.0);
        assert!((st.alpha() - AdaptationLaw::PAPER.eta).abs() < 1e-15);
        st.reset();
        assert_eq!(st.alpha(), 0.0);
    }
}
