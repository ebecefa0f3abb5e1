"""Regression tests for bugs found in the review of b3e3453..7e959be (session 2)."""

import math

import numpy as np
import pytest

from nav_core.plugin import Context
from plugins.stereo.monocular import Monocular
from schemas.messages import InterestPoints, Mask, Odometry

HFOV, W, H = math.radians(48.8), 320, 240
F = (W / 2) / math.tan(HFOV / 2)


def _u(x_right, z):
    return (W - 1) / 2 + F * x_right / z


def _mask_and_points(z, x0=-0.3, x1=0.25):
    m = np.zeros((H, W), np.uint8)
    a, b = _u(x0, z), _u(x1, z)
    m[90:150, int(round(a + 0.5)) : int(round(b + 0.5))] = 100
    pts = np.array([[a, 90], [b, 90], [a, 149], [b, 149]], np.float32)
    return m, InterestPoints(points=pts, scores=np.ones(4, np.float32), region=np.arange(4, dtype=np.int32))


def test_tracking_moves_the_obstacle_about_the_robot_not_the_camera():
    """Dead reckoning with the camera mounted ``x_m`` ahead of the odometry origin: after turning in
    place by ``dtheta`` the obstacle, measured from the camera, must be the camera-frame image of the
    same world point (closed form), not the point rotated about the camera centre."""
    cam_x, dtheta = 0.2, 0.3
    node = Monocular({"hfov_rad": HFOV, "min_baseline_m": 0.4}, Context(robot={"camera": {"x_m": cam_x}}))
    node.setup()
    m1, p1 = _mask_and_points(2.5)
    m2, p2 = _mask_and_points(2.0)
    assert not node.process(mask=Mask(data=m1), points=p1, odom=Odometry(x=0.0))["range"].valid
    est = node.process(mask=Mask(data=m2), points=p2, odom=Odometry(x=0.5))["range"]
    assert est.valid and est.ranges[0] == pytest.approx(2.0, rel=1e-4)
    z, y = float(est.ranges[0]), float(est.lateral[0])
    t = node.process(mask=Mask(data=m2), odom=Odometry(x=0.5, theta=dtheta))["range"]  # turn in place
    assert t.valid and t.method.endswith("+tracked")
    # the point in the robot frame is (z + cam_x, y); rotate by -dtheta, back to the camera
    c, s = math.cos(dtheta), math.sin(dtheta)
    xb, yb = c * (z + cam_x) + s * y, -s * (z + cam_x) + c * y
    assert t.ranges[0] == pytest.approx(xb - cam_x, abs=1e-9)
    assert t.lateral[0] == pytest.approx(yb, abs=1e-9)
