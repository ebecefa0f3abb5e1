"""Drive and odometry models of the simulator: track voltages, wheel encoders, potentiometers.

Spec: robotank.md "Robot and sensors" (+-10 V servo valves, potentiometer sawtooth odometry) and
"Kinematics" (Eq. 5.1-5.10: ``v = (V_L + V_R)/2``, ``omega = (V_R - V_L)/L``).
"""

from __future__ import annotations

import math

import numpy as np


def track_speed(volts: float, deadband: float, saturation: float, gain: float) -> float:
    """Track speed (m/s) for a servo-valve voltage (V).

    ``0`` within ``|V| <= deadband``; ``gain * sign(V) * (min(|V|, saturation) - deadband)`` beyond
    (interpretation: the thesis states speed proportional to voltage; deadband and saturation are
    the valve's non-idealities).

    Examples
    --------
    >>> track_speed(5.0, 1.0, 9.0, 0.05)
    0.2
    """
    a = abs(volts)
    if a <= deadband:
        return 0.0
    return math.copysign(gain * (min(a, saturation) - deadband), volts)


def tracks_to_twist(v_left: float, v_right: float, track_width_m: float) -> tuple[float, float]:
    """``(v, omega)`` of a skid-steer base from its track speeds (robotank.md Eq. 5.1-5.10)."""
    return 0.5 * (v_left + v_right), (v_right - v_left) / track_width_m


def integrate_arc(x: float, y: float, theta: float, v: float, omega: float, dt: float) -> tuple[float, float, float]:
    """Exact pose after moving ``dt`` seconds at constant ``(v, omega)`` (unicycle arc)."""
    if abs(omega) < 1e-12:
        return x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta
    th2 = theta + omega * dt
    r = v / omega
    return x + r * (math.sin(th2) - math.sin(theta)), y - r * (math.cos(th2) - math.cos(theta)), th2


class EncoderOdometry:
    """Wheel-encoder dead reckoning with seeded multiplicative noise per wheel increment."""

    def __init__(self, track_width_m: float, noise: float, rng: np.random.Generator,
                 pose: tuple[float, float, float] = (0.0, 0.0, 0.0)):
        self.L = track_width_m
        self.noise = noise
        self.rng = rng
        self.x, self.y, self.theta = pose
        self.left_m = self.right_m = self.distance_m = 0.0
        self.v = self.omega = 0.0

    def update(self, d_left: float, d_right: float, dt: float) -> None:
        """Add one tick of true wheel travel (m); the measured travel carries the noise."""
        if self.noise > 0:
            d_left *= 1.0 + self.rng.normal(0.0, self.noise)
            d_right *= 1.0 + self.rng.normal(0.0, self.noise)
        ds = 0.5 * (d_left + d_right)
        dth = (d_right - d_left) / self.L
        self.x += ds * math.cos(self.theta + 0.5 * dth)
        self.y += ds * math.sin(self.theta + 0.5 * dth)
        self.theta = math.atan2(math.sin(self.theta + dth), math.cos(self.theta + dth))
        self.left_m += d_left
        self.right_m += d_right
        self.distance_m += abs(ds)
        self.v = ds / dt if dt > 0 else 0.0
        self.omega = dth / dt if dt > 0 else 0.0


def potentiometer_volts(distance_m: float, pulley_radius_m: float, v_max: float, noise_v: float,
                        rng: np.random.Generator) -> float:
    """Sawtooth voltage of an infinite-turn potentiometer driven by a pulley (robotank.md).

    One ramp 0 -> ``v_max`` per pulley revolution (``2 pi r`` of track travel), plus Gaussian noise,
    clipped to ``[0, v_max]``.
    """
    turns = distance_m / (2 * math.pi * pulley_radius_m)
    v = v_max * (turns - math.floor(turns))
    if noise_v > 0:
        v += rng.normal(0.0, noise_v)
    return float(min(max(v, 0.0), v_max))


def unwrap_potentiometer(volts: np.ndarray, v_max: float, pulley_radius_m: float | None = None) -> np.ndarray:
    """Cumulative travel from a sampled sawtooth potentiometer signal.

    The voltage is read as a phase ``2 pi V / v_max`` and unwrapped (a jump of more than half a
    revolution between samples is a wrap), so samples must be taken faster than half a pulley
    revolution per sample. Returns turns since the first sample, or metres of track travel
    (``turns * 2 pi r``) when ``pulley_radius_m`` is given.

    Examples
    --------
    >>> float(unwrap_potentiometer(np.array([4.0, 4.8, 0.5, 1.5]), 5.0)[-1])
    0.5
    """
    v = np.asarray(volts, float)
    phase = np.unwrap(2 * np.pi * v / v_max)
    turns = (phase - phase[0]) / (2 * np.pi)
    return turns if pulley_radius_m is None else turns * 2 * np.pi * pulley_radius_m
