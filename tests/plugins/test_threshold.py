"""colour.threshold against OpenCV (cvtColor + inRange) and numpy transcriptions of Eq. 1-3, 19-22."""

import cv2
import numpy as np
import pytest

from plugins.colour.threshold import (
    LABEL_VALUES,
    Threshold,
    ThresholdParams,
    ThresholdStereo,
    colour_planes,
    histogram_peaks,
    threshold_image,
    warmup,
)
from schemas.messages import Image, StereoPair

ALL = ("red", "green", "blue", "yellow")
BGR = {"red": (150, 40, 230), "green": (40, 140, 50), "blue": (200, 60, 20), "yellow": (40, 200, 220)}


def scene(noise: int = 0, seed: int = 0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Grey background with one 30x30 patch per colour; returns image and ground-truth masks."""
    img = np.full((120, 160, 3), 128, np.uint8)
    truth = {}
    for k, (name, bgr) in enumerate(BGR.items()):
        m = np.zeros(img.shape[:2], bool)
        m[20 + 50 * (k // 2): 50 + 50 * (k // 2), 20 + 70 * (k % 2): 50 + 70 * (k % 2)] = True
        img[m] = bgr
        truth[name] = m
    if noise:
        rng = np.random.default_rng(seed)
        img = np.clip(img.astype(int) + rng.integers(-noise, noise + 1, img.shape), 0, 255).astype(np.uint8)
    return img, truth


def images():
    rng = np.random.default_rng(42)
    yield "random", rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    yield "black", np.zeros((17, 23, 3), np.uint8)
    yield "white", np.full((17, 23, 3), 255, np.uint8)
    yield "constant", np.full((9, 5, 3), (30, 200, 90), np.uint8)
    edge = np.zeros((16, 16, 3), np.uint8)
    edge[:, 8:] = 255
    edge[::3, :, 1] = 255
    yield "edges", edge
    yield "one_pixel", np.full((1, 1, 3), (10, 250, 250), np.uint8)
    yield "scene", scene(noise=6)[0]


# --- independent references ------------------------------------------------------------------
def peaks_ref(hist, h, radius):
    out = []
    for t in range(256):
        lo, hi = max(0, t - radius), min(255, t + radius)
        if hist[t] > h and all(hist[t] >= hist[s] for s in range(lo, hi + 1)):
            out.append(t)
    return out


def ycbcr_ref(img, p: ThresholdParams):
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    cr, cb = ycc[..., 1].astype(float), ycc[..., 2].astype(float)
    hcr = np.bincount(ycc[..., 1].ravel(), minlength=256)
    hcb = np.bincount(ycc[..., 2].ravel(), minlength=256)
    tol, band = p.tolerance, p.neutral_band
    out = np.zeros(img.shape[:2], np.uint8)
    conds = []
    pcr, pcb = peaks_ref(hcr, p.h, p.peak_radius), peaks_ref(hcb, p.h, p.peak_radius)
    if "red" in p.colours and pcr and (band is None or pcr[-1] > 128 + band):
        t1 = pcr[-1]
        conds.append((LABEL_VALUES["red"], (cr > t1 - tol * t1) & (cb >= 130) & (cb <= 160)))  # Eq. 3's bounds
    if "green" in p.colours:
        conds.append((LABEL_VALUES["green"], (cb >= 70) & (cb <= 100) & (cr >= 85) & (cr <= 120)))
    if "blue" in p.colours and pcb and pcr and (band is None or (pcb[-1] > 128 + band and pcr[0] < 128 - band)):
        t2, t3 = pcb[-1], pcr[0]
        conds.append((LABEL_VALUES["blue"], (cb > t2 - tol * t2) & (cr < t3 + tol * t3)))
    if "yellow" in p.colours:
        above = [t for t in range(256) if hcb[t] > p.h]
        hue_ok = True
        if above and p.yellow_hue_check:  # the first 64 pixels of bin T (raster order) are yellow in hue
            crs = ycc[..., 1][ycc[..., 2] == above[0]][:64].astype(float)
            hue_ok = crs.mean() > 128 and 128 - above[0] >= crs.mean() - 128
        if above and hue_ok and (band is None or above[0] < 128 - band):
            t4 = above[0]
            # Eq. 2 with OpenCV: strict band as an inclusive inRange on the integers inside it
            lo, hi = int(np.floor(t4 - tol * t4)) + 1, int(np.ceil(t4 + tol * t4)) - 1
            conds.append((LABEL_VALUES["yellow"], cv2.inRange(ycc[..., 2], lo, hi) > 0))
    for val, c in reversed(conds):
        out[c] = val
    return out


def hsi_ref(img):
    b, g, r = (img[..., k].astype(np.float64) for k in range(3))
    total = r + g + b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(total > 0, 1 - 3 * np.minimum(np.minimum(r, g), b) / total, 0.0)
        num = 0.5 * ((r - g) + (r - b))
        den = np.sqrt((r - g) ** 2 + (r - b) * (g - b))
        theta = np.degrees(np.arccos(np.clip(num / den, -1, 1)))
    hue = np.where(den > 0, np.where(b <= g, theta, 360 - theta), 0.0)
    return hue, s


def hsi_label_ref(img, p: ThresholdParams):
    hue, s = hsi_ref(img)
    out = np.zeros(img.shape[:2], np.uint8)
    conds = {
        "red": ((hue >= p.hsi_red_h_min_deg) | (hue <= p.hsi_red_h_max_deg)) & (s >= p.hsi_red_s_min) & (s <= p.hsi_red_s_max),
        "green": (hue >= 115) & (hue <= 125) & (s >= 0.35) & (s <= 0.54),
        "blue": (hue >= 235) & (hue <= 245) & (s >= 0.66) & (s <= 0.94),
        "yellow": (hue >= 55) & (hue <= 65) & (s > 0.35) & (s < 0.43),
    }
    for c in reversed(ALL):
        if c in p.colours:
            out[conds[c]] = LABEL_VALUES[c]
    # pixels within rounding distance of a bound may legitimately differ (acos/ulp)
    near = np.zeros(img.shape[:2], bool)
    for bound in (355, 5, 115, 125, 235, 245, 55, 65):
        near |= np.abs(hue - bound) < 1e-9
    for bound in (0.70, 0.80, 0.35, 0.54, 0.66, 0.94, 0.43):
        near |= np.abs(s - bound) < 1e-9
    return out, near


def cmyk_ref(img, p: ThresholdParams):
    c = 255 - img[..., 2].astype(int)
    m = 255 - img[..., 1].astype(int)
    y = 255 - img[..., 0].astype(int)
    tol = p.tolerance

    def top(ch):
        pk = peaks_ref(np.bincount(ch.ravel(), minlength=256), p.h, p.peak_radius)
        return None if not pk else pk[-1] - tol * pk[-1]

    t1, t2, t3 = top(y), top(c), top(m)
    out = np.zeros(img.shape[:2], np.uint8)
    conds = []
    if "red" in p.colours and t3 is not None:
        conds.append(("red", (m > t3) & (c >= 80) & (c <= 115)))
    if "green" in p.colours and t1 is not None:
        conds.append(("green", (y >= t1) & (m >= 80) & (m <= 135)))
    if "blue" in p.colours and t2 is not None:
        conds.append(("blue", (c >= t2) & (m >= 180) & (m <= 230)))
    if "yellow" in p.colours and t1 is not None:
        conds.append(("yellow", (y > t1) & (c < 5)))
    for name, cond in reversed(conds):
        out[cond] = LABEL_VALUES[name]
    return out


# --- tests ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,img", list(images()))
def test_ycrcb_planes_bit_exact_with_opencv(name, img):
    planes, hist = colour_planes(img, "ycbcr")
    ref = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    for k in range(3):
        np.testing.assert_array_equal(planes[k], ref[..., k])
    np.testing.assert_array_equal(hist[1], np.bincount(ref[..., 1].ravel(), minlength=256))
    np.testing.assert_array_equal(hist[2], np.bincount(ref[..., 2].ravel(), minlength=256))


@pytest.mark.parametrize("colours", [("yellow",), ALL, ("red", "blue")])
@pytest.mark.parametrize("band", [10, None])
@pytest.mark.parametrize("name,img", list(images()))
def test_ycbcr_matches_reference(name, img, colours, band):
    p = ThresholdParams(colours=colours, neutral_band=band, h=3)
    np.testing.assert_array_equal(threshold_image(img, p), ycbcr_ref(img, p))


@pytest.mark.parametrize("width", [64, 61])  # W % 8 == 0 labels in place; otherwise a padded plane
@pytest.mark.parametrize("band", [10, None])
def test_yellow_band_skips_rows_without_yellow_cb(width, band):
    """The yellow-only path labels only rows whose minimum Cb can lie in the band and zeroes the
    others: few yellow rows, rows whose darkest Cb is below the neutral band but above the yellow
    band (a blue-less green), rows darker than the band's lower bound (pure blue-free red + yellow
    on one row), against the reference on the full planes."""
    rng = np.random.default_rng(width)
    img = np.full((40, width, 3), 128, np.uint8)
    img[5:8, 10:30] = (40, 200, 220)          # 3 yellow rows (Cb ~ 45)
    img[12:14, 3:20] = (40, 140, 50)          # green: Cb ~ 90, below the neutral band, above the yellow band
    img[20, 2:40] = (40, 200, 220)            # one yellow row with a much darker pixel on it
    img[20, 45] = (0, 255, 255)               # Cb 0 on a yellow row: that row's minimum is below lo
    img[30:32] = (40, 200, 220)               # two full rows
    img = np.clip(img.astype(int) + rng.integers(-2, 3, img.shape), 0, 255).astype(np.uint8)
    for p in (ThresholdParams(neutral_band=band, h=20), ThresholdParams(neutral_band=band, h=20, yellow_hue_check=False),
              ThresholdParams(neutral_band=band, h=10 ** 6)):
        got = threshold_image(img, p)
        np.testing.assert_array_equal(got, ycbcr_ref(img, p))
    assert (threshold_image(img, ThresholdParams(neutral_band=band, h=20))[[5, 6, 7, 20, 30, 31]] == 100).any(axis=1).all()


def _colours_by_cb(lo: int, hi: int) -> dict[int, tuple[int, int, int]]:
    """One yellowish BGR colour (Cr > 128) per Cb value in [lo, hi], found with OpenCV."""
    rng = np.random.default_rng(7)
    cand = rng.integers(0, 256, (1, 200_000, 3), dtype=np.uint8)
    ycc = cv2.cvtColor(cand, cv2.COLOR_BGR2YCrCb)[0]
    out = {}
    for k in np.flatnonzero((ycc[:, 1] > 140) & (ycc[:, 2] >= lo) & (ycc[:, 2] <= hi)):
        out.setdefault(int(ycc[k, 2]), tuple(int(c) for c in cand[0, k]))
    assert len(out) == hi - lo + 1
    return out


@pytest.mark.parametrize("at", [0, 1, 3, 4, 5, 9, None])  # None: no bin above h below the band
def test_yellow_t_anywhere_above_the_darkest_cb(at):
    """Eq. 1's T when the darkest Cb values hold h pixels or fewer: T counted directly (the first
    candidates from the darkest Cb up), or from the histogram after them, or none at all; the
    counted pixels spread over rows and columns, against the bincount reference."""
    h = 30
    base = 60
    cols = _colours_by_cb(base, base + 12)
    img = np.full((48, 96, 3), 128, np.uint8)
    rng = np.random.default_rng(0 if at is None else at)
    free = list(rng.permutation(48 * 96))
    free.remove(48 * 96 - 1)
    for k in range(13):
        n = h + 1 if k == at else h  # h pixels are not above h: not T; h + 1 are
        if at is not None and k > at:
            n = 3 * h
        if k == at:  # one of T's pixels in the last row and column: every pixel counts
            img[47, 95] = cols[base + k]
            n -= 1
        for _ in range(n):
            y, x = divmod(int(free.pop()), 96)
            img[y, x] = cols[base + k]
    for hue in (True, False):
        p = ThresholdParams(h=h, yellow_hue_check=hue)
        np.testing.assert_array_equal(threshold_image(img, p), ycbcr_ref(img, p))
    got = threshold_image(img, ThresholdParams(h=h, yellow_hue_check=False))
    if at is None:
        assert not got.any()
    else:  # the band around T = base + at labels T's pixels
        cb = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)[..., 2]
        assert (got[cb == base + at] == LABEL_VALUES["yellow"]).all()


@pytest.mark.parametrize("name,img", list(images()))
def test_hsi_matches_reference(name, img):
    p = ThresholdParams(space="hsi", colours=ALL)
    out = threshold_image(img, p)
    ref, near = hsi_label_ref(img, p)
    assert np.array_equal(out[~near], ref[~near])


@pytest.mark.parametrize("colours", [("yellow",), ALL])
@pytest.mark.parametrize("name,img", list(images()))
def test_cmyk_matches_reference(name, img, colours):
    p = ThresholdParams(space="cmyk", colours=colours, h=3)
    np.testing.assert_array_equal(threshold_image(img, p), cmyk_ref(img, p))


def test_cmyk_planes():
    img = next(images())[1]
    planes, hist = colour_planes(img, "cmyk")
    np.testing.assert_array_equal(planes[0], 255 - img[..., 2])
    np.testing.assert_array_equal(planes[1], 255 - img[..., 1])
    np.testing.assert_array_equal(planes[2], 255 - img[..., 0])


def test_ycbcr_segments_four_colour_scene():
    # paper: > 92 % of the object, no background. Noise of +-4 levels already moves Eq. 1's T4 to
    # the tail of the yellow Cb distribution (84 % found): the method's own sensitivity.
    img, truth = scene(noise=2)
    out = threshold_image(img, colours=ALL, h=20)
    for name, m in truth.items():
        assert np.mean(out[m] == LABEL_VALUES[name]) > 0.92, name
    background = ~np.any(np.stack(list(truth.values())), axis=0)
    assert np.all(out[background] == 0)


def test_hsi_finds_pure_hues():
    img = np.zeros((4, 4, 3), np.uint8)
    img[0] = (60, 60, 255)  # H = 0, S = 1 - 3*60/375 = 0.52 -> below red's 0.70
    img[1] = (30, 30, 180)  # S = 1 - 90/240 = 0.625 -> no
    img[2] = (20, 20, 200)  # S = 1 - 60/240 = 0.75, H = 0 -> red
    img[3] = (60, 155, 155)  # yellow H = 60, S = 1 - 180/370 = 0.5135 -> not yellow (S >= 0.43)
    out = threshold_image(img, space="hsi", colours=ALL)
    assert out[0].tolist() == [0] * 4
    assert out[1].tolist() == [0] * 4
    assert out[2].tolist() == [255] * 4
    assert out[3].tolist() == [0] * 4


@pytest.mark.parametrize("space", ["ycbcr", "hsi"])
@pytest.mark.parametrize("value", [0, 128, 255])
def test_no_object_gives_empty_mask(space, value):
    img = np.full((60, 80, 3), value, np.uint8)
    assert not threshold_image(img, space=space, colours=ALL).any()


def test_cmyk_yellow_grey_image_empty():
    assert not threshold_image(np.full((20, 20, 3), 128, np.uint8), space="cmyk").any()


def test_literal_eq1_labels_grey_background():
    """Without the neutral-band interpretation Eq. 1 picks the grey background (documented)."""
    img = np.full((20, 20, 3), 128, np.uint8)
    assert threshold_image(img, neutral_band=None, yellow_hue_check=False).all()


@pytest.mark.parametrize("band", [10, None])
def test_yellow_hue_check_rejects_a_green_or_red_t(band):
    """Without yellow in view Eq. 1's T is the darkest-Cb face (a green one, or a red with little
    blue): the literal rule labels that face yellow, the hue check (mean Cr of bin T) labels
    nothing. With the yellow patch back, both give the same masks."""
    img, truth = scene()
    grey = np.array([128, 128, 128], np.uint8)
    green_only, red_only = img.copy(), img.copy()
    green_only[~truth["green"]] = grey
    red_only[:] = grey
    red_only[truth["red"]] = (20, 30, 220)  # Cb 91, Cr 224: warm, but red, not yellow
    yellow = LABEL_VALUES["yellow"]
    for case, face in ((green_only, truth["green"]), (red_only, truth["red"])):
        lit = threshold_image(case, neutral_band=band, h=10, yellow_hue_check=False)
        np.testing.assert_array_equal(lit == yellow, face)  # the whole face called yellow
        for colours in (("yellow",), ALL):
            assert not (threshold_image(case, colours=colours, neutral_band=band, h=10) == yellow).any()
    for colours in (("yellow",), ALL):
        with_check = threshold_image(img, colours=colours, neutral_band=band, h=10)
        np.testing.assert_array_equal(with_check == yellow, truth["yellow"])
        np.testing.assert_array_equal(with_check, threshold_image(img, colours=colours, neutral_band=band, h=10,
                                                                  yellow_hue_check=False))


# BGR colours with Cr 131 (warm, yellow enough for the hue check at these T) and Cb = the key
_CB_EDGE = {118: (113, 131, 134), 117: (111, 131, 134), 98: (77, 138, 134), 97: (75, 139, 134)}


@pytest.mark.parametrize("width", [64, 61])
@pytest.mark.parametrize("band", [10, 30])
def test_yellow_t_at_the_neutral_band_edge(band, width):
    """Eq. 1's T exactly at the neutral band's edge: ``T = 128 - band`` lies in the band ("colour
    absent": T >= 128 - band is rejected, empty mask), ``T = 127 - band`` does not (its face is
    labelled). The yellow-only fast path and the four-colour path agree with each other and with
    the reference on both sides of the edge."""
    bg = (154, 108, 115)  # Cb 150, Cr 128: no peak for red or blue, outside every yellow band here
    face = np.zeros((30, width), bool)
    face[10:20, 10:30] = True  # 200 px > h
    for t in (128 - band, 127 - band):
        img = np.full((30, width, 3), bg, np.uint8)
        img[face] = _CB_EDGE[t]
        ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
        assert set(ycc[..., 2][face].tolist()) == {t} and set(ycc[..., 1][face].tolist()) == {131}
        assert set(ycc[..., 2][~face].tolist()) == {150}
        for hue in (True, False):
            one = threshold_image(img, neutral_band=band, yellow_hue_check=hue)
            four = threshold_image(img, colours=ALL, neutral_band=band, yellow_hue_check=hue)
            np.testing.assert_array_equal(one, four)
            np.testing.assert_array_equal(four, ycbcr_ref(img, ThresholdParams(colours=ALL, neutral_band=band,
                                                                                yellow_hue_check=hue)))
            if t == 128 - band:
                assert not one.any()
            else:
                np.testing.assert_array_equal(one, np.where(face, LABEL_VALUES["yellow"], 0))


def test_h_above_every_bin_gives_empty():
    img, _ = scene()
    assert not threshold_image(img, h=10**6, colours=("yellow", "red", "blue")).any()


def test_histogram_peaks():
    rng = np.random.default_rng(3)
    for _ in range(20):
        hist = rng.integers(0, 50, 256)
        for r in (0, 1, 3):
            assert histogram_peaks(hist, 20, r).tolist() == peaks_ref(hist, 20, r)


def test_params_validation():
    with pytest.raises(ValueError, match=r"colours repeated: \['yellow', 'yellow'\]"):
        ThresholdParams(colours=("yellow", "yellow"))
    with pytest.raises(ValueError, match="Input should be 'red', 'green', 'blue' or 'yellow'"):
        ThresholdParams(colours=("purple",))
    with pytest.raises(ValueError, match=r"bogus\s+Extra inputs are not permitted"):
        ThresholdParams(bogus=1)
    with pytest.raises(ValueError, match=r"needs an \(H, W, 3\) uint8 BGR image, got uint8 \(4, 4\)"):
        threshold_image(np.zeros((4, 4), np.uint8))


def test_plugins():
    warmup()
    img, truth = scene()
    node = Threshold({"colours": ["yellow", "red"]})
    out = node.process(image=Image(data=img))["mask"]
    assert out.labels == {255: "red", 100: "yellow"}
    assert np.all(out.data[truth["yellow"]] == 100)
    pair = StereoPair(left=Image(data=img), right=Image(data=img[:, ::-1].copy()))
    masks = ThresholdStereo().process(stereo=pair)["masks"]
    assert masks.left.labels == {100: "yellow"}
    np.testing.assert_array_equal(masks.right.data, masks.left.data[:, ::-1])
