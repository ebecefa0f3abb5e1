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
