"""Helpers for the driver tests: small robot profiles and worlds built in code."""

from __future__ import annotations

import math

import numpy as np
import pytest

from schemas.robot import RobotProfile, World


def make_robot(rig: str = "mono", baseline: float = 0.0, toe_in: float = 0.0, tilt: float = 0.0,
               hfov_deg: float = 60.0, width: int = 320, height: int = 240, sonar: dict | None = None,
               drive: dict | None = None, k1: float = 0.0, k2: float = 0.0) -> RobotProfile:
    d = {"name": "test", "footprint": {"length_m": 0.5, "width_m": 0.4, "height_m": 0.3},
         "drive": {"kind": "diff", "max_v": 1.0, "max_omega": 2.0, "max_accel": 1e6, "max_alpha": 1e6,
                   "track_width_m": 0.4, "encoder_noise": 0.0, **(drive or {})},
         "camera": {"rig": rig, "baseline_m": baseline, "toe_in_rad": toe_in, "hfov_rad": math.radians(hfov_deg),
                    "width": width, "height": height, "x_m": 0.1, "y_m": 0.0, "z_m": 0.5, "tilt_rad": tilt,
                    "k1": k1, "k2": k2, "fps": 10},
         "sonar": sonar}
    return RobotProfile.model_validate(d)


def make_world(boxes: list[dict], walls: bool = False, **kw) -> World:
    return World.model_validate({"name": "t", "arena": {"length_m": 20, "width_m": 20, "walls": walls,
                                                        "floor_texture": "plain"}, "boxes": boxes, **kw})


def atrv_sonar(**kw) -> dict:
    return {"count": 24, "ring_radius_m": 0.3, "z_m": 0.25, "max_range_m": 2.0, "min_range_m": 0.05,
            "noise_std_m": 0.0, **kw}


@pytest.fixture
def rng():
    return np.random.default_rng(0)
