"""features.gauss: bit-exact with cv2.GaussianBlur(5x5, sigma 0, REFLECT_101) before re-binarisation."""

import cv2
import numpy as np
import pytest

from plugins.features.gauss import Gauss, GaussStereo, gauss5, gauss_filter_mask, reflect101_index, warmup
from schemas.messages import Mask, StereoMasks


def blur_ref(img):
    return cv2.GaussianBlur(img, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101)


SHAPES = [(240, 320), (1, 1), (1, 7), (2, 3), (3, 3), (4, 9), (5, 5), (17, 4), (31, 2)]


@pytest.mark.parametrize("shape", SHAPES)
def test_blur_bit_exact_random(shape):
    rng = np.random.default_rng(sum(shape))
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    np.testing.assert_array_equal(gauss5(img), blur_ref(img))


@pytest.mark.parametrize("value", [0, 1, 100, 255])
def test_blur_constant(value):
    img = np.full((12, 13), value, np.uint8)
    np.testing.assert_array_equal(gauss5(img), blur_ref(img))


def test_reflect101_matches_opencv():
    for n in (1, 2, 3, 5, 8):
        ref = [cv2.borderInterpolate(p, n, cv2.BORDER_REFLECT_101) for p in range(-2, n + 2)]
        assert reflect101_index(n, 2).tolist() == ref


@pytest.mark.parametrize("thr", [1, 64, 128, 200, 255])
def test_binary_mask_rebinarised(thr):
    rng = np.random.default_rng(thr)
    m = (rng.random((60, 80)) < 0.4).astype(np.uint8) * 255
    ref = np.where(blur_ref(m) >= thr, 255, 0).astype(np.uint8)
    np.testing.assert_array_equal(gauss_filter_mask(m, thr), ref)


def test_multi_label_each_label_filtered_on_its_own():
    rng = np.random.default_rng(7)
    m = rng.choice(np.array([0, 100, 150, 200, 255], np.uint8), size=(50, 70), p=[0.4, 0.15, 0.15, 0.15, 0.15])
    out = gauss_filter_mask(m, 90)
    ref = np.zeros_like(m)
    for lab in (255, 200, 150, 100):  # higher label wins where two survive
        keep = (blur_ref(np.where(m == lab, 255, 0).astype(np.uint8)) >= 90) & (ref == 0)
        ref[keep] = lab
    np.testing.assert_array_equal(out, ref)


def test_removes_isolated_pixels_keeps_object():
    m = np.zeros((40, 40), np.uint8)
    m[10:30, 10:30] = 100
    m[3, 35] = 100
    m[36, 4] = 100
    out = gauss_filter_mask(m)
    assert out[3, 35] == 0 and out[36, 4] == 0
    assert np.all(out[12:28, 12:28] == 100)
    assert set(np.unique(out)) == {0, 100}


def test_empty_mask_and_label_subset():
    m = np.zeros((10, 10), np.uint8)
    assert not gauss_filter_mask(m).any()
    m[2:8, 2:8] = 200
    assert not gauss_filter_mask(m, labels=[100]).any()
    with pytest.raises(ValueError):
        gauss_filter_mask(np.zeros((3, 3, 3), np.uint8))


def test_plugins():
    warmup()
    m = np.zeros((30, 30), np.uint8)
    m[5:25, 5:25] = 100
    m[1, 1] = 100
    out = Gauss().process(mask=Mask(data=m, labels={100: "yellow"}))["filtered"]
    assert out.labels == {100: "yellow"} and out.data[1, 1] == 0 and out.data[15, 15] == 100
    sm = StereoMasks(left=Mask(data=m), right=Mask(data=m[::-1].copy()))
    res = GaussStereo({"threshold": 200}).process(masks=sm)["filtered"]
    np.testing.assert_array_equal(res.right.data, res.left.data[::-1])
