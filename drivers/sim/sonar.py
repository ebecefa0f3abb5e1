"""Sonar ring model: beam cones ray-cast with ``mujoco.mj_multiRay``, specular loss, crosstalk, noise.

Spec: atrv.md "Robot and sensors" (24 sonars, reliable within 2 m), patrolbot.md "Sonar obstacle
avoidance" (crosstalk: a sonar receiving another's echo reports a too-short range; a firing
schedule s1..s6 avoids it).

Model (interpretation, each part a parameter of ``schemas.robot.Sonar``):

- each sensor's beam is a horizontal fan of ``rays`` rays over ``beam_width_rad`` in the sonar
  plane ``z_m`` (objects entirely below the plane are not seen: the ATRV Type II obstacles);
- a ray echoes when it hits within ``max_range_m`` at an incidence angle (between the ray and
  the surface normal) of at most ``max_incidence_rad``; beyond, the echo is reflected away
  (specular loss). The sensor's own range is its nearest echo;
- crosstalk: a sensor fired in the same slot as a ring neighbour (index +-1) also hears the
  neighbour's echo, which arrives after ``r_j + |p_i - p_j| / 2``; it reports the shorter of the two
  with probability ``crosstalk``;
- Gaussian noise ``noise_std_m``; no echo reports ``max_range_m`` (valid); below ``min_range_m``
  is invalid; sensors not in any slot are not fired (invalid).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def slots_of(count: int, schedule: list[list[int]] | None) -> np.ndarray:
    """Slot index per sensor (-1 = never fired); ``None`` fires every sensor in slot 0."""
    slot = np.full(count, -1, np.int64)
    if schedule is None:
        slot[:] = 0
        return slot
    from schemas.robot import schedule_problem  # the check navflow check runs, with its words

    if (why := schedule_problem(schedule, count)) is not None:
        raise ValueError(f"sonar schedule: {why}")
    for k, group in enumerate(schedule):
        slot[list(group)] = k
    return slot


def own_echoes(model: mujoco.MjModel, data: mujoco.MjData, sensors_world: np.ndarray, z: float,
               beam_width_rad: float, rays: int, max_range_m: float, max_incidence_rad: float,
               exclude_body: int) -> np.ndarray:
    """Nearest echo of each sensor's own pulse (m; inf when none).

    Parameters
    ----------
    sensors_world : (N, 3) float64, sensor x, y (m) and yaw (rad) in the world frame.
    z : height of the sonar plane (m).
    """
    n = len(sensors_world)
    offs = np.linspace(-beam_width_rad / 2, beam_width_rad / 2, rays) if rays > 1 else np.zeros(1)
    geomid = np.zeros(rays, np.int32)
    dist = np.zeros(rays, np.float64)
    normal = np.zeros(3 * rays, np.float64)
    cos_max = math.cos(max_incidence_rad)
    out = np.full(n, np.inf)
    for i in range(n):
        x, y, yaw = sensors_world[i]
        ang = yaw + offs
        vec = np.zeros((rays, 3))
        vec[:, 0] = np.cos(ang)
        vec[:, 1] = np.sin(ang)
        mujoco.mj_multiRay(model, data, np.array([x, y, z]), vec.reshape(-1), None, 1, exclude_body,
                           geomid, dist, normal, rays, max_range_m)
        nrm = normal.reshape(rays, 3)
        hit = (geomid >= 0) & (dist >= 0) & (dist <= max_range_m)
        cos_inc = np.abs(np.einsum("ij,ij->i", vec, nrm))
        echo = hit & (cos_inc >= cos_max)
        if echo.any():
            out[i] = float(dist[echo].min())
    return out


def apply_sonar_model(own: np.ndarray, sensors_world: np.ndarray, slot: np.ndarray, max_range_m: float,
                      min_range_m: float, noise_std_m: float, crosstalk: float,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Crosstalk, noise and range limits on the sensors' own echoes -> (ranges, valid)."""
    n = len(own)
    r = own.copy()
    for i in range(n):
        if slot[i] < 0 or n < 2:
            continue
        for j in {(i - 1) % n, (i + 1) % n} - {i}:
            if slot[j] != slot[i] or not np.isfinite(own[j]):
                continue
            via = own[j] + 0.5 * math.hypot(*(sensors_world[i, :2] - sensors_world[j, :2]))
            if via < r[i] and rng.random() < crosstalk:
                r[i] = via
    noise = rng.normal(0.0, noise_std_m, n) if noise_std_m > 0 else np.zeros(n)
    echo = np.isfinite(r)
    ranges = np.where(echo, r + noise, max_range_m)
    ranges = np.minimum(ranges, max_range_m)
    valid = (slot >= 0) & (ranges >= min_range_m)
    ranges = np.where(valid, ranges, np.where(slot >= 0, min_range_m, max_range_m))
    return ranges, valid
