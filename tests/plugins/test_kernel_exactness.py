"""Exhaustive exactness of the two ATRV kernels that are tuned for speed, against OpenCV.

The yellow-only YCbCr path computes Cb without storing Y (``_cb_eq1_below``); every one of the
2^24 BGR colours must give ``cv2.cvtColor(..., COLOR_BGR2YCrCb)``'s Cb (14-bit fixed point). The
5x5 Gauss (``gauss5``) must equal ``cv2.GaussianBlur`` (REFLECT_101) on every small shape, where
all of the border cases and the short-row tails of the vectorised loops are exercised.
Under ``NUMBA_DISABLE_JIT=1`` the 2^24-colour check would take minutes as Python: it then uses a
seeded random sample of colours (the kernel body is the same code).
"""

import cv2
import numpy as np
import pytest

from plugins.colour.threshold import _cb_eq1_below, threshold_image
from plugins.features.gauss import gauss5


def _jit_disabled() -> bool:
    import numba

    return bool(numba.config.DISABLE_JIT)


def _colours() -> np.ndarray:
    """(H, W, 3) uint8 BGR image holding every colour once (or a 64x64 random sample without JIT)."""
    if _jit_disabled():
        return np.random.default_rng(7).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    c = np.arange(1 << 24, dtype=np.uint32)
    return np.stack([(c >> 16) & 255, (c >> 8) & 255, c & 255], -1).astype(np.uint8).reshape(4096, 4096, 3)


def test_cb_plane_of_every_colour_bit_exact_with_opencv():
    bgr = _colours()
    h, w = bgr.shape[:2]
    plane = np.empty((h, w), np.uint8)
    rowmin = np.zeros(h, np.uint8)
    t = _cb_eq1_below(bgr, plane, plane.view(np.uint64), 256, 0, rowmin)
    ref = cv2.extractChannel(cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb), 2)
    np.testing.assert_array_equal(plane, ref)
    assert t == int(ref.min())  # Eq. 1 with h = 0: the darkest Cb present


@pytest.mark.parametrize("limit", [118, 128])
def test_cb_plane_and_row_minimum_below_the_neutral_band(limit):
    rng = np.random.default_rng(limit)
    bgr = rng.integers(0, 256, (37, 45, 3), dtype=np.uint8)  # W % 8 != 0: a padded plane
    plane = np.empty((37, 48), np.uint8)
    rowmin = np.zeros(37, np.uint8)
    _cb_eq1_below(bgr, plane, plane.view(np.uint64), limit, 0, rowmin)
    ref = cv2.extractChannel(cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb), 2)
    np.testing.assert_array_equal(plane[:, :45], ref)
    assert (plane[:, 45:] == 255).all()
    np.testing.assert_array_equal(rowmin, ref.min(axis=1))


@pytest.mark.parametrize("width", [1, 7, 8, 9, 31, 32, 33, 320])
def test_yellow_mask_matches_an_opencv_transcription(width):
    """Eq. 1-2 on a yellow box (band check and hue check pass) as cvtColor + calcHist + inRange."""
    img = np.full((24, width, 3), 128, np.uint8)
    img[4:20, : max(1, width // 2)] = (40, 200, 220)
    cb = cv2.extractChannel(cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb), 2)
    hist = cv2.calcHist([cb], [0], None, [256], [0, 256]).ravel()
    t = int(np.flatnonzero(hist > 0)[0])
    lo, hi = int(np.floor(t - 0.1 * t)) + 1, int(np.ceil(t + 0.1 * t)) - 1
    expect = np.where(cv2.inRange(cb, lo, hi) > 0, 100, 0).astype(np.uint8)
    np.testing.assert_array_equal(threshold_image(img, h=0), expect)


@pytest.mark.parametrize("h", [1, 2, 3, 4, 5, 6, 9])
@pytest.mark.parametrize("w", [1, 2, 3, 4, 5, 6, 15, 16, 17, 31, 32, 33, 47])
def test_gauss5_every_small_shape_bit_exact(h, w):
    rng = np.random.default_rng(100 * h + w)
    img = rng.integers(0, 256, (h, w), dtype=np.uint8)
    ref = cv2.GaussianBlur(img, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101)
    np.testing.assert_array_equal(gauss5(img), ref)


def test_gauss5_extremes_bit_exact():
    """Sums at the uint16 limit (all 255) and alternating 0/255 patterns round as OpenCV does."""
    for img in (np.full((12, 40), 255, np.uint8),
                (np.indices((12, 40)).sum(0) % 2 * 255).astype(np.uint8),
                (np.arange(40)[None, :] % 3 == 0).repeat(12, 0).astype(np.uint8) * 255):
        ref = cv2.GaussianBlur(img, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101)
        np.testing.assert_array_equal(gauss5(img), ref)
