"""stereo.correspond against OpenCV matchTemplate (Eq. 6 == TM_CCORR_NORMED) and closed-form masks."""

import cv2
import numpy as np
import pytest

from nav_core.plugin import check_plugin_class
from plugins.stereo.correspond import Correspond, correlation_map, correspond_regions, match_points
from plugins.stereo.geometry import mask_bbox, region_maxima
from schemas.messages import InterestPoints, Mask, StereoInterestPoints, StereoMasks


def _rect(h, w, u0, v0, u1, v1, value=255):
    m = np.zeros((h, w), np.uint8)
    m[v0 : v1 + 1, u0 : u1 + 1] = value
    return m


@pytest.mark.parametrize("shape,t", [((240, 320), 9), ((37, 51), 9), ((30, 40), 5), ((25, 25), 3)])
def test_correlation_map_equals_opencv(shape, t):
    rng = np.random.default_rng(shape[0] + t)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    templ = img[7 : 7 + t, 9 : 9 + t].copy()
    ref = cv2.matchTemplate(img, templ, cv2.TM_CCORR_NORMED)
    np.testing.assert_allclose(correlation_map(img, templ), ref, atol=2e-6)


def test_correlation_map_on_masks_and_degenerate():
    m = _rect(60, 80, 20, 15, 50, 40)
    templ = m[11:20, 16:25].copy()  # the object's top-left corner
    ref = cv2.matchTemplate(m, templ, cv2.TM_CCORR_NORMED)
    np.testing.assert_allclose(correlation_map(m, templ), ref, atol=2e-6)
    zero = np.zeros((20, 20), np.uint8)
    assert np.all(correlation_map(zero, templ) == 0)  # zero norm -> 0, as OpenCV
    np.testing.assert_allclose(cv2.matchTemplate(zero, templ, cv2.TM_CCORR_NORMED), 0)


def _reference_match(left, right, pts, dmin, dmax, dyr, half=4):
    out = []
    h, w = left.shape
    for u, v in np.rint(pts).astype(int):
        dlo, dhi = max(dmin, half - u), min(dmax, w - 1 - half - u)
        ylo, yhi = max(-dyr, half - v), min(dyr, h - 1 - half - v)
        win = left[v + ylo - half : v + yhi + half + 1, u + dlo - half : u + dhi + half + 1]
        res = cv2.matchTemplate(win, right[v - half : v + half + 1, u - half : u + half + 1], cv2.TM_CCORR_NORMED)
        _, best, _, (bx, by) = cv2.minMaxLoc(res)
        out.append((u + dlo + bx, v + ylo + by, best))
    return np.array(out)


@pytest.mark.parametrize("dyr", [0, 2])
def test_match_points_equals_one_matchtemplate_per_point(dyr):
    rng = np.random.default_rng(3)
    left = cv2.GaussianBlur(rng.integers(0, 256, (120, 160), dtype=np.uint8), (3, 3), 0)
    right = np.roll(np.roll(left, -6, axis=1), 1, axis=0)  # u_left = u_right + 6, v_left = v_right - 1
    pts = np.stack([rng.uniform(10, 150, 25), rng.uniform(10, 110, 25)], 1)
    uv, score = match_points(left, right, pts, min_disparity=-20, max_disparity=20, dy_range=dyr)
    ref = _reference_match(left, right, pts, -20, 20, dyr)
    np.testing.assert_array_equal(uv, ref[:, :2])
    np.testing.assert_allclose(score, ref[:, 2], atol=2e-6)
    if dyr:
        ipts = np.rint(pts)
        np.testing.assert_array_equal(uv, ipts + [6, -1])


def test_match_points_subpixel_improves_fractional_shift():
    h, w, shift = 60, 200, 4.3
    u = np.arange(w, dtype=np.float64)
    v = np.arange(h, dtype=np.float64)[:, None]

    def scene(x):
        return (120 + 60 * np.sin(x / 5.0) + 40 * np.cos(x / 3.1 + v / 7.0)).clip(0, 255).astype(np.uint8)

    left, right = scene(u - shift), scene(u)  # a feature at u in right is at u + shift in left
    pts = np.array([[60.0, 30.0], [100.0, 20.0], [140.0, 40.0]])
    uv0, _ = match_points(left, right, pts, min_disparity=0, max_disparity=10, dy_range=0)
    uv1, _ = match_points(left, right, pts, min_disparity=0, max_disparity=10, dy_range=0, subpixel=True)
    err0 = np.abs(uv0[:, 0] - pts[:, 0] - shift)
    err1 = np.abs(uv1[:, 0] - pts[:, 0] - shift)
    assert np.all(err1 < err0) and np.all(err1 < 0.2)


def test_match_points_border_nan_and_empty():
    img = np.full((30, 30), 100, np.uint8)
    uv, s = match_points(img, img, np.array([[2.0, 15.0], [15.0, 15.0], [np.nan, 3.0]]))
    assert np.isnan(s[0]) and np.isnan(s[2]) and s[1] == pytest.approx(1.0)
    uv, s = match_points(img, np.zeros_like(img), np.array([[15.0, 15.0]]))  # all-zero template
    assert np.isnan(s[0])
    uv, s = match_points(img, img, np.zeros((0, 2)))
    assert uv.shape == (0, 2) and s.shape == (0,)


def test_bbox_and_quadrant_maxima():
    m = _rect(40, 60, 10, 5, 29, 24, 100)
    assert mask_bbox(m) == (10, 5, 29, 24) and mask_bbox(m, 100) == (10, 5, 29, 24)
    assert mask_bbox(m, 200) is None and mask_bbox(np.zeros((4, 4), np.uint8)) is None
    one = np.zeros((5, 5), np.uint8)
    one[2, 3] = 1
    assert mask_bbox(one) == (3, 2, 3, 2)
    corners = np.array([[10, 5], [29, 5], [10, 24], [29, 24]], np.float32)
    extra = np.array([[12, 7], [27, 22], [50, 30]], np.float32)  # weaker points and one outside the bbox
    pts = np.vstack([extra, corners])
    scores = np.array([1, 1, 99, 10, 11, 12, 13], np.float32)
    best = region_maxima(pts, scores, m)
    np.testing.assert_array_equal(best, [3, 4, 5, 6])
    best = region_maxima(pts, scores, m, region=np.array([0, 3, -1, 1, 1, 2, 2], np.int32))
    np.testing.assert_array_equal(best, [0, 4, 6, 1])


def region_maxima_ref(points, scores, bbox):
    """``region_maxima`` without region indices, transcribed: a point's quadrant is that of
    ``features.moravec`` (column ``(u0 + u1) // 2`` and row ``(v0 + v1) // 2`` in the left and top
    quadrants), points outside the bbox are ignored, each quadrant keeps its first maximum (np.argmax)."""
    u0, v0, u1, v1 = bbox
    um, vm = (u0 + u1) // 2, (v0 + v1) // 2
    best = np.full(4, -1, np.int64)
    for q in range(4):
        idx = [i for i, (u, v) in enumerate(points) if u0 <= u <= u1 and v0 <= v <= v1
               and 2 * (v > vm) + (u > um) == q]
        if idx:
            best[q] = idx[int(np.argmax(np.asarray(scores)[idx]))]
    return best


def test_region_maxima_quadrants_are_moravecs_on_an_odd_width_bbox():
    """Points without region indices (Moravec's top_k mode) get the quadrants Moravec's regions mode
    numbers: on the bbox u 10..30, v 5..25 column 20 and row 15 belong to the left and top ones."""
    from plugins.features.moravec import interest_points

    m = _rect(40, 44, 10, 5, 30, 25)
    pts = np.array([[20, 15], [21, 15], [20, 16], [21, 16]], np.float32)
    np.testing.assert_array_equal(region_maxima(pts, np.ones(4, np.float32), m), [0, 1, 2, 3])
    # a grey dot beside the split: Moravec's quadrant-0 point lies on column 20, its quadrant-1 point
    # on column 21 with the same score; region_maxima must not move the first into quadrant 1
    img = np.full((40, 44), 90, np.uint8)
    img[9, 22] = 250
    mp, ms, mr = interest_points(m, image=img)
    assert mr.tolist() == [0, 1, 2, 3] and mp[0].tolist() == [20, 7] and mp[1].tolist() == [21, 7]
    np.testing.assert_array_equal(region_maxima(mp, ms, m), [0, 1, 2, 3])
    tp, ts, tr = interest_points(m, image=img, mode="top_k", top_k=40, nms_radius=0)
    assert np.all(tr == -1)
    np.testing.assert_array_equal(region_maxima(tp, ts, m, region=tr), region_maxima_ref(tp, ts, (10, 5, 30, 25)))


@pytest.mark.parametrize("bbox", [(10, 5, 30, 25), (10, 5, 29, 24), (3, 4, 3, 9), (7, 2, 8, 3)])
def test_region_maxima_equals_the_reference_with_ties(bbox):
    """Random integer points in and around the bbox with scores from a few values (many ties):
    each quadrant's first maximum, as np.argmax; with region indices given, the same per index."""
    rng = np.random.default_rng(sum(bbox))
    u0, v0, u1, v1 = bbox
    m = _rect(40, 44, *bbox)
    pts = np.stack([rng.integers(u0 - 2, u1 + 3, 60), rng.integers(v0 - 2, v1 + 3, 60)], 1).astype(np.float32)
    scores = rng.integers(0, 4, 60).astype(np.float32)
    np.testing.assert_array_equal(region_maxima(pts, scores, m), region_maxima_ref(pts, scores, bbox))
    region = rng.integers(-1, 6, 60).astype(np.int32)
    want = [int(np.flatnonzero(region == r)[np.argmax(scores[region == r])]) if (region == r).any() else -1
            for r in range(6)]
    np.testing.assert_array_equal(region_maxima(pts, scores, m, region=region), want)
    tie = np.array([[u0, v0], [u0, v0], [u1, v1], [u1, v1]], np.float32)
    best = region_maxima(tie, np.full(4, 7, np.float32), m)
    assert best[0] == 0 and 2 in best and 1 not in best and 3 not in best  # equal scores: the first point


def _stereo_messages(shift=12):
    lm = _rect(60, 100, 30 + shift, 10, 60 + shift, 40)
    rm = _rect(60, 100, 30, 10, 60, 40)

    def corners(u0, u1):
        return np.array([[u0, 10], [u1, 10], [u0, 40], [u1, 40]], np.float32)

    lp = InterestPoints(points=corners(30 + shift, 60 + shift), scores=np.full(4, 5, np.float32),
                        region=np.arange(4, dtype=np.int32))
    rp = InterestPoints(points=corners(30, 60), scores=np.full(4, 5, np.float32), region=np.arange(4, dtype=np.int32))
    return StereoInterestPoints(left=lp, right=rp), StereoMasks(left=Mask(data=lm), right=Mask(data=rm))


def test_regions_pairing():
    pts, masks = _stereo_messages()
    lp, rp, score, region = correspond_regions(
        pts.left.points, pts.left.scores, pts.right.points, pts.right.scores, masks.left.data, masks.right.data)
    np.testing.assert_array_equal(lp - rp, np.tile([12, 0], (4, 1)))
    np.testing.assert_array_equal(region, [0, 1, 2, 3])
    empty = correspond_regions(pts.left.points, pts.left.scores, np.zeros((0, 2)), np.zeros(0),
                               masks.left.data, np.zeros_like(masks.right.data))
    assert empty[0].shape == (0, 2)


@pytest.mark.parametrize("method", ["regions", "correlation"])
def test_plugin(method):
    assert check_plugin_class(Correspond) == []
    pts, masks = _stereo_messages()
    node = Correspond({"method": method, "min_disparity": 0, "max_disparity": 30})
    c = node.process(points=pts, masks=masks)["correspondences"]
    assert c.image_width == 100 and c.image_height == 60 and len(c.left) == 4
    np.testing.assert_allclose(c.left - c.right, np.tile([12, 0], (4, 1)))
    assert np.all(c.score > 0)


# --- refine: epipolar -------------------------------------------------------------------------------
def _cam_axes(yaw, tilt):
    """Camera axes in the robot frame from elementary rotations (yaw about z, then pitch down)."""
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    Ry = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    R = Rz @ Ry
    return R @ [1, 0, 0], R @ [0, -1, 0], R @ [0, 0, 1]  # forward, right, up


@pytest.mark.parametrize("rig,alpha,tilt", [("toed_in", np.radians(12), np.radians(10)), ("parallel", 0.0, 0.2),
                                            ("toed_in", 0.3, 0.0)])
def test_epipolar_row_passes_through_the_left_projection(rig, alpha, tilt):
    """Closed form: project random 3-D points with cv2.projectPoints into both cameras; the left
    pixel lies on the epipolar line of the right pixel."""
    from plugins.stereo.correspond import epipolar_geometry, epipolar_row

    W, H, hfov, B = 320, 240, np.radians(48.8), 0.45
    f = W / 2 / np.tan(hfov / 2)
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])
    rng = np.random.default_rng(3)
    P = np.column_stack([rng.uniform(1, 8, 50), rng.uniform(-1, 1, 50), rng.uniform(-0.6, 0.4, 50)])
    uv = {}
    for name, y, yaw in (("left", B / 2, -alpha), ("right", -B / 2, alpha)):
        fwd, right, up = _cam_axes(yaw, tilt)
        R_cw = np.stack([right, -up, fwd])  # rows: OpenCV x right, y down, z forward
        C = np.array([0.0, y, 0.0])
        rvec, _ = cv2.Rodrigues(R_cw)
        uv[name] = cv2.projectPoints(P, rvec, -R_cw @ C, K, None)[0].reshape(-1, 2)
    geo = epipolar_geometry(rig=rig, hfov_rad=hfov, width=W, height=H, toe_in_rad=alpha, tilt_rad=tilt)
    v = epipolar_row(uv["left"][:, 0], uv["right"], geo)
    np.testing.assert_allclose(v, uv["left"][:, 1], atol=1e-6)


def _project_rig(P, alpha, tilt, W=320, H=240, hfov=np.radians(48.8), B=0.45):
    """Pixels of robot-frame points ``P`` (N, 3) in the left and right camera (cv2.projectPoints)."""
    f = W / 2 / np.tan(hfov / 2)
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]])
    uv = {}
    for name, y, yaw in (("left", B / 2, -alpha), ("right", -B / 2, alpha)):
        fwd, right, up = _cam_axes(yaw, tilt)
        R_cw = np.stack([right, -up, fwd])
        rvec, _ = cv2.Rodrigues(R_cw)
        uv[name] = cv2.projectPoints(np.asarray(P, float), rvec, -R_cw @ np.array([0.0, y, 0.0]), K, None)[0].reshape(-1, 2)
    return uv["left"], uv["right"]


@pytest.mark.parametrize("rig,alpha", [("toed_in", np.radians(12)), ("parallel", 0.0)])
def test_check_epipolar_drops_a_pair_of_two_different_corners(rig, alpha):
    """Four corners of a box's front face on the ground and at 0.2 m, seen by both cameras of a rig
    pitched down 10 deg; in the right image the bottom-right corner is replaced by the side face's
    far corner (0.3 m deeper, as when only that camera sees the side face): that pair is dropped."""
    from plugins.stereo.correspond import check_epipolar, epipolar_geometry

    tilt = np.radians(10)
    cam_z = 0.6
    front = np.array([[3.0, 0.2, 0.2], [3.0, -0.2, 0.2], [3.0, 0.2, 0.0], [3.0, -0.2, 0.0]]) - [0, 0, cam_z]
    lp, rp = _project_rig(front, alpha, tilt)
    _, far = _project_rig(np.array([[3.3, -0.2, 0.0 - cam_z]]), alpha, tilt)
    rp_bad = rp.copy()
    rp_bad[3] = far[0]
    geo = epipolar_geometry(rig=rig, hfov_rad=np.radians(48.8), width=320, height=240, toe_in_rad=alpha, tilt_rad=tilt)
    score = np.arange(4, dtype=np.float32)
    kl, kr, ks = check_epipolar(np.round(lp).astype(np.float32), np.round(rp_bad).astype(np.float32), score, geo, 2.0)
    assert ks.tolist() == [0.0, 1.0, 2.0]
    np.testing.assert_array_equal(kr, np.round(rp[:3]).astype(np.float32))
    # the true pairs all pass, even rounded to integer pixels
    assert check_epipolar(np.round(lp), np.round(rp), score, geo, 2.0)[2].tolist() == [0.0, 1.0, 2.0, 3.0]
    # nothing passes: nothing is kept (no range beats a range from mismatched corners)
    kl, kr, ks = check_epipolar(lp, rp + [0, 9.0], score, geo, 2.0)
    assert kl.shape == (0, 2) and kr.shape == (0, 2) and ks.shape == (0,)


def _aa_texture(shift_px, seed=0, w=120, h=60):
    """A smooth random texture and the same shifted right by ``shift_px`` (exact band-limited shift
    by the Fourier shift theorem), both uint8: a sub-pixel disparity with a closed-form answer."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.random((h, w)), (0, 0), 2.0)
    F = np.fft.fft(base, axis=1)
    k = np.fft.fftfreq(w)
    shifted = np.real(np.fft.ifft(F * np.exp(-2j * np.pi * k * shift_px), axis=1))
    lo, hi = base.min(), base.max()
    to8 = lambda a: np.clip(np.rint(255 * (a - lo) / (hi - lo)), 0, 255).astype(np.uint8)  # noqa: E731
    return to8(shifted), to8(base)


@pytest.mark.parametrize("shift", [3.0, 3.25, 3.5, 3.8, -2.3])
@pytest.mark.parametrize("zero_mean", [False, True])
def test_match_epipolar_recovers_subpixel_shift(shift, zero_mean):
    from plugins.stereo.correspond import epipolar_geometry, match_epipolar

    left, right = _aa_texture(shift)  # left = right shifted by +shift: u_left = u_right + shift
    geo = epipolar_geometry(rig="parallel", hfov_rad=1.0, width=120, height=60)  # rows are epipolar lines
    rp = np.array([[40.0, 30.0], [60.0, 25.0], [70.0, 35.0]])
    uv, score = match_epipolar(left, right, rp + [round(shift), 0], rp, geo, radius=4, zero_mean=zero_mean)
    np.testing.assert_allclose(uv[:, 1], rp[:, 1], atol=1e-9)
    np.testing.assert_allclose(uv[:, 0] - rp[:, 0], shift, atol=0.12)
    uv0, _ = match_epipolar(left, right, rp + [round(shift), 0], rp, geo, radius=4, subpixel=False)
    np.testing.assert_array_equal(uv0[:, 0] - rp[:, 0], np.rint(uv0[:, 0] - rp[:, 0]))


@pytest.mark.parametrize("zero_mean,mode", [(False, cv2.TM_CCORR_NORMED), (True, cv2.TM_CCOEFF_NORMED)])
def test_match_epipolar_scores_equal_opencv_on_rows(zero_mean, mode):
    """Zero tilt and toe-in: the line is the row, windows are integer: argmax and peak of
    cv2.matchTemplate over the searched columns."""
    from plugins.stereo.correspond import epipolar_geometry, match_epipolar

    rng = np.random.default_rng(5)
    left = rng.integers(0, 256, (40, 80), dtype=np.uint8)
    right = np.roll(left, -6, axis=1)
    geo = epipolar_geometry(rig="parallel", hfov_rad=1.0, width=80, height=40)
    rp = np.array([[30.0, 20.0], [41.0, 12.0]])
    uv, score = match_epipolar(left, right, rp + [4, 0], rp, geo, radius=5, subpixel=False, zero_mean=zero_mean)
    for (u, v), (lu, lv), s in zip(rp.astype(int), uv, score):
        strip = left[v - 4: v + 5, u + 4 - 5 - 4: u + 4 + 5 + 5]
        r = cv2.matchTemplate(strip, right[v - 4: v + 5, u - 4: u + 5], mode)[0]
        assert lu == u + 4 - 5 + int(np.argmax(r)) == u + 6 and lv == v
        assert s == pytest.approx(float(r.max()), abs=1e-5)


def test_plugin_regions_refine_epipolar_needs_geometry_and_stereo():
    """``refine: epipolar`` on the grey images (and ``face_edge``, on the colour pair) without the
    ``stereo`` input: no correspondences, and the method says why; on the masks it needs no pair.
    Without a rig param or robot profile the epipolar geometry is missing: an error naming it."""
    from nav_core.plugin import Context

    p = Correspond.Params(refine="epipolar", image="grey", subpixel=True)
    assert p.refine_radius == 8 and not p.zero_mean and p.rig is None
    with pytest.raises(ValueError, match="refine"):
        Correspond.Params(refine="sideways")
    pts, masks = _stereo_messages()
    geo = {"rig": "parallel", "hfov_rad": 1.0, "toe_in_rad": 0.0, "tilt_rad": 0.0}
    for params in ({"refine": "epipolar", "image": "grey"}, {"refine": "face_edge"},
                   {"refine": "face_edge", "image": "grey"}):
        c = Correspond({**params, **geo}).process(points=pts, masks=masks)["correspondences"]
        assert c.method == f"regions+{params['refine']}:no-stereo"
        assert c.left.shape == (0, 2) and c.right.shape == (0, 2) and c.score.shape == (0,)
        assert (c.image_width, c.image_height) == (100, 60)
    c = Correspond({"refine": "epipolar", **geo}).process(points=pts, masks=masks)["correspondences"]
    assert c.method == "regions+epipolar" and len(c.left) == 4
    np.testing.assert_allclose(c.left - c.right, np.tile([12, 0], (4, 1)))
    with pytest.raises(ValueError, match="camera.rig"):
        Correspond({"refine": "epipolar"}).process(points=pts, masks=masks)
    unwired = Context(connected_inputs=frozenset({"points", "masks"}))
    found = Correspond.check_params(Correspond.Params(refine="epipolar", image="grey"), unwired)
    assert [name for name, _ in found] == ["image"] and "stereo" in found[0][1]
    assert Correspond.check_params(Correspond.Params(refine="epipolar"), unwired) == []
    assert Correspond.check_params(Correspond.Params(refine="epipolar", image="grey"),
                                   Context(connected_inputs=frozenset({"points", "masks", "stereo"}))) == []


@pytest.mark.parametrize("bound,expect_u", [(None, 42.0), (1.0, 45.0)])
def test_plugin_refine_max_shift_keeps_the_region_point(bound, expect_u):
    """The left region points sit 3 px inside the true corners: the epipolar refinement (radius 4,
    on the masks) moves them onto the corners (disparity 12), unless the bound keeps them."""
    pts, masks = _stereo_messages()
    moved = pts.left.points + np.array([3, 0], np.float32) * np.array([[1], [-1], [1], [-1]], np.float32)
    pts = StereoInterestPoints(left=InterestPoints(points=moved, scores=pts.left.scores, region=pts.left.region),
                               right=pts.right)
    node = Correspond({"refine": "epipolar", "refine_radius": 4, "refine_max_shift_px": bound, "rig": "parallel",
                       "hfov_rad": 1.0, "toe_in_rad": 0.0, "tilt_rad": 0.0})
    c = node.process(points=pts, masks=masks)["correspondences"]
    assert len(c.left) == 4
    assert c.left[0, 0] == pytest.approx(expect_u)
    if bound is None:
        np.testing.assert_allclose(c.left - c.right, np.tile([12, 0], (4, 1)))


def test_plugin_epipolar_check_rejecting_every_pair_gives_no_range_with_the_reason():
    """Left corners 9 rows below the right ones (parallel rig, rows are epipolar lines): no pair is
    on its epipolar line, so there are no correspondences, and the range stage says why."""
    from plugins.stereo.range_uncalibrated import Range

    pts, masks = _stereo_messages()
    low = StereoInterestPoints(left=InterestPoints(points=pts.left.points + np.float32([0, 9]), scores=pts.left.scores,
                                                   region=pts.left.region), right=pts.right)
    geo = {"rig": "parallel", "hfov_rad": 1.0, "toe_in_rad": 0.0, "tilt_rad": 0.0}
    node = Correspond({"epipolar_check_px": 2.0, **geo})
    ok = node.process(points=pts, masks=masks)["correspondences"]
    assert len(ok.left) == 4 and ok.method == "regions"
    c = node.process(points=low, masks=masks)["correspondences"]
    assert c.left.shape == (0, 2) and c.method == "regions:epipolar-check-rejected-all"
    rng = Range({"rig": "parallel", "baseline_m": 0.45, "hfov_rad": 1.0, "width": 100})
    rng.setup()
    out = rng.process(correspondences=c)["range"]
    assert not out.valid and "epipolar-check-rejected-all" in out.reason and out.ranges.size == 0


# --- refine: face_edge ------------------------------------------------------------------------------
_FACE = np.array([11.0, 184.0, 205.0])  # BGR of a yellow face
_K_SIDE = 0.83                          # a side face of the same material, 0.83 times as bright


def _overlap(u, a, b):
    """Length of [u - 0.5, u + 0.5] inside [a, b] (pixel coverage of an interval)."""
    return np.clip(np.minimum(u + 0.5, b) - np.maximum(u - 0.5, a), 0.0, 1.0)


def _box_image(x0, x1, strip_left=0.0, strip_right=0.0, h=40, w=80, v0=8, v1=31):
    """A face spanning columns [x0, x1] (exact area coverage) on rows v0..v1, a side face of width
    ``strip_*`` beyond either edge, in front of a grey background whose brightness changes by row;
    returns the BGR image and the thresholded mask (the face alone, as Eq. 2's band keeps it)."""
    u = np.arange(w, dtype=np.float64)
    img = np.zeros((h, w, 3))
    mask = np.zeros((h, w), np.uint8)
    for v in range(h):
        bg = (85.0 + 8.0 * np.sin(0.7 * v)) * np.array([0.93, 1.0, 1.0])
        a = _overlap(u, x0, x1) if v0 <= v <= v1 else np.zeros(w)
        b = (_overlap(u, x0 - strip_left, x0) + _overlap(u, x1, x1 + strip_right)) if v0 <= v <= v1 else np.zeros(w)
        img[v] = a[:, None] * _FACE + b[:, None] * _K_SIDE * _FACE + (1 - a - b)[:, None] * bg
        mask[v] = np.where(a >= 0.5, 255, 0)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), mask


def _corners(x0, x1, v0=8, v1=31):
    return np.array([[np.ceil(x0), v0], [np.floor(x1), v0], [np.ceil(x0), v1], [np.floor(x1), v1]], np.float64)


def test_face_edges_finds_the_face_edge_behind_a_side_face_one_camera_sees():
    """Closed form: the right camera sees a 1.3 px strip of the side face beyond the face's right
    edge, the left one does not (an edge between the cameras). The face's edges are found to
    0.08 px in both images (disparity 5.75 px on all four pairs; 8-bit colours), where Eq. 6 on the
    grey pair follows the silhouette and is off by > 0.4 px on the right edge."""
    from plugins.stereo.correspond import epipolar_geometry, face_edges, match_epipolar, to_grey

    xl0, xl1, d = 20.3, 45.6, 5.75
    left, lmask = _box_image(xl0, xl1)
    right, rmask = _box_image(xl0 - d, xl1 - d, strip_right=1.3)
    lp, rp = _corners(xl0, xl1), _corners(xl0 - d, xl1 - d)
    geo = epipolar_geometry(rig="parallel", hfov_rad=1.0, width=80, height=40)  # rows are epipolar lines
    reg = np.arange(4)
    fl, fr = face_edges(left, right, lmask, rmask, lp, rp, reg, rp, geo)
    np.testing.assert_allclose(fl[:, 0] - fr[:, 0], d, atol=0.08)
    # the points: half a pixel inside the face, on the rows measured (upper / lower half of the edge)
    np.testing.assert_allclose(fr[:, 0], [xl0 - d + 0.5, xl1 - d - 0.5] * 2, atol=0.08)
    assert fr[0, 1] < fr[2, 1] and fr[0, 1] == fr[1, 1] and 8 < fr[0, 1] < 31
    np.testing.assert_allclose(fl[:, 1], fr[:, 1])
    uv, _ = match_epipolar(to_grey(left), to_grey(right), lp, rp, geo, radius=2, zero_mean=True)
    assert np.abs(uv[[1, 3], 0] - rp[[1, 3], 0] - d).min() > 0.4
    # no side face in either image: the same disparity
    right2, rmask2 = _box_image(xl0 - d, xl1 - d)
    fl2, fr2 = face_edges(left, right2, lmask, rmask2, lp, rp, reg, rp, geo)
    np.testing.assert_allclose(fl2[:, 0] - fr2[:, 0], d, atol=0.03)


def test_face_edges_without_the_other_corner_or_the_object_measures_nothing():
    from plugins.stereo.correspond import epipolar_geometry, face_edges

    left, lmask = _box_image(20.3, 45.6)
    right, rmask = _box_image(14.55, 39.85)
    lp, rp = _corners(20.3, 45.6), _corners(14.55, 39.85)
    geo = epipolar_geometry(rig="parallel", hfov_rad=1.0, width=80, height=40)
    corners = rp.copy()
    corners[3] = np.nan  # the bottom-right corner cut off: the right edge has no row range
    fl, fr = face_edges(left, right, lmask, rmask, lp, rp, np.arange(4), corners, geo)
    assert np.isfinite(fl[[0, 2]]).all() and np.isnan(fl[[1, 3]]).all() and np.isnan(fr[[1, 3]]).all()
    fl, fr = face_edges(left, right, lmask, np.zeros_like(rmask), lp, rp, np.arange(4), rp, geo)
    assert np.isnan(fl).all() and np.isnan(fr).all()


def test_match_epipolar_rows_below_is_a_short_window():
    """rows_below = 1: the template is rows v-4..v+1, the argmax and peak of cv2.matchTemplate
    over the searched columns with that template (zero tilt and toe-in: the line is the row)."""
    from plugins.stereo.correspond import epipolar_geometry, match_epipolar

    rng = np.random.default_rng(6)
    left = rng.integers(0, 256, (40, 80), dtype=np.uint8)
    right = np.roll(left, -6, axis=1)
    right[21:, :] = rng.integers(0, 256, (19, 80), dtype=np.uint8)  # rows below v+1 differ: a square window is misled
    geo = epipolar_geometry(rig="parallel", hfov_rad=1.0, width=80, height=40)
    rp = np.array([[30.0, 19.0]])
    uv, score = match_epipolar(left, right, rp + [4, 0], rp, geo, radius=5, subpixel=False, zero_mean=True,
                               rows_below=1)
    u, v = 30, 19
    r = cv2.matchTemplate(left[v - 4: v + 2, u + 4 - 5 - 4: u + 4 + 5 + 5], right[v - 4: v + 2, u - 4: u + 5],
                          cv2.TM_CCOEFF_NORMED)[0]
    assert uv[0, 0] == u + 4 - 5 + int(np.argmax(r)) == u + 6 and uv[0, 1] == v
    assert score[0] == pytest.approx(float(r.max()), abs=1e-5)
    with pytest.raises(ValueError):
        match_epipolar(left, right, rp, rp, geo, rows_below=-1)


def test_plugin_face_edge_and_its_epipolar_fallback():
    """The plugin on the closed-form pair: four face-edge pairs at disparity 5.75; with the
    bottom-right region point missing from the right image, the top-right pair has no edge to
    measure and gets the epipolar refinement instead (on the masks here: integer columns); without
    the colour pair there are no correspondences."""
    from schemas.messages import Image, StereoPair

    xl0, xl1, d = 20.3, 45.6, 5.75
    left, lmask = _box_image(xl0, xl1)
    right, rmask = _box_image(xl0 - d, xl1 - d, strip_right=1.3)
    lp, rp = _corners(xl0, xl1).astype(np.float32), _corners(xl0 - d, xl1 - d).astype(np.float32)
    reg = np.arange(4, dtype=np.int32)
    pts = StereoInterestPoints(left=InterestPoints(points=lp, scores=np.full(4, 5, np.float32), region=reg),
                               right=InterestPoints(points=rp, scores=np.full(4, 5, np.float32), region=reg))
    masks = StereoMasks(left=Mask(data=lmask), right=Mask(data=rmask))
    stereo = StereoPair(left=Image(data=left), right=Image(data=right))
    node = Correspond({"refine": "face_edge", "rig": "parallel", "hfov_rad": 1.0, "toe_in_rad": 0.0, "tilt_rad": 0.0,
                       "refine_radius": 3})
    c = node.process(points=pts, masks=masks, stereo=stereo)["correspondences"]
    assert c.method == "regions+face_edge" and len(c.left) == 4
    np.testing.assert_allclose(c.left[:, 0] - c.right[:, 0], d, atol=0.08)
    cut = StereoInterestPoints(left=pts.left, right=InterestPoints(points=rp[:3], scores=np.full(3, 5, np.float32),
                                                                   region=reg[:3]))
    c = node.process(points=cut, masks=masks, stereo=stereo)["correspondences"]
    assert len(c.left) == 3
    np.testing.assert_allclose(c.left[[0, 2], 0] - c.right[[0, 2], 0], d, atol=0.03)
    np.testing.assert_array_equal(c.right[1], rp[1])  # the region point, re-found by Eq. 6
    assert c.left[1, 0] == np.rint(c.left[1, 0])
    none = node.process(points=pts, masks=masks)["correspondences"]
    assert none.left.shape == (0, 2) and none.method == "regions+face_edge:no-stereo"
