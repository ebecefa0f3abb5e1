"""features.moravec against a direct numpy transcription of Eq. 4-5 (Tsalatsanis 2007)."""

import numpy as np
import pytest

from plugins.features.moravec import (
    Moravec,
    MoravecStereo,
    grey_masked,
    interest_points,
    moravec,
    warmup,
)
from schemas.messages import Image, Mask, StereoMasks, StereoPair


def moravec_ref(f):
    """Eq. 4-5 literally: x = column, y = row; 0 where the window + shift leaves the image."""
    f = f.astype(np.int64)
    h, w = f.shape
    out = np.zeros((h, w), np.int64)
    shifts = [(1, 0), (0, 1), (1, 1), (-1, 1)]  # (dy, dx) of I1 .. I4
    for y in range(3, h - 3):
        for x in range(3, w - 3):
            win = f[y - 2:y + 3, x - 2:x + 3]
            out[y, x] = min(
                int(((win - f[y - 2 + dy:y + 3 + dy, x - 2 + dx:x + 3 + dx]) ** 2).sum()) for dy, dx in shifts
            )
    return out


@pytest.mark.parametrize("shape", [(40, 50), (7, 7), (8, 13), (6, 20), (3, 3)])
def test_matches_transcription_random(shape):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    f = rng.integers(0, 256, shape, dtype=np.uint8)
    np.testing.assert_array_equal(moravec(f), moravec_ref(f))


def test_matches_transcription_mask():
    rng = np.random.default_rng(5)
    m = np.zeros((60, 70), np.uint8)
    m[10:40, 15:50] = 255
    m[rng.random(m.shape) < 0.02] = 100
    np.testing.assert_array_equal(moravec(m), moravec_ref(m))


def test_straight_edges_score_zero_corners_positive():
    m = np.zeros((30, 30), np.uint8)
    m[:, 15:] = 255  # vertical straight edge
    assert not moravec(m).any()
    assert not moravec(m.T.copy()).any()  # horizontal edge
    sq = np.zeros((30, 30), np.uint8)
    sq[10:20, 10:20] = 255
    assert moravec(sq)[10, 10] > 0
    assert moravec(np.full((20, 20), 77, np.uint8)).max() == 0


def test_region_points_quadrants_of_rectangle():
    m = np.zeros((60, 80), np.uint8)
    m[15:45, 20:60] = 255
    pts, scores, region = interest_points(m)
    assert region.tolist() == [0, 1, 2, 3]
    corners = np.array([[20, 15], [59, 15], [20, 44], [59, 44]])
    assert np.all(np.abs(pts - corners).max(axis=1) <= 2)
    ref = moravec_ref(m)
    for (u, v), s in zip(pts.astype(int), scores):
        assert s == ref[v, u]
    # each point is its quadrant's maximum (bbox u 20..59, v 15..44, margin 2, split at 39 / 29)
    quads = [(slice(13, 30), slice(18, 40)), (slice(13, 30), slice(40, 62)),
             (slice(30, 47), slice(18, 40)), (slice(30, 47), slice(40, 62))]
    for s, (rv, ru) in zip(scores, quads):
        assert s == ref[rv, ru].max()


def test_region_index_per_label_and_declared_labels():
    m = np.zeros((60, 100), np.uint8)
    m[10:30, 10:30] = 100
    m[10:40, 55:90] = 255
    _, _, region = interest_points(m)
    assert region.tolist() == [0, 1, 2, 3, 4, 5, 6, 7]  # 255 -> rank 0, 100 -> rank 1
    _, _, region = interest_points(m, label_values=[255, 200, 150, 100])
    assert region.tolist() == [0, 1, 2, 3, 12, 13, 14, 15]
    _, _, region = interest_points(m, per_label=False)
    assert region.tolist() == [0, 1, 2, 3]


def test_empty_and_one_pixel_masks():
    pts, scores, region = interest_points(np.zeros((20, 20), np.uint8))
    assert pts.shape == (0, 2) and scores.shape == (0,) and region.shape == (0,)
    m = np.zeros((20, 20), np.uint8)
    m[10, 10] = 255
    pts, scores, region = interest_points(m)
    assert len(pts) >= 1 and np.all(scores > 0)


def test_top_k_nms():
    m = np.zeros((80, 80), np.uint8)
    m[10:30, 10:30] = 255
    m[50:70, 45:75] = 255
    pts, scores, region = interest_points(m, mode="top_k", top_k=8, nms_radius=4)
    assert len(pts) == 8 and np.all(region == -1)
    assert np.all(np.diff(scores) <= 0)
    d = np.abs(pts[:, None, :] - pts[None, :, :]).max(axis=2) + np.eye(len(pts)) * 99
    assert d.min() > 4
    assert scores[0] == moravec(m).max()


def test_grey_masked():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    m = np.zeros((30, 40), np.uint8)
    m[5:25, 5:35] = 100
    import cv2

    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    np.testing.assert_array_equal(grey_masked(img, m), np.where(m > 0, grey, 0))
    pts, scores, _ = interest_points(m, image=img)
    ref = moravec_ref(np.where(m > 0, grey, 0))
    for (u, v), s in zip(pts.astype(int), scores):
        assert s == ref[v, u]


def test_plugins():
    warmup()
    m = np.zeros((40, 40), np.uint8)
    m[10:30, 10:30] = 100
    mask = Mask(data=m, labels={255: "red", 100: "yellow"})
    out = Moravec().process(mask=mask)["points"]
    assert out.region.tolist() == [4, 5, 6, 7]
    node = Moravec({"on": "grey"})
    with pytest.raises(ValueError, match="image"):
        node.process(mask=mask)
    img = np.full((40, 40, 3), 90, np.uint8)
    assert len(node.process(mask=mask, image=Image(data=img))["points"].points) == 4
    sm = StereoMasks(left=mask, right=mask)
    res = MoravecStereo({"mode": "top_k", "top_k": 3}).process(masks=sm)["points"]
    assert len(res.left.points) == 3
    res = MoravecStereo({"on": "grey"}).process(
        masks=sm, stereo=StereoPair(left=Image(data=img), right=Image(data=img)))["points"]
    np.testing.assert_array_equal(res.left.points, res.right.points)


def test_split_gives_each_side_its_own_quadrants():
    """``split_u``: each object side by side gets the 2x2 quadrant maxima of its own box, exactly
    the points it gives alone in the mask; regions ``4 * (2 * rank + side) + quadrant``."""
    m = np.zeros((60, 120), np.uint8)
    m[10:30, 10:40] = 100  # a low box on the left ...
    m[25:55, 60:110] = 100  # ... a taller one on the right, its top below the left one's middle
    alone = []
    for cols in (slice(0, 50), slice(50, 120)):
        one = np.zeros_like(m)
        one[:, cols] = m[:, cols]
        alone.append(interest_points(one, label_values=[255, 100]))
    pts, scores, region = interest_points(m, label_values=[255, 100], split_u=49.5)
    assert region.tolist() == [8, 9, 10, 11, 12, 13, 14, 15]  # rank 1 (100): objects 2 (left), 3 (right)
    np.testing.assert_array_equal(pts, np.concatenate([alone[0][0], alone[1][0]]))
    np.testing.assert_array_equal(scores, np.concatenate([alone[0][1], alone[1][1]]))
    # one box around both (columns 10-109, rows 10-54) puts all four corners of the left box in its
    # top-left quadrant, and its bottom-left point is the right box's corner: the "left edge" pair
    # (quadrants 0 and 2) then spans both objects
    pts, _, whole = interest_points(m, label_values=[255, 100])
    assert whole.tolist() == [4, 5, 6, 7]
    assert pts[0, 0] < 40 and pts[2, 0] >= 57  # quadrant 0 on the left box, 2 beside the right one


def test_stereo_splits_only_when_both_masks_hold_two_objects():
    from plugins.stereo.geometry import gap_column

    two = np.zeros((60, 120), np.uint8)
    two[10:30, 10:40] = 100
    two[25:55, 60:110] = 100
    one = np.zeros_like(two)
    one[10:55, 10:110] = 100
    labels = {100: "yellow"}

    def regions(left, right, **params):
        sm = StereoMasks(left=Mask(data=left, labels=labels), right=Mask(data=right, labels=labels))
        out = MoravecStereo(params).process(masks=sm)["points"]
        return out.left.region.tolist(), out.right.region.tolist()

    assert gap_column(two) is not None and gap_column(one) is None
    assert regions(two, two) == ([0, 1, 2, 3, 4, 5, 6, 7],) * 2
    assert regions(two, one) == ([0, 1, 2, 3],) * 2 == regions(one, two)  # numbered alike or not at all
    assert regions(two, two, split_objects=False) == ([0, 1, 2, 3],) * 2
    assert regions(two, two, split_gap_px=25) == ([0, 1, 2, 3],) * 2  # the gap is 20 columns
    # three objects keep one box: the images' widest gaps can lie between different objects (the
    # left image split A | B C, the right A B | C), and pairing regions by index would mix them
    three = two.copy()
    three[20:40, 113:118] = 100
    assert gap_column(three) is not None
    assert regions(three, three) == ([0, 1, 2, 3],) * 2 == regions(three, two)


def test_split_u_must_be_a_column_inside_the_image():
    m = np.zeros((20, 60), np.uint8)
    m[5:15, 44:57] = 100
    for bad in (-5.0, -1.0, 59.0, 80.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="split_u must be a column inside the image"):
            interest_points(m, split_u=bad)
    assert interest_points(m, split_u=0.0)[2].tolist() == [4, 5, 6, 7]  # all on the right side


def region_points_ref(mask, image=None, per_label=True, label_values=None, bbox_margin=2, min_score=0):
    """The regions mode transcribed with numpy: each label's bbox from ``np.nonzero``, 2x2 quadrants
    split at ``(u0 + u1) // 2`` and ``(v0 + v1) // 2`` (the middle row and column in the top and
    left quadrants), the box grown by ``bbox_margin`` (clipped to the image), each quadrant's point the
    first row-major pixel of its Eq. 4-5 maximum (``np.argmax``), ``region = 4 * rank + q`` with
    ``rank`` the label's index among the declared and present labels sorted high to low."""
    f = mask if image is None else grey_masked(image, mask)
    interest = moravec_ref(f)
    h, w = mask.shape
    present = sorted({int(x) for x in np.unique(mask) if x})
    if per_label:
        objects = [(lab, mask == lab) for lab in sorted(present, reverse=True)]
        order = sorted(set(present) | set(label_values or ()), reverse=True)
    else:
        objects, order = ([(1, mask > 0)] if present else []), [1]
    pts, scores, region = [], [], []
    for lab, obj in objects:
        vs, us = np.nonzero(obj)
        u0, u1, v0, v1 = us.min(), us.max(), vs.min(), vs.max()
        um, vm = (u0 + u1) // 2, (v0 + v1) // 2
        ra, rb = max(v0 - bbox_margin, 0), min(v1 + bbox_margin, h - 1)
        ca, cb = max(u0 - bbox_margin, 0), min(u1 + bbox_margin, w - 1)
        rows = [(ra, vm), (ra, vm), (vm + 1, rb), (vm + 1, rb)]
        cols = [(ca, um), (um + 1, cb), (ca, um), (um + 1, cb)]
        for q, ((qa, qb), (pa, pb)) in enumerate(zip(rows, cols)):
            sub = interest[qa:qb + 1, pa:pb + 1]
            if sub.size == 0 or sub.max() <= min_score:
                continue
            dv, du = np.unravel_index(np.argmax(sub), sub.shape)
            pts.append((pa + du, qa + dv))
            scores.append(sub.max())
            region.append(4 * order.index(lab) + q)
    return (np.array(pts, np.float32).reshape(-1, 2), np.array(scores, np.float32),
            np.array(region, np.int32))


def _assert_regions_equal_ref(m, **kw):
    pts, scores, region = interest_points(m, **kw)
    rp, rs, rr = region_points_ref(m, **kw)
    np.testing.assert_array_equal(region, rr)
    np.testing.assert_array_equal(pts, rp)  # exact pixel, not within +-2 px
    np.testing.assert_array_equal(scores, rs)


def test_region_points_of_touching_labels_equal_the_nonzero_reference():
    """Two labels meeting on a row (a red face's run followed directly by a yellow one): each
    label's bbox ends at its own last column, so both objects' quadrant points are those of the
    ``np.nonzero`` boxes exactly."""
    m = np.zeros((40, 40), np.uint8)
    m[8:26, 10:16] = 255  # red, columns 10..15: split column (10 + 15) // 2 = 12
    m[8:26, 16:21] = 100  # yellow right next to it on every row, columns 16..20
    pts, scores, region = interest_points(m)
    assert region.tolist() == [0, 1, 2, 3, 4, 5, 6, 7]
    # red's right quadrants start at column 13, where the first of its two equal maxima lies
    ref = moravec_ref(m)
    assert pts[1].tolist() == [13, 9] and ref[9, 13] == ref[9, 14] == scores[1]
    _assert_regions_equal_ref(m)
    wide = np.zeros((40, 60), np.uint8)
    wide[8:30, 10:25] = 255  # red, columns 10..24
    wide[12:34, 25:47] = 100  # yellow right next to it, columns 25..46
    wide[14:18, 47:50] = 255  # a red tab beyond the yellow face: the red box spans 10..49
    wide[20:23, 5:9] = 100  # a second yellow run left of the red face, ended by background
    for kw in ({}, {"label_values": [255, 200, 150, 100]}, {"per_label": False}, {"bbox_margin": 0}):
        _assert_regions_equal_ref(m, **kw)
        _assert_regions_equal_ref(wide, **kw)


@pytest.mark.parametrize("height", [4, 5])
@pytest.mark.parametrize("width", [4, 5, 9])
def test_region_points_of_short_objects_equal_the_reference(height, width):
    """Objects 4 and 5 rows tall: the split row ``(v0 + v1) // 2`` belongs to the top quadrants,
    so every point and score equals the reference exactly."""
    m = np.zeros((20, 24), np.uint8)
    m[7:7 + height, 8:8 + width] = 255
    _assert_regions_equal_ref(m)
    two = m.copy()
    two[4:4 + height, 15:15 + width] = 100
    _assert_regions_equal_ref(two)
    _assert_regions_equal_ref(two, per_label=False)


@pytest.mark.parametrize("seed", range(6))
def test_region_points_of_random_small_masks_equal_the_reference(seed):
    """Random blobs of up to three labels (touching, overlapping boxes, near the border), on the
    mask and on a grey image: the points, scores and regions of the reference, exactly."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(12, 30, 2)
    m = np.zeros((h, w), np.uint8)
    for lab in rng.choice([255, 200, 150, 100], size=3, replace=False):
        v0, u0 = rng.integers(0, h - 3), rng.integers(0, w - 3)
        dv, du = rng.integers(2, 9, 2)
        m[v0:v0 + dv, u0:u0 + du] = lab
    m[rng.random((h, w)) < 0.05] = 0  # holes: runs of one label broken on a row
    _assert_regions_equal_ref(m)
    _assert_regions_equal_ref(m, per_label=False)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    _assert_regions_equal_ref(m, image=img)
    _assert_regions_equal_ref(m, image=img, label_values=[255, 200, 150, 100], min_score=5000)


def test_region_point_ties_give_the_first_row_major_pixel():
    """A quadrant whose maximum is reached by several pixels of one row gets the first of them,
    as ``np.argmax`` over the quadrant does (here the top-right quadrant of a rectangle, whose
    maximum row holds two equal values; then a grey image of constant rows, full of ties)."""
    m = np.zeros((30, 30), np.uint8)
    m[10:20, 8:22] = 255
    interest = moravec_ref(m)
    pts, scores, _ = interest_points(m)
    quads = [(slice(8, 15), slice(6, 15)), (slice(8, 15), slice(15, 24)),  # bbox u 8..21, v 10..19, split 14 / 14
             (slice(15, 22), slice(6, 15)), (slice(15, 22), slice(15, 24))]
    for (u, v), s, (rv, ru) in zip(pts.astype(int), scores, quads):
        sub = interest[rv, ru]
        dv, du = np.unravel_index(np.argmax(sub), sub.shape)
        assert (u, v) == (ru.start + du, rv.start + dv) and s == sub.max()
    rng = np.random.default_rng(11)
    img = np.repeat(rng.integers(0, 4, (30, 1, 1), dtype=np.uint8) * 60, 30, axis=1).repeat(3, axis=2)
    img[:, 14:] = img[:, :16]  # rows of equal runs: many ties within a row
    _assert_regions_equal_ref(m, image=img)
