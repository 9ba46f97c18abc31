//! The vehicle's own failsafe: what its flight controller does when the external controller's
//! commands stop (PX4's offboard-loss action, say): hold the position where the commands were
//! lost, then descend slowly to the ground and stay there.

use nalgebra::{Quaternion, Vector3};
use scenario::VehicleParams;

use crate::{State, Wrench, attitude, setpoint};

/// Time constant of the final approach to the ground, s.
const FLARE_S: f64 = 1.0;

/// How the failsafe flies (`docs/reliability.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeParams {
    /// Hold the entry position this long before descending, s.
    pub hover_s: f64,
    /// Descent speed, m/s.
    pub descent_m_s: f64,
    /// Height of the ground, m (the launch point's).
    pub ground_z_m: f64,
    /// Position loop: acceleration per m of error and per m/s of velocity error.
    pub kp: f64,
    pub kd: f64,
    /// Attitude loop: angular acceleration per rad and per rad/s.
    pub attitude_kp: f64,
    pub attitude_kd: f64,
    pub max_tilt_deg: f64,
}

impl FailsafeParams {
    /// A gentle, well-damped law: position at 2 rad/s, attitude at 20 rad/s, 30° tilt.
    pub fn gentle(ground_z_m: f64) -> FailsafeParams {
        FailsafeParams {
            hover_s: 2.0,
            descent_m_s: 0.5,
            ground_z_m,
            kp: 4.0,
            kd: 4.0,
            attitude_kp: 400.0,
            attitude_kd: 36.0,
            max_tilt_deg: 30.0,
        }
    }
}

/// Hover-then-land, flown with the vehicle's true parameters (its own flight controller knows
/// them) on the true state.
#[derive(Debug, Clone, Copy)]
pub struct Failsafe {
    params: FailsafeParams,
    mass_kg: f64,
    gravity_m_s2: f64,
    inertia: Vector3<f64>,
    tilt_tan: f64,
    /// Entry time, hold position and heading.
    entry: Option<(f64, Vector3<f64>, f64)>,
}

impl Failsafe {
    pub fn new(vehicle: &VehicleParams, params: FailsafeParams) -> Failsafe {
        Failsafe {
            params,
            mass_kg: vehicle.mass_kg,
            gravity_m_s2: vehicle.gravity_m_s2,
            inertia: Vector3::from(vehicle.inertia_kg_m2),
            tilt_tan: params.max_tilt_deg.to_radians().tan(),
            entry: None,
        }
    }

    /// Takes over at `t_s`: the hold point is where the vehicle is (never below the ground).
    pub fn engage(&mut self, t_s: f64, state: &State) {
        let mut hold = state.position_m;
        hold.z = hold.z.max(self.params.ground_z_m);
        self.entry = Some((t_s, hold, attitude::yaw_rad(&state.attitude)));
    }

    pub fn is_engaged(&self) -> bool {
        self.entry.is_some()
    }

    pub fn release(&mut self) {
        self.entry = None;
    }

    /// Where the failsafe wants the vehicle at `t_s`: position and velocity. The height above
    /// the ground falls at the descent speed, then, from `descent_m_s * FLARE_S` up, decays
    /// exponentially with time constant `FLARE_S` (slope continuous), so the vehicle settles on
    /// the ground instead of overshooting through it.
    pub fn target(&self, t_s: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let (t0, hold, _) = self.entry?;
        let p = &self.params;
        let h0 = hold.z - p.ground_z_m;
        let flare_h = p.descent_m_s * FLARE_S;
        let t = (t_s - t0 - p.hover_s).max(0.0);
        let linear_until = ((h0 - flare_h) / p.descent_m_s).max(0.0);
        let (h, vz) = if t <= linear_until {
            let h = h0 - p.descent_m_s * t;
            (
                h,
                if t > 0.0 && h > flare_h {
                    -p.descent_m_s
                } else {
                    0.0
                },
            )
        } else {
            let h_start = h0.min(flare_h);
            let h = h_start * (-(t - linear_until) / FLARE_S).exp();
            (h, -h / FLARE_S)
        };
        Some((
            Vector3::new(hold.x, hold.y, p.ground_z_m + h),
            Vector3::new(0.0, 0.0, vz),
        ))
    }

    /// The wrench that flies the target from `state`; hover thrust when not engaged.
    pub fn command(&self, t_s: f64, state: &State) -> Wrench {
        let hover = Wrench::new(self.mass_kg * self.gravity_m_s2, Vector3::zeros());
        let (Some((position, velocity)), Some((_, _, yaw))) = (self.target(t_s), self.entry) else {
            return hover;
        };
        let p = &self.params;
        let accel = (position - state.position_m) * p.kp + (velocity - state.velocity_m_s) * p.kd;
        let force = (accel + Vector3::new(0.0, 0.0, self.gravity_m_s2)) * self.mass_kg;
        let (thrust, setpoint) = setpoint::thrust_and_attitude(&force, yaw, self.tilt_tan);
        let qe: Quaternion<f64> = attitude::error(&state.attitude, &setpoint);
        let angular = -2.0 * qe.imag() * p.attitude_kp - state.body_rate_rad_s * p.attitude_kd;
        Wrench::new(thrust, self.inertia.component_mul(&angular))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Plant;
    use scenario::{Disturbance, InitialState};

    #[test]
    fn hovers_then_lands_without_going_below_the_ground() {
        let vehicle = VehicleParams::PAPER;
        let initial = InitialState {
            position_m: [1.0, -0.5, 3.0],
            velocity_m_s: [1.0, 0.5, 1.0],
            yaw_rad: 0.3,
        };
        let mut plant = Plant::new(
            &vehicle,
            Disturbance::None,
            1,
            State::from_initial(&initial, 212.7),
        );
        let mut failsafe = Failsafe::new(&vehicle, FailsafeParams::gentle(0.0));
        failsafe.engage(0.0, plant.state());
        let mut lowest = f64::INFINITY;
        let dt = 0.002;
        for k in 0..7000 {
            let t = k as f64 * dt;
            let w = failsafe.command(t, plant.state());
            plant.step(t, dt, &w);
            lowest = lowest.min(plant.state().position_m.z);
            if (t - 1.9).abs() < 1e-9 {
                // Hovering at the entry point after the initial velocity is absorbed.
                assert!((plant.state().position_m - Vector3::new(1.0, -0.5, 3.0)).norm() < 0.5);
            }
        }
        let s = plant.state();
        assert!(s.is_finite());
        assert!(lowest > -0.05, "went down to {lowest} m");
        assert!(
            s.position_m.z.abs() < 0.02 && s.velocity_m_s.norm() < 0.02,
            "landed: {s:?}"
        );
        assert!((s.position_m.xy() - Vector3::new(1.0, -0.5, 0.0).xy()).norm() < 0.05);
    }
}

/// What flies the vehicle: the controller, the plant's own failsafe, or a blend of the two while
/// the controller takes the vehicle back. Only the bus knows their wire numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Flying the controller's commands (or holding its last one for a while).
    Normal,
    /// The controller is late or gone: the failsafe flies (hover, then land).
    Failsafe,
    /// Fresh commands are back: blending from the failsafe's wrench to the controller's.
    Handover,
}

/// The watchdog of the plant's command stream, in two stages:
///
/// 1. a command that misses its period's budget is not replaced: the last one is held;
/// 2. when no fresh command came for `timeout_ns`, or the controller's process is known dead,
///    the [`Failsafe`] flies the vehicle.
///
/// It gives the vehicle back after `recovery` consecutive fresh commands from a live controller,
/// blending linearly from the failsafe's wrench to the controller's over `handover` periods so
/// that the switch has no kick.
#[derive(Debug, Clone, Copy)]
pub struct Watchdog {
    failsafe: Failsafe,
    timeout_ns: u64,
    recovery: u32,
    handover: u32,
    mode: Mode,
    mode_since_tick: u64,
    last_fresh_ns: u64,
    streak: u32,
    blended: u32,
    held: Wrench,
}

impl Watchdog {
    /// `start_ns` counts as the last fresh command: the controller has `timeout_ns` to send its
    /// first one. `initial` is held until then.
    pub fn new(
        failsafe: Failsafe,
        timeout_ns: u64,
        recovery: u32,
        handover: u32,
        start_ns: u64,
        initial: Wrench,
    ) -> Watchdog {
        Watchdog {
            failsafe,
            timeout_ns,
            recovery: recovery.max(1),
            handover: handover.max(1),
            mode: Mode::Normal,
            mode_since_tick: 0,
            last_fresh_ns: start_ns,
            streak: 0,
            blended: 0,
            held: initial,
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn mode_since_tick(&self) -> u64 {
        self.mode_since_tick
    }

    fn enter(&mut self, mode: Mode, tick: u64) {
        self.mode = mode;
        self.mode_since_tick = tick;
    }

    /// The wrench to fly period `tick` (time `t_s`, wall clock `now_ns`) from `state`, given the
    /// controller's command if it came in time (`fresh`) and whether its process is dead.
    pub fn wrench(
        &mut self,
        now_ns: u64,
        tick: u64,
        t_s: f64,
        state: &State,
        fresh: Option<Wrench>,
        controller_dead: bool,
    ) -> Wrench {
        let fresh = fresh.filter(|_| !controller_dead);
        if fresh.is_some() {
            self.last_fresh_ns = now_ns;
        }
        let lost = controller_dead || now_ns.saturating_sub(self.last_fresh_ns) > self.timeout_ns;
        match self.mode {
            Mode::Normal if lost => {
                self.enter(Mode::Failsafe, tick);
                self.failsafe.engage(t_s, state);
                self.streak = 0;
            }
            Mode::Normal => {
                if let Some(w) = fresh {
                    self.held = w;
                }
                return self.held;
            }
            Mode::Handover if fresh.is_none() => {
                self.enter(Mode::Failsafe, tick);
                self.streak = 0;
            }
            Mode::Failsafe if fresh.is_some() => {
                self.streak += 1;
                if self.streak >= self.recovery {
                    self.enter(Mode::Handover, tick);
                    self.blended = 0;
                }
            }
            Mode::Failsafe => self.streak = 0,
            // Fresh commands during the hand-over: the blend below goes on.
            Mode::Handover => {}
        }
        let own = self.failsafe.command(t_s, state);
        match (self.mode, fresh) {
            (Mode::Handover, Some(w)) => {
                self.blended += 1;
                let share = f64::from(self.blended) / f64::from(self.handover);
                if self.blended >= self.handover {
                    self.enter(Mode::Normal, tick);
                    self.failsafe.release();
                    self.held = w;
                }
                Wrench::new(
                    own.thrust_n + share * (w.thrust_n - own.thrust_n),
                    own.torque_n_m + (w.torque_n_m - own.torque_n_m) * share,
                )
            }
            _ => own,
        }
    }
}

#[cfg(test)]
mod watchdog_tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn watchdog() -> (Watchdog, State) {
        let v = VehicleParams::PAPER;
        let failsafe = Failsafe::new(&v, FailsafeParams::gentle(0.0));
        let state = State::from_initial(
            &scenario::InitialState {
                position_m: [0.0, 0.0, 2.0],
                velocity_m_s: [0.0; 3],
                yaw_rad: 0.0,
            },
            212.7,
        );
        (
            Watchdog::new(failsafe, 250 * MS, 10, 25, 0, Wrench::default()),
            state,
        )
    }

    #[test]
    fn holds_then_fails_safe_on_timeout_and_recovers_after_fresh_commands() {
        let (mut w, s) = watchdog();
        let cmd = Wrench::new(12.0, Vector3::zeros());
        assert_eq!(w.wrench(0, 0, 0.0, &s, Some(cmd), false), cmd);
        // Stage 1: late commands, the last is held.
        for k in 1..=125 {
            assert_eq!(w.wrench(k * 2 * MS, k, 0.0, &s, None, false), cmd);
            assert_eq!(w.mode(), Mode::Normal);
        }
        // Stage 2: more than 250 ms without a fresh command.
        w.wrench(252 * MS, 126, 0.252, &s, None, false);
        assert_eq!((w.mode(), w.mode_since_tick()), (Mode::Failsafe, 126));
        // Nine fresh commands are not enough; the tenth starts the hand-over.
        for k in 127..136 {
            w.wrench(k * 2 * MS, k, 0.0, &s, Some(cmd), false);
            assert_eq!(w.mode(), Mode::Failsafe);
        }
        w.wrench(272 * MS, 136, 0.0, &s, Some(cmd), false);
        assert_eq!(w.mode(), Mode::Handover);
        let mut last = w.wrench(274 * MS, 137, 0.0, &s, Some(cmd), false).thrust_n;
        for k in 138..161 {
            let now = w.wrench(k * 2 * MS, k, 0.0, &s, Some(cmd), false).thrust_n;
            assert!(
                (now - last).abs() < 0.2,
                "the hand-over blends: {last} -> {now}"
            );
            last = now;
        }
        assert_eq!(w.mode(), Mode::Normal);
        assert_eq!(w.wrench(400 * MS, 162, 0.0, &s, Some(cmd), false), cmd);
    }

    /// Both bounds of the timeout, over periods and timeouts that do and do not divide each
    /// other: the watchdog holds while the last fresh command is at most `timeout` old, and
    /// fails safe at the first period after that, never later (one period of lateness at most).
    #[test]
    fn fails_safe_not_before_the_timeout_and_at_most_one_period_after() {
        let v = VehicleParams::PAPER;
        let (_, s) = watchdog();
        let cmd = Wrench::new(12.0, Vector3::zeros());
        for period_ns in [MS, 2 * MS, 3 * MS + 1, 7 * MS] {
            for timeout_ns in [5 * MS, 50 * MS, 250 * MS, 250 * MS + 1, 1_000 * MS] {
                for last_fresh_tick in [0u64, 3, 17] {
                    let failsafe = Failsafe::new(&v, FailsafeParams::gentle(0.0));
                    let mut w = Watchdog::new(failsafe, timeout_ns, 10, 25, 0, Wrench::default());
                    let mut tripped = None;
                    for k in 0..=last_fresh_tick + timeout_ns / period_ns + 3 {
                        let fresh = (k <= last_fresh_tick).then_some(cmd);
                        w.wrench(k * period_ns, k, 0.0, &s, fresh, false);
                        if w.mode() == Mode::Failsafe {
                            tripped = Some(k);
                            break;
                        }
                    }
                    let k = tripped.expect("it fails safe");
                    let silent_ns = (k - last_fresh_tick) * period_ns;
                    assert!(
                        silent_ns > timeout_ns && silent_ns <= timeout_ns + period_ns,
                        "period {period_ns} ns, timeout {timeout_ns} ns: failsafe after \
                         {silent_ns} ns of silence"
                    );
                    assert_eq!(w.mode_since_tick(), k);
                }
            }
        }
    }

    #[test]
    fn a_dead_controller_fails_safe_at_once_and_its_commands_do_not_count() {
        let (mut w, s) = watchdog();
        let cmd = Wrench::new(12.0, Vector3::zeros());
        w.wrench(0, 0, 0.0, &s, Some(cmd), false);
        w.wrench(2 * MS, 1, 0.002, &s, Some(cmd), true);
        assert_eq!(w.mode(), Mode::Failsafe);
        for k in 2..40 {
            w.wrench(k * 2 * MS, k, 0.0, &s, Some(cmd), true);
        }
        assert_eq!(w.mode(), Mode::Failsafe);
    }
}
