"""stereo.monocular against closed-form projections of a box edge at two robot positions."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nav_core.plugin import Context, check_plugin_class
from plugins.stereo.monocular import Monocular, depth_from_motion, derotate_u, edge_pairs, vertical_edges
from schemas.messages import InterestPoints, Mask, Odometry

HFOV, W, H = math.radians(48.8), 320, 240
F = (W / 2) / math.tan(HFOV / 2)

REPO = Path(__file__).resolve().parents[2]


def _u(x_right, z):
    return (W - 1) / 2 + F * x_right / z


def _box_mask(z, x0=-0.3, x1=0.25):
    """Mask of a box face spanning x0..x1 (m, right positive) at depth z, edges rounded to pixels."""
    m = np.zeros((H, W), np.uint8)
    a, b = _u(x0, z), _u(x1, z)
    m[90:150, int(round(a + 0.5)) : int(round(b + 0.5))] = 100  # pixel centres inside [a, b]
    return m, a, b


def _points(z, x0=-0.3, x1=0.25):
    a, b = _u(x0, z), _u(x1, z)
    pts = np.array([[a, 90], [b, 90], [a, 149], [b, 149]], np.float32)
    return InterestPoints(points=pts, scores=np.ones(4, np.float32), region=np.arange(4, dtype=np.int32))


def test_eq8_closed_form():
    z1, b = 3.0, 0.6
    x = np.array([-0.4, 0.3, 0.9])
    d = depth_from_motion(_u(x, z1), _u(x, z1 - b), b, W)
    np.testing.assert_allclose(d, z1 - b, rtol=1e-5)  # float rounding of u only
    assert np.isnan(depth_from_motion(np.array([159.5]), np.array([159.5]), b, W)[0])  # no image motion


def _run(node, z_first, b, z_noise=0.0, method="interest_points"):
    m1, _, _ = _box_mask(z_first)
    m2, _, _ = _box_mask(z_first - b)
    out1 = node.process(mask=Mask(data=m1), points=_points(z_first), odom=Odometry(x=0.0))["range"]
    assert not out1.valid
    return node.process(mask=Mask(data=m2), points=_points(z_first - b), odom=Odometry(x=b * (1 + z_noise)))["range"]


def test_plugin_interest_points_exact():
    assert check_plugin_class(Monocular) == []
    node = Monocular({"hfov_rad": HFOV})
    node.setup()
    est = _run(node, 2.5, 0.5)
    assert est.valid and est.ranges[0] == pytest.approx(2.0, rel=1e-4)
    assert est.lateral[0] == pytest.approx(-(-0.3 + 0.25) / 2, abs=1e-3)


@pytest.mark.parametrize("noise", [-0.05, 0.02, 0.1])
def test_odometry_noise_scales_depth(noise):
    node = Monocular({}, Context(robot={"camera": {"hfov_rad": HFOV}}))
    node.setup()
    est = _run(node, 2.5, 0.5, z_noise=noise)
    # Z - B is proportional to B: a relative baseline error is the same relative depth error
    assert est.ranges[0] == pytest.approx(2.0 * (1 + noise), rel=1e-4)


def test_subtraction_line_scan():
    m1, a1, b1 = _box_mask(2.5)
    m2, a2, b2 = _box_mask(2.0)
    pairs = edge_pairs(m1, m2)
    assert pairs.shape == (2 * 60, 3)
    left = pairs[pairs[:, 1] < 160]
    assert np.all(np.abs(left[:, 0] - a1) <= 0.5) and np.all(np.abs(left[:, 1] - a2) <= 0.5)
    node = Monocular({"hfov_rad": HFOV, "method": "subtraction"})
    node.setup()
    est = _run(node, 2.5, 0.5, method="subtraction")
    assert est.valid and est.ranges[0] == pytest.approx(2.0, rel=0.05)


def test_short_baseline_and_turn_are_invalid():
    node = Monocular({"hfov_rad": HFOV, "min_baseline_m": 0.2})
    node.setup()
    m, _, _ = _box_mask(2.5)
    assert not node.process(mask=Mask(data=m), odom=Odometry())["range"].valid
    est = node.process(mask=Mask(data=m), odom=Odometry(x=0.05))["range"]
    assert not est.valid and "baseline" in est.reason
    est = node.process(mask=Mask(data=m), odom=Odometry(x=0.5, theta=0.5))["range"]
    assert not est.valid and "turned" in est.reason
    est = node.process(mask=Mask(data=m), odom=Odometry(x=0.5 + 0.3 * math.cos(0.5), y=0.3 * math.sin(0.5), theta=0.5))["range"]
    assert not est.valid and "no corresponding" in est.reason  # no points given, no image motion
    assert edge_pairs(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8)).shape == (0, 3)


def _project(pts_world, cam_xy, yaw):
    """Pixel abscissae of world points (x fwd, y left) seen by a camera at cam_xy with heading yaw."""
    d = pts_world - np.asarray(cam_xy)
    zc = d[:, 0] * math.cos(yaw) + d[:, 1] * math.sin(yaw)  # along the optical axis
    left = -d[:, 0] * math.sin(yaw) + d[:, 1] * math.cos(yaw)
    return (W - 1) / 2 + F * (-left) / zc, zc


def test_derotation_is_exact_for_a_pure_rotation():
    pts = np.array([[3.0, 0.4], [2.0, -0.5], [4.0, 1.0]])
    u1, _ = _project(pts, (0, 0), 0.0)
    u2, _ = _project(pts, (0, 0), 0.2)
    np.testing.assert_allclose(derotate_u(u1, 0.2, W, HFOV), u2, atol=1e-9)


def test_range_while_turning_matches_the_closed_form():
    """The robot drives an arc (0.15 rad heading change): derotated Eq. 8 gives the true depth."""
    node = Monocular({"hfov_rad": HFOV}, Context(robot={"camera": {"hfov_rad": HFOV, "x_m": 0.0}}))
    node.setup()
    corners = np.array([[3.0, 0.3], [3.0, -0.25], [3.0, 0.3], [3.0, -0.25]])
    v = np.array([90, 90, 149, 149], np.float32)
    pose2 = (0.5, 0.04, 0.15)
    u1, _ = _project(corners, (0, 0), 0.0)
    u2, z2 = _project(corners, pose2[:2], pose2[2])
    def mask(u):
        m = np.zeros((H, W), np.uint8)
        m[90:150, int(round(u.min() + 0.5)):int(round(u.max() + 0.5))] = 100
        return Mask(data=m)

    ip = lambda u: InterestPoints(points=np.c_[u, v].astype(np.float32), scores=np.ones(4, np.float32),
                                  region=np.arange(4, dtype=np.int32))
    assert not node.process(mask=mask(u1), points=ip(u1), odom=Odometry())["range"].valid
    est = node.process(mask=mask(u2), points=ip(u2), odom=Odometry(x=pose2[0], y=pose2[1], theta=pose2[2]))["range"]
    assert est.valid, est.reason
    # the two inner measurements (drop min and max) of depths 2.51, 2.51, 2.43, 2.43 m
    assert est.ranges[0] == pytest.approx(float(np.median(z2)), rel=1e-3)


# --- refine=radial: epipolar rays from the focus of expansion (regression: region-index pairing) ---
def _plane_image(z, tilt):
    """Cb-like plane of a fronto-parallel textured wall at depth z (m) seen by a camera pitched down
    by tilt: pixel (u, v) -> levelled ray (a, b) (closed form, independent of the plugin) -> the wall
    point (a z, b z) -> a smooth texture of blobs (m)."""
    from math import cos, sin
    k = 1.0 / F
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    xn, yn = k * (uu - (W - 1) / 2), k * (vv - (H - 1) / 2)
    den = cos(tilt) - yn * sin(tilt)
    X, Y = xn / den * z, (yn * cos(tilt) + sin(tilt)) / den * z
    img = np.full((H, W), 128.0)
    for cx, cy, amp in ((0.3, 0.1, 60), (-0.25, 0.2, -50), (0.1, -0.15, 40), (-0.1, 0.35, 55)):
        img += amp * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 0.08 ** 2))
    return img, X, Y


def _flank_pixels(X, Y):
    """Pixels nearest to points on the four blobs' flanks (one blob sigma off the centre), (4, 2)."""
    out = []
    for wx, wy in ((0.38, 0.1), (-0.33, 0.2), (0.1, -0.07), (-0.1, 0.43)):
        v, u = np.unravel_index(np.argmin((X - wx) ** 2 + (Y - wy) ** 2), X.shape)
        out.append((u, v))
    return np.array(out, float)


@pytest.mark.parametrize("tilt", [0.0, math.radians(10)])
def test_radial_match_finds_the_scale_of_a_receding_wall(tilt):
    from plugins.stereo.monocular import radial_match
    z2, b = 2.0, 0.8
    p1, _, _ = _plane_image(z2 + b, tilt)
    p2, X, Y = _plane_image(z2, tilt)
    pts = _flank_pixels(X, Y)[:3]
    s, score = radial_match(p1, p2, pts, HFOV, tilt, 9, 0.2, subpixel=True)
    np.testing.assert_allclose(s, z2 / (z2 + b), atol=0.01)
    assert np.all(score > 0.95)
    s_int, _ = radial_match(p1, p2, pts, HFOV, tilt, 9, 0.2, subpixel=False)
    assert np.all(np.abs(s - z2 / (z2 + b)) <= np.abs(s_int - z2 / (z2 + b)) + 1e-3)


def test_plugin_radial_refine_recovers_depth_where_region_pairs_swap():
    """The region maximum of a quadrant is a different corner in the two captures (swapped here):
    region-index pairing is wrong, the radial re-finding along the epipolar ray is right."""
    from schemas.messages import Image
    tilt = math.radians(10)
    z2, b = 2.0, 0.8
    p1, _, _ = _plane_image(z2 + b, tilt)
    p2, X, Y = _plane_image(z2, tilt)
    def img(p):  # the texture in the blue channel: Cb = 64 + p / 2
        bgr = np.full((H, W, 3), 128, np.uint8)
        bgr[..., 0] = np.clip(p, 0, 255).astype(np.uint8)
        return Image(data=bgr)

    m = np.zeros((H, W), np.uint8)
    m[60:200, 40:280] = 100
    pts2 = _flank_pixels(X, Y).astype(np.float32)
    pts1 = pts2[[1, 0, 3, 2]]  # another corner per region
    ip = lambda pts: InterestPoints(points=pts, scores=np.ones(4, np.float32), region=np.arange(4, dtype=np.int32))
    ctx = Context(robot={"camera": {"hfov_rad": HFOV, "x_m": 0.0, "tilt_rad": tilt}})
    res = {}
    for refine in ("none", "radial"):
        node = Monocular({"refine": refine, "subpixel": True, "derotate": False}, ctx)
        node.setup()
        node.process(mask=Mask(data=m), points=ip(pts1), odom=Odometry(x=0.0), image=img(p1))
        res[refine] = node.process(mask=Mask(data=m), points=ip(pts2), odom=Odometry(x=b), image=img(p2))["range"]
    assert res["radial"].valid and res["radial"].ranges[0] == pytest.approx(z2, rel=0.02)
    assert not res["none"].valid or abs(res["none"].ranges[0] - z2) > 0.1 * z2


# --- refine=radial at a box's top corner: two depths in one window (regression: Z 2-6 % too large) ---
BOX_X, BOX_HEIGHT_M, BOX_LENGTH_M, CAM_Z_M = (-0.3, 0.1), 0.2, 0.4, 0.6


def _box_render(z, tilt, ss=6):
    """Cb-like plane of a box seen from a camera 0.6 m up, pitched down by tilt: front face at depth
    z (m) spanning BOX_X (m, right positive) from the floor to 0.2 m, top face from z to z + 0.4 m
    (3 levels brighter, as under the study's diffuse light), on a flat 128 background; each pixel
    the mean of ss x ss ray casts (an anti-aliased render, closed form, independent of the plugin).
    The camera lies between the box's side planes, so no side face is seen."""
    k = 1.0 / F
    off = (np.arange(ss) + 0.5) / ss - 0.5
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float64)
    uu = (uu[..., None, None] + off[None, None, None, :]).reshape(H, W, -1)
    vv = (vv[..., None, None] + off[None, None, :, None]).reshape(H, W, -1)
    xn, yn = k * (uu - (W - 1) / 2), k * (vv - (H - 1) / 2)
    den = math.cos(tilt) - yn * math.sin(tilt)
    a, b = xn / den, (yn * math.cos(tilt) + math.sin(tilt)) / den  # levelled ray: right, down per forward
    top_down = CAM_Z_M - BOX_HEIGHT_M
    front = (a * z >= BOX_X[0]) & (a * z <= BOX_X[1]) & (b * z >= top_down) & (b * z <= CAM_Z_M)
    with np.errstate(divide="ignore"):
        t = np.where(b > 0, top_down / b, np.inf)  # depth where the ray meets the top face's plane
    top = ~front & (t >= z) & (t <= z + BOX_LENGTH_M) & (a * t >= BOX_X[0]) & (a * t <= BOX_X[1])
    return np.where(front, 100.0, np.where(top, 103.0, 128.0)).mean(axis=-1)


def _box_left_corners(z, tilt):
    """Pixels (u, v) nearest the front face's top-left and bottom-left corners at depth z."""
    out = []
    for down in (CAM_Z_M - BOX_HEIGHT_M, CAM_Z_M):
        zc = z * math.cos(tilt) + down * math.sin(tilt)  # levelled (right, down, forward) -> pitched camera
        yc = -z * math.sin(tilt) + down * math.cos(tilt)
        out.append((round((W - 1) / 2 + F * BOX_X[0] / zc), round((H - 1) / 2 + F * yc / zc)))
    return np.array(out, float)


@pytest.mark.parametrize("z2", [3.0, 4.0, 5.0, 6.0])
def test_radial_match_top_corner_measures_the_face_not_the_top_faces_far_edge(z2):
    """Seen from above, a box's top corner holds the top face's far edge (0.4 m behind the face,
    1-3 rows above it at 3-6 m) and the face's vertical edge: matched on the plane, the scale comes
    out near the far edge's (Z too large, the study's +1.7 % mean bias); on the horizontal gradient
    (vertical=True) only the vertical edge sets it. The bottom corner (one depth) is right either way."""
    from plugins.stereo.monocular import radial_match
    tilt, b = math.radians(10), z2 / 2  # the study's B = d / 2
    p1, p2 = _box_render(z2 + b, tilt), _box_render(z2, tilt)
    pts = _box_left_corners(z2, tilt)
    err = {}
    for vertical in (False, True):
        s, _ = radial_match(p1, p2, pts, HFOV, tilt, 9, 0.2, subpixel=True, vertical=np.array([vertical, False]))
        z = b * s / (1 - s)
        err[vertical] = (z - z2) / z2
        assert abs(err[vertical][1]) < 0.02  # bottom corner
    assert err[False][0] > 0.02  # toward the far edge, z2 + 0.4 m
    assert abs(err[True][0]) < 0.6 * err[False][0]


def test_plugin_radial_top_edges():
    """The stage matches a point whose window holds the object's top edge (the top corner) on the
    vertical edges (top_edges: vertical, the default; 7 columns); top_edges: all restores the plane,
    whose top-corner depth is near the far edge. The bottom corner is matched on the plane either way."""
    from schemas.messages import Image
    tilt, z2, b = math.radians(10), 5.0, 2.5
    ctx = Context(robot={"camera": {"hfov_rad": HFOV, "x_m": 0.0, "tilt_rad": tilt}})

    def capture(z):
        p = _box_render(z, tilt)
        bgr = np.full((H, W, 3), 128, np.uint8)
        bgr[..., 0] = np.clip(np.round(2 * p - 128), 0, 255).astype(np.uint8)  # Cb = 64 + B / 2 = p
        mask = np.where(p < 127.0, 100, 0).astype(np.uint8)
        pts = _box_left_corners(z, tilt).astype(np.float32)
        return Mask(data=mask), InterestPoints(points=pts, scores=np.ones(2, np.float32),
                                               region=np.array([0, 2], np.int32)), Image(data=bgr)

    depths = {}
    for top_edges in ("vertical", "all"):
        node = Monocular({"refine": "radial", "subpixel": True, "top_edges": top_edges, "min_shift_px": 2.0}, ctx)
        node.setup()
        m, ip, img = capture(z2 + b)
        node.process(mask=m, points=ip, odom=Odometry(x=0.0), image=img)
        m, ip, img = capture(z2)
        est = node.process(mask=m, points=ip, odom=Odometry(x=b), image=img)["range"]
        assert est.valid, est.reason
        depths[top_edges] = np.asarray(est.depths)
    assert depths["all"][1] == pytest.approx(depths["vertical"][1])  # the bottom corner: unchanged
    assert abs(depths["vertical"][1] - z2) < 0.02 * z2
    assert depths["all"][0] > 1.02 * z2
    assert abs(depths["vertical"][0] - z2) < 0.6 * (depths["all"][0] - z2)


def test_cb_plane_is_opencv_ycrcb():
    import cv2
    from plugins.stereo.monocular import cb_plane
    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    np.testing.assert_allclose(cb_plane(bgr), cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb)[..., 2], atol=1.0)  # OpenCV rounds to uint8


def test_dead_reckon_closed_form():
    from plugins.stereo.monocular import dead_reckon

    # a point 2 m ahead, 0.5 m left of a robot at (1, 1, 90 deg) is at world (0.5, 3)
    x, y = dead_reckon(np.array([2.0]), np.array([0.5]), (1.0, 1.0, math.pi / 2), (0.5, 3.0 - 1.0, math.pi / 2))
    np.testing.assert_allclose([x[0], y[0]], [1.0, 0.0], atol=1e-12)
    # turning in place by +30 deg moves a point straight ahead to the right (y < 0)
    x, y = dead_reckon(np.array([2.0]), np.array([0.0]), (0, 0, 0), (0, 0, math.radians(30)))
    np.testing.assert_allclose([x[0], y[0]], [2 * math.cos(math.radians(30)), -2 * math.sin(math.radians(30))])


def test_tracking_between_measurements():
    """After a measurement the stage keeps reporting the obstacle dead-reckoned by the odometry
    (+tracked) while it is in the mask and the travel is short; never with tracking off."""
    node = Monocular({"hfov_rad": HFOV, "track_max_travel_m": 1.0, "min_baseline_m": 0.4})
    node.setup()
    est = _run(node, 2.5, 0.5)
    assert est.valid and est.method == "monocular:interest_points" and est.ranges[0] == pytest.approx(2.0, rel=1e-4)
    assert est.free_left_m > 0 and est.free_right_m > 0  # Eq. 15-17 from the mask
    m, _, _ = _box_mask(1.8)
    t = node.process(mask=Mask(data=m), odom=Odometry(x=0.7))["range"]  # 0.2 m on: baseline too short
    assert t.valid and t.method.endswith("+tracked") and "baseline" in t.reason
    assert t.ranges[0] == pytest.approx(1.8, rel=1e-4)
    k = 2 / W * math.tan(HFOV / 2)
    u0 = int(np.flatnonzero(m.any(axis=0))[0])
    assert t.free_left_m == pytest.approx(k * u0 * t.ranges.min())
    t = node.process(mask=Mask(data=m), odom=Odometry(x=0.7, theta=0.4))["range"]  # a turn restarts, still tracked
    assert t.valid and "turned" in t.reason and t.lateral[0] < est.lateral[0]  # turned left: the point moves right
    gone = node.process(mask=Mask(data=np.zeros_like(m)), odom=Odometry(x=0.75, theta=0.4))["range"]
    assert not gone.valid  # out of view: nothing to track
    far = node.process(mask=Mask(data=m), odom=Odometry(x=2.0, theta=0.4))["range"]
    assert not far.valid  # 1.5 m since the measurement
    off = Monocular({"hfov_rad": HFOV, "track_max_travel_m": 0})
    off.setup()
    _run(off, 2.5, 0.5)
    assert not off.process(mask=Mask(data=m), odom=Odometry(x=0.7))["range"].valid


def test_tracking_ends_after_the_path_length_or_a_quarter_turn():
    """Back and forth within 0.3 m of the measurement, or turning in place, ends the track once the
    path length passes track_max_travel_m or the turn passes 90 deg."""
    node = Monocular({"hfov_rad": HFOV, "track_max_travel_m": 1.0, "min_baseline_m": 5.0})
    node.setup()
    m1, _, _ = _box_mask(2.5)
    m2, _, _ = _box_mask(2.0)
    node.process(mask=Mask(data=m1), points=_points(2.5), odom=Odometry(x=0.0))
    node.params = node.params.model_copy(update={"min_baseline_m": 0.4})
    assert node.process(mask=Mask(data=m2), points=_points(2.0), odom=Odometry(x=0.5))["range"].valid
    node.params = node.params.model_copy(update={"min_baseline_m": 5.0})
    states = []
    for x in (0.8, 0.5, 0.8, 0.5):  # 0.3 m each way: path 0.3, 0.6, 0.9, 1.2 m; never > 0.3 m away
        states.append(node.process(mask=Mask(data=m2), odom=Odometry(x=x))["range"].valid)
    assert states == [True, True, True, False]
    node2 = Monocular({"hfov_rad": HFOV, "track_max_travel_m": 1.0, "min_baseline_m": 0.4, "max_derotate_rad": 10.0})
    node2.setup()
    _run(node2, 2.5, 0.5)
    turns = [node2.process(mask=Mask(data=m2), odom=Odometry(x=0.5, theta=t))["range"] for t in (0.5, 1.0, 1.4, 1.7)]
    assert [t.valid for t in turns] == [True, True, True, False]


def _pitched_box_mask(z, tilt, x0=-0.3, x1=0.25, cam_h=0.6, top=0.2, length=0.4):
    """Mask of a box (front face at depth z, top face back to z + length) seen by a camera cam_h
    above the floor pitched down by tilt: both faces projected exactly, filled with sub-pixel
    vertices (cv2.fillPoly, shift=8)."""
    import cv2

    def px(x, y_down, zz):
        zc = zz * math.cos(tilt) + y_down * math.sin(tilt)
        yc = y_down * math.cos(tilt) - zz * math.sin(tilt)
        return ((W - 1) / 2 + F * x / zc, (H - 1) / 2 + F * yc / zc)

    yt, yb = cam_h - top, cam_h
    front = [px(x0, yt, z), px(x1, yt, z), px(x1, yb, z), px(x0, yb, z)]
    roof = [px(x0, yt, z), px(x1, yt, z), px(x1, yt, z + length), px(x0, yt, z + length)]
    m = np.zeros((H, W), np.uint8)
    for quad in (front, roof):
        cv2.fillPoly(m, [np.round(np.array(quad) * 256).astype(np.int32)], 100, lineType=cv2.LINE_8, shift=8)
    return m


def test_vertical_edges_find_the_front_face_edges_not_the_top_faces():
    tilt, z = math.radians(10), 2.5
    m = _pitched_box_mask(z, tilt)
    k = 1.0 / F
    e = vertical_edges(m, 0, W, H, k, tilt)
    # the levelled abscissa of a vertical edge is the level camera's (W-1)/2 + F X / Z, a pixel boundary
    assert e[0, 0] == pytest.approx(_u(-0.3, z), abs=0.75)
    assert e[1, 0] == pytest.approx(_u(0.25, z), abs=0.75)
    assert np.all(np.isnan(vertical_edges(np.zeros((H, W), np.uint8), 0, W, H, k, tilt)))


def test_subtraction_with_vertical_edges_on_a_pitched_camera():
    """Capture 1 at 3 m, capture 2 at 2 m: the front face's rows of the two captures do not overlap
    (it spans F 0.4 / Z .. F 0.6 / Z below the horizon), so only each capture's own vertical edges
    correspond; Eq. 8 on them gives the depth of the second capture."""
    tilt = math.radians(10)
    node = Monocular({"hfov_rad": HFOV, "method": "subtraction", "pairing": "vertical_edges", "tilt_rad": tilt})
    node.setup()
    assert not node.process(mask=Mask(data=_pitched_box_mask(3.0, tilt)), odom=Odometry(x=0.0))["range"].valid
    est = node.process(mask=Mask(data=_pitched_box_mask(2.0, tilt)), odom=Odometry(x=1.0))["range"]
    assert est.valid and est.ranges[0] == pytest.approx(2.0, rel=0.04), est.reason


@pytest.mark.parametrize("pipeline, item", [("atrv_monocular", "mono.params.top_width=6"),
                                            ("atrv_monocular", "mono.params.window=8"),
                                            ("atrv_rotated", "correspond.params.window=4")])
def test_an_even_window_is_refused_by_check(pipeline, item):
    """An even window side was taken as the next odd one without a word (correspond's failed inside
    its kernel at the first frame): refused where it is set."""
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", f"pipelines/{pipeline}.yaml", "--set", item],
                       cwd=REPO, capture_output=True, text=True)
    key, value = item.split("=")
    node, _, field = key.split(".")
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [f"--set:1:{len(key) + 2}: node '{node}' params.{field}: must be odd: a window is "
                                     f"centred on its pixel (got {value})"], r.stderr
