"""A port of quadloop's PID baseline (`controller/src/pid.rs`, gains `gains/pid.toml`): position
PID with acceleration feed-forward and hover-thrust compensation, feeding a quaternion attitude
PD, on the nominal mass and inertia. Pure Python (no numpy), so that a period costs tens of µs.
"""

import math
from dataclasses import dataclass, field


@dataclass
class Vehicle:
    """The nominal vehicle of `scenarios/nominal.toml` (the paper's Table VI)."""

    mass_kg: float = 1.0
    gravity_m_s2: float = 9.81
    inertia_kg_m2: tuple = (8.1e-3, 8.1e-3, 14.23e-3)


@dataclass
class PidGains:
    """`gains/pid.toml`: position loop (s+1)^2 (s+4), attitude loop 20 rad/s at damping 0.9."""

    kp: tuple = (9.0, 9.0, 9.0)
    ki: tuple = (4.0, 4.0, 4.0)
    kd: tuple = (6.0, 6.0, 6.0)
    integral_limit_m_s: tuple = (5.0, 5.0, 5.0)
    attitude_kp: tuple = (400.0, 400.0, 400.0)
    attitude_kd: tuple = (36.0, 36.0, 36.0)
    max_tilt_deg: float = 45.0


@dataclass
class Helix:
    """`x = r (1 - cos wt)`, `y = r sin wt`, `z = v t`, constant yaw: with the defaults, the
    paper's helix (`scenarios/nominal.toml`)."""

    radius_m: float = 1.0
    angular_rate_rad_s: float = 1.0
    climb_rate_m_s: float = 1.0
    yaw_rad: float = 0.0

    def at(self, t_s):
        """Position, velocity and acceleration at `t_s`."""
        r, w, v = self.radius_m, self.angular_rate_rad_s, self.climb_rate_m_s
        c, s = math.cos(w * t_s), math.sin(w * t_s)
        return (
            (r * (1.0 - c), r * s, v * t_s),
            (r * w * s, r * w * c, v),
            (r * w * w * c, -r * w * w * s, 0.0),
        )


def thrust_and_attitude(force_n, yaw_rad, max_tilt_tan):
    """`plant/src/setpoint.rs`: the thrust `|F|` and the attitude whose body z axis points along
    `F` with heading `yaw_rad`, the tilt limited by shortening the horizontal part."""
    fx, fy, fz = force_n
    vertical = max(fz, 1e-6)
    horizontal = math.hypot(fx, fy)
    limit = vertical * max_tilt_tan
    if horizontal > limit:
        scale = limit / horizontal
        fx, fy = fx * scale, fy * scale
    fz = vertical
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3 = (fx / thrust, fy / thrust, fz / thrust)
    lateral = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    c = _cross(lateral, b3)
    n = math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
    b1 = (c[0] / n, c[1] / n, c[2] / n) if n > 1e-9 else (1.0, 0.0, 0.0)
    b2 = _cross(b3, b1)
    return thrust, _quaternion_from_columns(b1, b2, b3)


def _cross(a, b):
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def _quaternion_from_columns(c1, c2, c3):
    """The unit quaternion `[w, x, y, z]` (w >= 0) of the rotation matrix with columns c1..c3."""
    m00, m10, m20 = c1
    m01, m11, m21 = c2
    m02, m12, m22 = c3
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return q if q[0] >= 0.0 else tuple(-v for v in q)


def _quaternion_product(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def attitude_error(q, setpoint):
    """`plant/src/attitude.rs`: `setpoint* q`, in the hemisphere w >= 0."""
    conj = (setpoint[0], -setpoint[1], -setpoint[2], -setpoint[3])
    e = _quaternion_product(conj, q)
    return e if e[0] >= 0.0 else tuple(-v for v in e)


@dataclass
class Output:
    u: tuple
    attitude_setpoint: tuple


@dataclass
class Pid:
    gains: PidGains = field(default_factory=PidGains)
    vehicle: Vehicle = field(default_factory=Vehicle)
    integral: list = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def reset(self):
        self.integral = [0.0, 0.0, 0.0]

    def update(self, position_m, velocity_m_s, attitude, body_rate_rad_s, reference, yaw_rad, dt_s):
        """One period: `reference` is (position, velocity, acceleration) at the state's time."""
        g, v = self.gains, self.vehicle
        r_pos, r_vel, r_acc = reference
        force = [0.0, 0.0, 0.0]
        for i in range(3):
            e = r_pos[i] - position_m[i]
            e_dot = r_vel[i] - velocity_m_s[i]
            limit = g.integral_limit_m_s[i]
            self.integral[i] = min(max(self.integral[i] + e * dt_s, -limit), limit)
            accel = r_acc[i] + g.kp[i] * e + g.kd[i] * e_dot + g.ki[i] * self.integral[i]
            force[i] = accel * v.mass_kg
        force[2] += v.gravity_m_s2 * v.mass_kg
        thrust, setpoint = thrust_and_attitude(
            force, yaw_rad, math.tan(math.radians(g.max_tilt_deg))
        )
        # -2 e_imag is the rotation vector from the actual to the desired attitude, for small
        # errors.
        qe = attitude_error(attitude, setpoint)
        torque = tuple(
            v.inertia_kg_m2[i]
            * (-2.0 * g.attitude_kp[i] * qe[i + 1] - g.attitude_kd[i] * body_rate_rad_s[i])
            for i in range(3)
        )
        return Output(u=(thrust,) + torque, attitude_setpoint=setpoint)
