"""stereo.range against the ray intersection (re-derived here) and ideal pinhole projections."""

import math

import numpy as np
import pytest

from nav_core.plugin import Context, check_plugin_class
from plugins.stereo.range_uncalibrated import (
    Range, combine, depth_parallel, depth_toed_in, estimate_range, free_space, pixel_scale, triangulate,
)
from schemas.messages import Correspondences, Mask, StereoMasks

B, HFOV, W = 0.45, math.radians(48.8), 320
ALPHA = math.radians(12)


def _ray_intersection_z(c, d, alpha, b):
    """Solve X - Z tan(atan C + a) = 0 and X - Z tan(atan D - a) = B for (X, Z)."""
    out = []
    for ci, di in zip(c, d):
        a = np.array([[1.0, -math.tan(math.atan(ci) + alpha)], [1.0, -math.tan(math.atan(di) - alpha)]])
        x, z = np.linalg.solve(a, [0.0, b])
        out.append(z)
    return np.array(out)


def test_eq10_matches_ray_intersection():
    rng = np.random.default_rng(0)
    k = pixel_scale(HFOV, W)
    xp1, xp2 = rng.uniform(-160, 160, 200), rng.uniform(-160, 160, 200)
    for alpha in (0.0, ALPHA, math.radians(25)):
        z = depth_toed_in(xp1, xp2, B, k, alpha)
        ref = _ray_intersection_z(k * xp1, k * xp2, alpha, B)
        ok = np.isfinite(z)
        assert ok.sum() > 50
        np.testing.assert_allclose(z[ok], ref[ok], rtol=1e-9)


def test_eq10_reduces_to_eq9():
    k = pixel_scale(HFOV, W)
    xp1 = np.array([10.0, 50.0, -3.0, 0.0])
    xp2 = np.array([0.0, 20.0, -30.0, 0.0])
    z9 = depth_parallel(xp1, xp2, B, k)
    np.testing.assert_allclose(depth_toed_in(xp1, xp2, B, k, 0.0)[:3], z9[:3], rtol=1e-12)
    assert np.isnan(z9[3])  # zero disparity
    np.testing.assert_allclose(z9[0], 320 * B / (2 * 10 * math.tan(math.radians(24.4))))  # Eq. 9 verbatim


def _project(points, rig, alpha=0.0):
    """Ideal pinhole projection of (X right, Z forward) points, left camera at X=0, right at X=B."""
    f = (W / 2) / math.tan(HFOV / 2)
    x, z = points[:, 0], points[:, 1]
    xl, zl = x * math.cos(alpha) - z * math.sin(alpha), x * math.sin(alpha) + z * math.cos(alpha)
    xr = (x - B) * math.cos(alpha) + z * math.sin(alpha)
    zr = -(x - B) * math.sin(alpha) + z * math.cos(alpha)
    ul, ur = (W - 1) / 2 + f * xl / zl, (W - 1) / 2 + f * xr / zr
    v = np.full_like(ul, 120.0)
    return np.stack([ul, v], 1), np.stack([ur, v], 1)


@pytest.mark.parametrize("rig,alpha", [("parallel", 0.0), ("toed_in", ALPHA)])
def test_pinhole_projection_gives_exact_range(rig, alpha):
    rng = np.random.default_rng(1)
    z_true = rng.uniform(0.3, 8.0, 100)
    x_true = B / 2 + rng.uniform(-0.3, 0.3, 100) * z_true
    lp, rp = _project(np.stack([x_true, z_true], 1), rig, alpha)
    z, y = triangulate(lp, rp, rig=rig, baseline_m=B, hfov_rad=HFOV, width=W, toe_in_rad=alpha)
    np.testing.assert_allclose(z, z_true, rtol=1e-9)
    np.testing.assert_allclose(y, B / 2 - x_true, atol=1e-9)


def test_combining_rule():
    z = np.array([2.0, 1.0, 9.0, 2.4])
    r, y = combine(z, np.array([0.0, 1.0, 2.0, 3.0]), np.array([10.0, 50.0, 10.0, 50.0]))
    assert r.tolist() == [pytest.approx(2.2)] and y.tolist() == [pytest.approx(1.5)]
    r, y = combine(z, np.zeros(4), np.array([10.0, 50.0, 10.0, 50.0]), "edges")
    np.testing.assert_allclose(r, [5.5, 1.7])
    assert combine(np.array([3.0]), np.zeros(1), np.zeros(1))[0].tolist() == [3.0]
    assert combine(np.zeros(0), np.zeros(0), np.zeros(0))[0].size == 0


def test_invalid_inputs_never_raise():
    kw = dict(rig="parallel", baseline_m=B, hfov_rad=HFOV, width=W)
    assert estimate_range(np.zeros((0, 2)), np.zeros((0, 2)), **kw)["valid"] is False
    out = estimate_range(np.array([[100.0, 5], [np.nan, 5]]), np.array([[120.0, 5], [3.0, 5]]), **kw)
    assert out["valid"] is False and "non-positive" in out["reason"]
    node = Range({"rig": "toed_in", "baseline_m": B, "toe_in_rad": ALPHA, "hfov_rad": HFOV})
    node.setup()
    msg = Correspondences(left=np.zeros((0, 2), np.float32), right=np.zeros((0, 2), np.float32),
                          score=np.zeros(0, np.float32), image_width=W)
    est = node.process(correspondences=msg)["range"]
    assert not est.valid and est.reason


def _mask(u0, u1):
    m = np.zeros((240, W), np.uint8)
    m[100:140, u0 : u1 + 1] = 100
    return m


def test_free_space_eq16_17_and_rotated_rule():
    k = pixel_scale(HFOV, W)
    lm, rm = _mask(40, 200), _mask(90, 250)
    fl, fr = free_space(lm, rm, 2.0, 3.0, rig="parallel", hfov_rad=HFOV)
    assert fl == pytest.approx(k * 40 * 2.0) and fr == pytest.approx(k * (W - 1 - 250) * 3.0)
    fl, fr = free_space(lm, rm, 2.0, 3.0, rig="toed_in", hfov_rad=HFOV)
    assert fl == pytest.approx(k * 90 * 2.0) and fr == pytest.approx(k * (W - 1 - 200) * 3.0)
    fl, fr = free_space(np.zeros_like(lm), rm, 2.0, 2.0, rig="toed_in", hfov_rad=HFOV)
    assert math.isnan(fr) and fl == pytest.approx(k * 90 * 2.0)


def test_plugin_from_profile_end_to_end():
    assert check_plugin_class(Range) == []
    robot = {"camera": {"rig": "toed_in", "baseline_m": B, "toe_in_rad": ALPHA, "hfov_rad": HFOV, "width": W}}
    node = Range({"combine": "single"}, Context(robot=robot))
    node.setup()
    # the four corners of an obstacle face 1.5 m ahead, 0.4 m wide, centred on the rig
    x = np.array([B / 2 - 0.2, B / 2 + 0.2, B / 2 - 0.2, B / 2 + 0.2])
    lp, rp = _project(np.stack([x, np.full(4, 1.5)], 1), "toed_in", ALPHA)
    msg = Correspondences(left=lp.astype(np.float32), right=rp.astype(np.float32), score=np.ones(4, np.float32),
                          image_width=W, method="regions")
    masks = StereoMasks(left=Mask(data=_mask(int(lp[0, 0]), int(lp[1, 0]))),
                        right=Mask(data=_mask(int(rp[0, 0]), int(rp[1, 0]))))
    est = node.process(correspondences=msg, masks=masks)["range"]
    assert est.valid and est.ranges[0] == pytest.approx(1.5, rel=1e-4)
    assert est.lateral[0] == pytest.approx(0.0, abs=1e-4) and est.bearings[0] == pytest.approx(0.0, abs=1e-4)
    assert est.free_left_m > 0 and est.free_right_m > 0
    edges_node = Range({"combine": "edges"}, Context(robot=robot))
    edges_node.setup()
    edges = edges_node.process(correspondences=msg)["range"]
    np.testing.assert_allclose(edges.lateral, [0.2, -0.2], atol=1e-4)
    with pytest.raises(ValueError, match="baseline_m"):
        Range({}, Context(robot={"camera": {"rig": "parallel"}})).setup()


def _project_tilted(p, cam_y, yaw, tilt, k, w, h):
    """Pixel (u, v) of world point p (x fwd, y left, z up) in a camera at (0, cam_y, 0) turned by yaw
    about the vertical, then pitched down by tilt (the simulator's convention)."""
    fwd = np.array([np.cos(tilt) * np.cos(yaw), np.cos(tilt) * np.sin(yaw), -np.sin(tilt)])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    up = np.cross(right, fwd)
    d = np.asarray(p, float) - np.array([0.0, cam_y, 0.0])
    zc, xc, yc = d @ fwd, d @ right, -(d @ up)
    return (w - 1) / 2 + xc / (k * zc), (h - 1) / 2 + yc / (k * zc)


@pytest.mark.parametrize("rig,alpha", [("parallel", 0.0), ("toed_in", np.deg2rad(12))])
def test_tilted_cameras_give_exact_depth_along_x(rig, alpha):
    """Cameras pitched 10 deg down: the horizontal-bearing correction makes Eq. 9-12 exact again."""
    from plugins.stereo.range_uncalibrated import pixel_scale, triangulate

    w, h, b, hfov, tilt = 320, 240, 0.45, np.deg2rad(48.8), np.deg2rad(10)
    k = pixel_scale(hfov, w)
    pts = np.array([[2.0, 0.1, -0.4], [3.5, -0.3, -0.5], [6.0, 0.5, -0.55], [1.2, 0.0, -0.3]])
    lp = np.array([_project_tilted(p, b / 2, -alpha, tilt, k, w, h) for p in pts])
    rp = np.array([_project_tilted(p, -b / 2, alpha, tilt, k, w, h) for p in pts])
    z, y = triangulate(lp, rp, rig=rig, baseline_m=b, hfov_rad=hfov, width=w, toe_in_rad=alpha, tilt_rad=tilt, height=h)
    np.testing.assert_allclose(z, pts[:, 0], rtol=1e-9)
    np.testing.assert_allclose(y, pts[:, 1], atol=1e-9)
    z0, _ = triangulate(lp, rp, rig=rig, baseline_m=b, hfov_rad=hfov, width=w, toe_in_rad=alpha)
    assert np.max(np.abs(z0 / pts[:, 0] - 1)) > 0.005  # ignoring the tilt is measurably wrong


def test_estimate_reports_the_per_pair_depths_it_combined():
    """``depths`` are the pairs' exact pinhole depths (NaN where a pair is invalid), in input order,
    and the reported range is the paper's rule applied to them (drop the min and the max)."""
    z_true = np.array([3.0, 2.5, 4.0, 2.8, 3.3])
    lp, rp = _project(np.stack([B / 2 + 0.1 * z_true, z_true], 1), "parallel", 0.0)
    rp[2, 0] = lp[2, 0] + 5.0  # negative disparity: invalid
    out = estimate_range(lp, rp, rig="parallel", baseline_m=B, hfov_rad=HFOV, width=W)
    assert out["valid"] and out["depths"].shape == (5,) and math.isnan(out["depths"][2])
    np.testing.assert_allclose(out["depths"][[0, 1, 3, 4]], z_true[[0, 1, 3, 4]], rtol=1e-9)
    assert out["ranges"][0] == pytest.approx(np.mean([2.8, 3.0]))  # 2.5 and 3.3 dropped


def _box_masks(boxes, alpha=ALPHA, w=W, h=240):
    """Label masks of the toed-in pair for boxes ``(Z, y_right, y_left, half_height)`` (robot frame:
    x forward, y left, z up; cameras at y = +-B/2 at the boxes' mid height, each turned in by alpha),
    drawn from the ideal pinhole projection of each box's front face."""
    f = (w / 2) / math.tan(HFOV / 2)

    def project(p, cam_y, yaw):
        d = np.asarray(p, float) - np.array([0.0, cam_y, 0.0])
        c, s = math.cos(yaw), math.sin(yaw)
        xf, yl = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        return (w - 1) / 2 - f * yl / xf, (h - 1) / 2 - f * d[2] / xf

    masks = []
    for cam_y, yaw in ((B / 2, -alpha), (-B / 2, alpha)):
        m = np.zeros((h, w), np.uint8)
        for z, y_right, y_left, hh in boxes:
            (u0, v0), (u1, v1) = project((z, y_left, hh), cam_y, yaw), project((z, y_right, -hh), cam_y, yaw)
            assert 0 <= u0 <= u1 < w and 0 <= v0 <= v1 < h, "box outside the camera's view"  # a slice would wrap
            m[int(round(v0)):int(round(v1)) + 1, int(round(u0)):int(round(u1)) + 1] = 100
        masks.append(m)
    return masks


def _chain_range(masks, mode, split_objects=False, split_gap_px=3, range_gap_px=3, trace=None):
    """features.moravec_stereo -> stereo.correspond (regions) -> stereo.range (toed-in), the
    pipeline's three plugins on the masks (``split_objects``: the Moravec stage's split of two
    objects side by side, ``split_gap_px`` its gap; ``range_gap_px`` the range stage's own). The
    range's fields as a dict; ``trace`` (a dict) receives the messages between the stages."""
    from plugins.features.moravec import MoravecStereo
    from plugins.stereo.correspond import Correspond

    sm = StereoMasks(left=Mask(data=masks[0], labels={100: "yellow"}), right=Mask(data=masks[1], labels={100: "yellow"}))
    pts = MoravecStereo({"split_objects": split_objects, "split_gap_px": split_gap_px}).process(masks=sm)["points"]
    corr = Correspond({"method": "regions"}).process(points=pts, masks=sm)["correspondences"]
    robot = {"camera": {"rig": "toed_in", "baseline_m": B, "toe_in_rad": ALPHA, "hfov_rad": HFOV, "width": W}}
    node = Range({"combine": mode, "split_gap_px": range_gap_px}, Context(robot=robot))
    node.setup()
    est = node.process(correspondences=corr, masks=sm)["range"]
    if trace is not None:
        trace.update(points=pts, correspondences=corr, range=est)
    return {"valid": est.valid, "ranges": est.ranges, "lateral": est.lateral, "bearings": est.bearings,
            "reason": est.reason}


def test_two_obstacles_give_one_range_each_under_auto():
    """§3.8: two obstacles -> two values, one per vertical edge. A box at 1.5 m on the left and one at
    2.5 m on the right: ``single`` averages across them (a range that belongs to neither), ``auto``
    reports each (the nearer is what the motion algorithm reacts to)."""
    masks = _box_masks([(1.5, 0.1, 0.4, 0.1), (2.5, -0.6, -0.2, 0.2)])
    single = _chain_range(masks, "single")
    assert single["valid"] and single["ranges"].size == 1 and 1.8 < single["ranges"][0] < 2.2
    auto = _chain_range(masks, "auto")
    assert auto["valid"]
    np.testing.assert_allclose(auto["ranges"], [1.5, 2.5], rtol=0.05)
    assert auto["lateral"][0] > auto["lateral"][1]  # the left edge's obstacle first (y left, REP-103)
    np.testing.assert_allclose(auto["bearings"], np.arctan2(auto["lateral"], auto["ranges"]))


def test_auto_splits_two_obstacles_at_the_gap_between_them():
    """Two boxes of different widths through the chain (the split itself, at the gap rather than at
    the middle of the points' span, is checked in test_objects_apart_and_auto_rule)."""
    from plugins.stereo.geometry import gap_column

    masks = _box_masks([(2.0, 0.4, 0.6, 0.1), (4.0, -1.0, 0.0, 0.2)])  # narrow near box left, wide far one right
    assert gap_column(masks[0], 100) is not None and gap_column(masks[1], 100) is not None
    np.testing.assert_allclose(_chain_range(masks, "auto")["ranges"], [2.0, 4.0], rtol=0.03)


def _two_box_layouts(n, seed):
    """``n`` random layouts of two boxes side by side, both wholly in both cameras' view."""
    rng = np.random.default_rng(seed)
    f = (W / 2) / math.tan(HFOV / 2)
    out = []
    while len(out) < n:
        (z1, z2), (w1, w2), (h1, h2) = rng.uniform(1.0, 4.0, 2), rng.uniform(0.2, 0.6, 2), rng.uniform(0.05, 0.3, 2)
        c1, c2 = rng.uniform(0.1, 0.8), -rng.uniform(0.1, 0.8)
        boxes = [(z1, c1 - w1 / 2, c1 + w1 / 2, h1), (z2, c2 - w2 / 2, c2 + w2 / 2, h2)]
        if boxes[0][1] < boxes[1][2] + 0.05:
            continue
        u = [(W - 1) / 2 - f * (-math.sin(yaw) * z + math.cos(yaw) * (y - cam_y)) / (math.cos(yaw) * z + math.sin(yaw) * (y - cam_y))
             for cam_y, yaw in ((B / 2, -ALPHA), (-B / 2, ALPHA)) for z, y0, y1, _ in boxes for y in (y0, y1)]
        if min(u) > 3 and max(u) < W - 4:
            out.append(boxes)
    return out


def test_split_objects_ranges_each_of_two_obstacles_in_any_layout():
    """Two boxes of random depths, widths and heights side by side: with features.moravec_stereo's
    ``split_objects`` (each object's own quadrants) ``auto`` gives both ranges within 5 % in every
    layout; with the paper's one box around both, the quadrants of one object take the other's
    corners in some layouts and a value belongs to neither."""
    from plugins.stereo.geometry import gap_column

    def right(out, boxes):
        r = np.asarray(out["ranges"])
        return out["valid"] and r.size == 2 and np.allclose(r, [boxes[0][0], boxes[1][0]], rtol=0.05)

    layouts = [b for b in _two_box_layouts(60, seed=3)
               if None not in [gap_column(m) for m in _box_masks(b)]]
    assert len(layouts) >= 50
    split = [right(_chain_range(_box_masks(b), "auto", split_objects=True), b) for b in layouts]
    whole = [right(_chain_range(_box_masks(b), "auto"), b) for b in layouts]
    assert all(split), [layouts[i] for i, ok in enumerate(split) if not ok]
    assert sum(whole) < len(layouts) - 3


def test_range_splits_where_the_interest_points_were_split():
    """The two-object split is decided once, by features.moravec_stereo, and travels with the data
    (InterestPoints.split_u -> Correspondences.split_u): stereo.range gives one value per object at
    that column whatever its own split_gap_px, which applies only when the pairs carry no split."""
    boxes = [(1.5, 0.1, 0.4, 0.1), (2.5, -0.6, -0.2, 0.2)]
    masks = _box_masks(boxes)
    trace: dict = {}
    same = _chain_range(masks, "auto", split_objects=True, trace=trace)
    pts, corr = trace["points"], trace["correspondences"]
    assert pts.left.split_u is not None and pts.right.split_u is not None
    assert corr.split_u == pts.right.split_u
    assert pts.right.points[:, 0].min() < corr.split_u < pts.right.points[:, 0].max()
    np.testing.assert_allclose(same["ranges"], [1.5, 2.5], rtol=0.05)
    # the range stage's own gap would not see two objects (200 px): the carried split still decides
    apart = _chain_range(masks, "auto", split_objects=True, range_gap_px=200)
    np.testing.assert_array_equal(apart["ranges"], same["ranges"])
    np.testing.assert_array_equal(apart["lateral"], same["lateral"])
    # no split upstream: the range stage decides alone, with its own gap
    whole = _chain_range(masks, "auto", split_objects=False, range_gap_px=200, trace=trace)
    assert trace["points"].right.split_u is None and trace["correspondences"].split_u is None
    assert whole["valid"] and whole["ranges"].size == 1
    assert _chain_range(masks, "auto", split_objects=False)["ranges"].size == 2
    # the split column is not the range's to re-decide: a wide moravec gap that finds no split leaves
    # the range's own (3 px) decision, as before
    wide = _chain_range(masks, "auto", split_objects=True, split_gap_px=200, trace=trace)
    assert trace["points"].right.split_u is None
    assert wide["ranges"].size == 2


def test_range_single_ignores_a_carried_split():
    """``combine: single`` is the one-obstacle rule whatever the pairs carry; a non-finite split is
    no split."""
    z = np.array([2.0, 2.1, 2.2, 2.3])
    f = (W / 2) / math.tan(HFOV / 2)
    x = np.array([-0.1, 0.1, -0.1, 0.1])
    lp = np.stack([(W - 1) / 2 - f * (x - B / 2) / z, np.full(4, 120.0)], 1)
    rp = np.stack([(W - 1) / 2 - f * (x + B / 2) / z, np.full(4, 120.0)], 1)
    kw = dict(rig="parallel", baseline_m=B, hfov_rad=HFOV, width=W)
    one = estimate_range(lp, rp, mode="single", split_u=float(rp[:, 0].mean()), **kw)
    assert one["ranges"].size == 1 and one["ranges"][0] == pytest.approx(2.15)
    assert estimate_range(lp, rp, mode="auto", split_u=float("nan"), **kw)["ranges"].size == 1
    assert estimate_range(lp, rp, mode="auto", split_u=float(rp[:, 0].mean()), **kw)["ranges"].size == 2


def test_three_obstacles_keep_the_papers_one_box():
    """Three boxes: the left image's widest gap can lie between other boxes than the right one's
    (the boxes' disparities differ, so their gaps shift differently), and splitting each image at
    its own gap paired corners of different boxes (13.9 m for boxes at 4.6-7.9 m; a phantom at
    3.3 m in the review's case). features.moravec_stereo keeps one box for three objects, so
    split_objects changes nothing there."""
    from plugins.stereo.geometry import gap_column

    from plugins.features.moravec import interest_points
    from plugins.stereo.correspond import correspond_regions
    from plugins.stereo.geometry import _column_gap

    for boxes in ([(6.54, 0.48, 0.74, 0.1), (4.61, -0.23, -0.02, 0.28), (7.9, -0.99, -0.76, 0.1)],
                  [(5.6, 0.59, 0.82, 0.16), (7.91, 0.07, 0.29, 0.21), (6.24, -0.67, -0.41, 0.05)]):
        masks = _box_masks(boxes)
        assert all(_column_gap(m, 0, 3)[2] == 2 for m in masks)  # three blobs in both images
        split, whole = _chain_range(masks, "auto", split_objects=True), _chain_range(masks, "auto")
        np.testing.assert_array_equal(split["ranges"], whole["ranges"])
        # each image split at its own widest gap (what the stage did before it counted the gaps)
        g = [gap_column(m) for m in masks]
        pl, sl, rl = interest_points(masks[0], label_values=[100], split_u=g[0])
        pr, sr, rr = interest_points(masks[1], label_values=[100], split_u=g[1])
        lp, rp, _, _ = correspond_regions(pl, sl, pr, sr, masks[0], masks[1], left_region=rl, right_region=rr)
        mixed = estimate_range(lp, rp, rig="toed_in", baseline_m=B, hfov_rad=HFOV, width=W, toe_in_rad=ALPHA,
                               mode="auto", left_mask=masks[0], right_mask=masks[1])
        assert not np.allclose(mixed["ranges"], whole["ranges"], rtol=0.1)


def test_auto_keeps_one_value_for_one_obstacle_square_on_or_at_an_angle():
    """One box: ``auto`` is ``single``, also when its edges differ in depth (seen at an angle), where
    the two edges' values are one obstacle's near and far end, not two obstacles."""
    for boxes in ([(2.0, -0.2, 0.2, 0.1)], [(1.6, -0.2, 0.0, 0.1), (2.2, 0.0, 0.2, 0.1)]):
        masks = _box_masks(boxes)  # the second: two faces that touch, the right one 0.6 m nearer
        auto, single = _chain_range(masks, "auto"), _chain_range(masks, "single")
        assert auto["ranges"].size == 1 and auto["ranges"][0] == single["ranges"][0]
    assert _chain_range(_box_masks([(2.0, -0.2, 0.2, 0.1)]), "auto")["ranges"][0] == pytest.approx(2.0, rel=0.03)


def test_objects_apart_and_auto_rule():
    from plugins.stereo.geometry import gap_column, objects_apart

    m = np.zeros((20, 60), np.uint8)
    assert not objects_apart(m)
    m[5:9, 10:20] = 100
    assert not objects_apart(m)
    m[3:12, 22:30] = 100  # 2 free columns (20, 21) between: below the default 3
    assert not objects_apart(m) and objects_apart(m, min_gap_px=2)
    m[3:12, 22] = 0  # now 3
    assert objects_apart(m) and not objects_apart(m, label=200) and objects_apart(m, label=100)
    assert gap_column(m) == 21.0  # columns 20-22
    m[15, 20:23] = 50  # another label bridging the gap counts for label 0 (any object) only
    assert not objects_apart(m) and objects_apart(m, label=100)
    u = np.array([10.0, 50.0, 10.0, 50.0])
    z = np.array([1.0, 2.0, 1.0, 2.0])
    assert combine(z, np.zeros(4), u, "auto")[0].tolist() == [1.5]
    np.testing.assert_allclose(combine(z, np.zeros(4), u, "auto", split_u=30.0)[0], [1.0, 2.0])
    # split at the gap, not at the middle of the points' span: a wide near box's points stay together
    u = np.array([10.0, 100.0, 10.0, 100.0, 120.0, 125.0])
    z = np.array([1.0, 1.0, 1.0, 1.0, 3.0, 3.0])
    np.testing.assert_allclose(combine(z, np.zeros(6), u, "auto", split_u=110.0)[0], [1.0, 3.0])
    # four measurements on a side (split_objects: an obstacle's own four corners): the one-obstacle
    # rule on each side, its min and max dropped
    u8 = np.array([10.0, 20.0, 10.0, 20.0, 80.0, 90.0, 80.0, 90.0])
    z8 = np.array([1.0, 1.2, 1.4, 9.0, 2.0, 2.2, 0.1, 2.4])
    ranges, lateral = combine(z8, np.arange(8.0), u8, "auto", split_u=50.0)
    np.testing.assert_allclose(ranges, [1.3, 2.1])
    np.testing.assert_allclose(lateral, [1.5, 4.5])
    # three on a side (one pair of an obstacle's four dropped, or three quadrants of one box around
    # both): their median; two: their mean (the paper's pair per edge)
    ranges, _ = combine(z8[:6], np.zeros(6), np.array([10.0, 20.0, 10.0, 80.0, 90.0, 80.0]), "auto", split_u=50.0)
    np.testing.assert_allclose(ranges, [1.2, 2.2])
    ranges, _ = combine(z8[:4], np.zeros(4), np.array([10.0, 20.0, 80.0, 90.0]), "auto", split_u=50.0)
    np.testing.assert_allclose(ranges, [1.1, 5.2])
    assert combine(z, np.zeros(6), u, "edges")[0].tolist() == [1.0, 2.0]  # the middle (67.5) mixes them
    with pytest.raises(ValueError, match="'auto'"):
        combine(z, np.zeros(4), u, "nearest")
