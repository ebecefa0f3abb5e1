"""Camera geometry of the simulator against OpenCV's pinhole projection and MuJoCo ray casts."""

from __future__ import annotations

import math

import cv2
import mujoco
import numpy as np
import pytest

from drivers.sim.core import Simulator
from tests.drivers.conftest import make_robot, make_world


def _cv_pose(robot, name):
    """World->camera rvec/tvec (OpenCV frame: x right, y down, z forward), robot at the origin, yaw 0.

    Built from elementary rotations, independently of drivers.sim.world.camera_frames.
    """
    cam = robot.camera
    alpha = cam.toe_in_rad if cam.rig == "toed_in" else 0.0
    if cam.rig == "mono":
        dy, yaw = 0.0, 0.0
    else:
        dy, yaw = (cam.baseline_m / 2, -alpha) if name == "left" else (-cam.baseline_m / 2, alpha)
    t = cam.tilt_rad
    Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    R0 = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # columns: x_c, y_c, z_c in the world
    R_wc = Rz @ Ry @ R0
    C = np.array([cam.x_m, cam.y_m + dy, cam.z_m])
    rvec, _ = cv2.Rodrigues(R_wc.T)
    return rvec, -R_wc.T @ C, R_wc, C


def _K(robot):
    cam = robot.camera
    f = (cam.width / 2) / math.tan(cam.hfov_rad / 2)
    return np.array([[f, 0, (cam.width - 1) / 2], [0, f, (cam.height - 1) / 2], [0, 0, 1.0]])


def _box_corners(x, y, yaw, lx, ly, lz):
    pts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for z in (0.0, lz):
                px, py = sx * lx / 2, sy * ly / 2
                pts.append((x + px * math.cos(yaw) - py * math.sin(yaw), y + px * math.sin(yaw) + py * math.cos(yaw), z))
    return np.array(pts)


RIGS = [("mono", 0.0, 0.0, 0.0), ("parallel", 0.45, 0.0, math.radians(8)),
        ("toed_in", 0.45, math.radians(12), math.radians(5))]


@pytest.mark.parametrize("rig,baseline,toe_in,tilt", RIGS)
def test_box_silhouette_matches_pinhole_projection(rig, baseline, toe_in, tilt):
    robot = make_robot(rig, baseline, toe_in, tilt, hfov_deg=48.8)
    box = {"name": "b", "size": [0.3, 0.4, 0.35], "pose": [2.2, 0.1, 0.4]}
    world = make_world([box])
    with Simulator(robot, world) as sim:
        K = _K(robot)
        for name in sim.cameras:
            mask, labels = sim.gt_mask(name)
            rvec, tvec, _, _ = _cv_pose(robot, name)
            proj, _ = cv2.projectPoints(_box_corners(2.2, 0.1, 0.4, 0.3, 0.4, 0.35), rvec, tvec, K, None)
            hull = cv2.convexHull(proj.reshape(-1, 2).astype(np.float32))
            h, w = mask.shape
            vv, uu = np.mgrid[0:h, 0:w]
            sd = np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), True)
                           for u, v in zip(uu.ravel(), vv.ravel())]).reshape(h, w)
            seen = mask == 1
            assert seen.sum() > 500
            wrong = seen != (sd > 0)
            # every disagreement lies within half a pixel of the predicted outline
            assert np.all(np.abs(sd[wrong]) <= 0.5 + 1e-6), (name, np.abs(sd[wrong]).max())


def test_box_corner_pixel_mono():
    robot = make_robot("mono", hfov_deg=48.8)
    # frontal box, taller than the camera: its near face's top-left corner is the mask's top-left
    world = make_world([{"name": "b", "size": [0.2, 0.5, 0.8], "pose": [2.0, 0.0, 0.0]}])
    with Simulator(robot, world) as sim:
        mask, _ = sim.gt_mask()
        K = _K(robot)
        rvec, tvec, _, _ = _cv_pose(robot, "left")
        corner = np.array([[2.0 - 0.1, 0.25, 0.8]])
        (u, v), = cv2.projectPoints(corner, rvec, tvec, K, None)[0].reshape(-1, 2)
        rows, cols = np.nonzero(mask == 1)
        # the region starts at the first pixel centre past the edge: the edge is half a pixel before
        assert abs((cols.min() - 0.5) - u) <= 0.5
        assert abs((rows.min() - 0.5) - v) <= 0.5


def test_rendered_depth_matches_ray_cast():
    robot = make_robot("parallel", 0.2, tilt=math.radians(10))
    world = make_world([{"name": "b", "size": [0.4, 0.6, 0.5], "pose": [2.5, -0.2, 0.3]}], walls=True)
    with Simulator(robot, world) as sim:
        depth = sim.depth("left")
        K = _K(robot)
        _, _, R_wc, C = _cv_pose(robot, "left")
        rng = np.random.default_rng(1)
        checked = 0
        for u, v in zip(rng.integers(0, 320, 60), rng.integers(0, 240, 60)):
            d = np.linalg.solve(K, [u, v, 1.0])  # camera frame, z = 1
            ray = R_wc @ d
            geom = np.zeros(1, np.int32)
            dist = mujoco.mj_ray(sim.model, sim.data, C, ray / np.linalg.norm(ray), None, 1, sim.robot_body, geom)
            if dist < 0:
                assert np.isnan(depth[v, u])
                continue
            z = dist / np.linalg.norm(d)  # depth along the optical axis
            assert depth[v, u] == pytest.approx(z, rel=2e-3, abs=2e-3)
            checked += 1
        assert checked > 40


def test_distortion_map_follows_opencv_model():
    robot = make_robot("mono", k1=-0.12, k2=0.03)
    with Simulator(robot, make_world([])) as sim:
        mx, my = sim._distortion_map(320, 240)
        K = _K(robot)
        f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
        for u, v in [(0, 0), (319, 239), (40, 200), (160, 120), (300, 17)]:
            pt = np.array([[(mx[v, u] - cx) / f, (my[v, u] - cy) / f, 1.0]])
            pu, pv = cv2.projectPoints(pt, np.zeros(3), np.zeros(3), K, np.array([-0.12, 0.03, 0, 0, 0]))[0].reshape(-1, 2)[0]
            assert (pu, pv) == pytest.approx((u, v), abs=1e-3)
        img = sim.render_mono()
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8


def test_intrinsics_and_fovy():
    robot = make_robot("toed_in", 0.45, math.radians(12), hfov_deg=48.8)
    with Simulator(robot, make_world([])) as sim:
        k = sim.camera_intrinsics()
        assert k["fx"] == pytest.approx(160 / math.tan(math.radians(24.4)))
        assert (k["cx"], k["cy"]) == (159.5, 119.5)
        cam_id = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_CAMERA, "left")
        fovy = math.radians(sim.model.cam_fovy[cam_id])
        assert 120 / math.tan(fovy / 2) == pytest.approx(k["fx"])


def test_msaa_blends_colour_edges_only():
    """``msaa_samples`` anti-aliases the colour image's edges (coverage steps of 1/4 on llvmpipe),
    leaves the interior and far-from-edge pixels as they were, and never touches gt_mask / gt_depth;
    the default (0) is exact pixel-centre rasterisation."""
    robot = make_robot("mono", hfov_deg=60.0)
    # frontal box taller than the camera: only its front face is seen, edges at sub-pixel offsets
    world = make_world([{"name": "b", "size": [0.4, 0.4, 0.8], "pose": [3.0, 0.0137, 0.0], "rgba": [1, 1, 0, 1]}])
    out = {}
    for n in (0, 4):
        with Simulator(robot, world, msaa_samples=n) as sim:
            assert f'offsamples="{n}"' in sim.xml
            out[n] = (sim.render_mono().astype(int), *sim.gt_mask(), sim.depth())
    (a, ma, la, da), (b, mb, lb, db) = out[0], out[4]
    assert la == lb and np.array_equal(ma, mb)
    assert np.array_equal(np.isnan(da), np.isnan(db)) and np.allclose(da, db, equal_nan=True)
    obj = ma == 1
    edge = obj ^ cv2.erode(obj.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    edge |= cv2.dilate(obj.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~obj
    changed = np.abs(a - b).max(axis=2) > 0
    assert changed[edge].sum() > 20  # partly covered edge pixels are blended
    inner = cv2.erode(obj.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert not changed[inner].any()
    with pytest.raises(ValueError):
        Simulator(robot, world, msaa_samples=-1)
