"""Adaptive colour thresholds of the ATRV-mini vision chain (Tsalatsanis 2007, Eq. 1-3, 19-22).

An image is converted to YCbCr, HSI or CMY(K) and every pixel gets the label of the first colour
(in Eq. 3's case order red, green, blue, yellow) whose bounds it satisfies. Label values are fixed
by the paper's Eq. 3: red 255, green 200, blue 150, yellow 100 (also for a yellow-only mask, so a
downstream stage sees the same value whatever the colour set). Spec: ``shared/spec/atrv.md``
§YCbCr thresholds, §HSI thresholds, §CMYK thresholds.

The YCbCr and CMY conversions are fused with the histograms in one pass (the thresholds T of
Eq. 1 and 3 depend on the whole image), then one labelling pass compares each pixel with integer
bounds. The YCbCr conversion is bit-exact with ``cv2.cvtColor(..., cv2.COLOR_BGR2YCrCb)``
(14-bit fixed point). HSI is one pass (no histogram). The yellow-only YCbCr case computes only
Cb (into the output buffer), histograms only the 32-pixel chunks below the neutral band, and
labels in place: its cost depends on how much of the image has a dark Cb.

Examples
--------
>>> import numpy as np
>>> img = np.full((40, 40, 3), 128, np.uint8)
>>> img[10:30, 10:30] = (40, 200, 220)          # a yellow square (BGR)
>>> mask = threshold_image(img)
>>> int(mask[20, 20]), int(mask[0, 0])
(100, 0)
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from nav_core.jit import njit
from pydantic import Field, field_validator

from nav_core.plugin import Input, Output, Plugin, PluginParams
from schemas.messages import Image, Mask, StereoMasks, StereoPair

Colour = Literal["red", "green", "blue", "yellow"]

#: Eq. 3's case order (the first matching case wins) and label values.
COLOUR_ORDER: tuple[str, ...] = ("red", "green", "blue", "yellow")
LABEL_VALUES: dict[str, int] = {"red": 255, "green": 200, "blue": 150, "yellow": 100}
YELLOW = LABEL_VALUES["yellow"]

# plane indices
_Y, _CR, _CB = 0, 1, 2  # YCrCb planes, OpenCV's order
_C, _M, _YE = 0, 1, 2  # CMY planes


class ThresholdParams(PluginParams):
    """Parameters of the colour threshold (Tsalatsanis 2007, Eq. 1-3, 19-22; spec atrv.md)."""

    space: Literal["ycbcr", "hsi", "cmyk"] = Field(
        "ycbcr", description="colour space; the paper uses YCbCr on the robot (HSI, CMYK for comparison)"
    )
    colours: tuple[Colour, ...] = Field(
        ("yellow",), min_length=1,
        description="colours to extract; the paper's single-colour case is yellow (Eq. 2); "
        "all four is Eq. 3 / 20 / 22. Order is irrelevant: Eq. 3's case order decides overlaps",
    )
    h: int = Field(
        50, ge=0,
        description="Eq. 1 h: a histogram bin counts only with more than h pixels (px). The paper gives "
        "no value; 50 px is about a Type II obstacle at 8 m on 320x240",
    )
    tolerance: float = Field(0.1, ge=0.0, lt=1.0, description="threshold band around T (paper: 10 %, Eq. 2, 21-22)")
    peak_radius: int = Field(
        1, ge=0,
        description="interpretation (spec atrv.md): a histogram peak is a bin with count > h that is >= every "
        "bin within this radius (bins); 0 = any bin above h",
    )
    yellow_hue_check: bool = Field(
        True,
        description="interpretation (not in the paper): Eq. 1's darkest-Cb bin T is taken as yellow only if its "
        "pixels are yellow in hue: mean Cr > 128 (warm: rejects green, Cr < 128) and 128 - T >= mean Cr - 128 "
        "(nearer yellow than orange or red). Without yellow in view Eq. 1 otherwise labels the darkest-Cb thing "
        "(a green or red face) yellow. The mean is over the first 64 pixels of bin T in raster order. YCbCr only",
    )
    neutral_band: int | None = Field(
        10, ge=0, le=127,
        description="interpretation (not in the paper): a YCbCr threshold T within this many levels of the "
        "neutral 128 (a grey, colourless background) means 'colour absent' -> empty mask for that colour. "
        "None = the paper's literal Eq. 1, which labels some background even with no object",
    )
    # YCbCr fixed bounds, Eq. 3
    ycbcr_red_cb_min: int = Field(130, ge=0, le=255, description="Eq. 3 red: Cb >= this")
    ycbcr_red_cb_max: int = Field(160, ge=0, le=255, description="Eq. 3 red: Cb <= this")
    ycbcr_green_cb_min: int = Field(70, ge=0, le=255, description="Eq. 3 green: Cb >= this")
    ycbcr_green_cb_max: int = Field(100, ge=0, le=255, description="Eq. 3 green: Cb <= this")
    ycbcr_green_cr_min: int = Field(85, ge=0, le=255, description="Eq. 3 green: Cr >= this")
    ycbcr_green_cr_max: int = Field(120, ge=0, le=255, description="Eq. 3 green: Cr <= this")
    # HSI bounds, Eq. 19-20 (hue in degrees, saturation in [0, 1], Gonzalez & Woods HSI)
    hsi_red_h_min_deg: float = Field(355.0, ge=0, le=360, description="Eq. 20 red hue from (deg); interpretation of the garbled '35..5': H >= 355 or H <= 5")
    hsi_red_h_max_deg: float = Field(5.0, ge=0, le=360, description="Eq. 20 red hue to (deg); min > max wraps through 0")
    hsi_red_s_min: float = Field(0.70, ge=0, le=1, description="Eq. 20 red: S >= this")
    hsi_red_s_max: float = Field(0.80, ge=0, le=1, description="Eq. 20 red: S <= this")
    hsi_green_h_min_deg: float = Field(115.0, ge=0, le=360, description="Eq. 20 green: H >= this (deg)")
    hsi_green_h_max_deg: float = Field(125.0, ge=0, le=360, description="Eq. 20 green: H <= this (deg)")
    hsi_green_s_min: float = Field(0.35, ge=0, le=1, description="Eq. 20 green: S >= this")
    hsi_green_s_max: float = Field(0.54, ge=0, le=1, description="Eq. 20 green: S <= this")
    hsi_blue_h_min_deg: float = Field(235.0, ge=0, le=360, description="Eq. 20 blue: H >= this (deg)")
    hsi_blue_h_max_deg: float = Field(245.0, ge=0, le=360, description="Eq. 20 blue: H <= this (deg)")
    hsi_blue_s_min: float = Field(0.66, ge=0, le=1, description="Eq. 20 blue: S >= this")
    hsi_blue_s_max: float = Field(0.94, ge=0, le=1, description="Eq. 20 blue: S <= this")
    hsi_yellow_h_min_deg: float = Field(55.0, ge=0, le=360, description="Eq. 19 yellow: H >= this (deg)")
    hsi_yellow_h_max_deg: float = Field(65.0, ge=0, le=360, description="Eq. 19 yellow: H <= this (deg)")
    hsi_yellow_s_min: float = Field(0.35, ge=0, le=1, description="Eq. 19 yellow: S > this (strict)")
    hsi_yellow_s_max: float = Field(0.43, ge=0, le=1, description="Eq. 19 yellow: S < this (strict)")
    # CMY bounds, Eq. 21-22 (C = 255 - R, M = 255 - G, Y = 255 - B)
    cmyk_yellow_c_max: int = Field(5, ge=0, le=256, description="Eq. 21-22 yellow: C < this (strict)")
    cmyk_red_c_min: int = Field(80, ge=0, le=255, description="Eq. 22 red: C >= this")
    cmyk_red_c_max: int = Field(115, ge=0, le=255, description="Eq. 22 red: C <= this")
    cmyk_green_m_min: int = Field(80, ge=0, le=255, description="Eq. 22 green: M >= this (the prose's 8 is taken as the equation's 80)")
    cmyk_green_m_max: int = Field(135, ge=0, le=255, description="Eq. 22 green: M <= this")
    cmyk_blue_m_min: int = Field(180, ge=0, le=255, description="Eq. 22 blue: M >= this")
    cmyk_blue_m_max: int = Field(230, ge=0, le=255, description="Eq. 22 blue: M <= this")

    @field_validator("colours")
    @classmethod
    def _unique(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(v)) != len(v):
            raise ValueError(f"colours repeated: {list(v)}; list each of red/green/blue/yellow once")
        return v


# --- kernels --------------------------------------------------------------------------------
@njit(cache=True)
def _ycrcb_hist(bgr, planes, hist, want_cr, want_cb):
    """BGR -> Y, Cr, Cb planes (OpenCV 14-bit fixed point) and Cr/Cb histograms, one pass.

    Every intermediate is cast back to int32: numba widens int32 arithmetic to int64 otherwise,
    which halves the SIMD width (measured-facts, numba vs OpenCV).
    """
    h, w = bgr.shape[0], bgr.shape[1]
    flat = bgr.reshape(h, w * 3)  # flat rows: strided 2-D indexing does not vectorise here (2x slower)
    sub = np.zeros((2, 4, 256), np.int32)
    for i in range(h):
        src = flat[i]
        py = planes[0, i]
        pr = planes[1, i]
        pb = planes[2, i]
        for j in range(w):
            b = np.int32(src[3 * j])
            g = np.int32(src[3 * j + 1])
            r = np.int32(src[3 * j + 2])
            y = _y601(b, g, r)
            cr = np.int32(np.int32(np.int32(r - y) * np.int32(11682)) + np.int32(2105344)) >> np.int32(14)
            cb = np.int32(np.int32(np.int32(b - y) * np.int32(9241)) + np.int32(2105344)) >> np.int32(14)
            py[j] = np.uint8(y)
            pr[j] = np.uint8(min(max(np.int32(cr), np.int32(0)), np.int32(255)))
            pb[j] = np.uint8(min(max(np.int32(cb), np.int32(0)), np.int32(255)))
        if want_cr:
            _hist_row(pr, sub[0])
        if want_cb:
            _hist_row(pb, sub[1])
    for k in range(256):
        hist[1, k] += sub[0, 0, k] + sub[0, 1, k] + sub[0, 2, k] + sub[0, 3, k]
        hist[2, k] += sub[1, 0, k] + sub[1, 1, k] + sub[1, 2, k] + sub[1, 3, k]


@njit(cache=True, inline="always")
def _y601(b, g, r):
    """Y of BT.601 full range in OpenCV's 14-bit fixed point, all int32 (b, g, r int32 in 0..255)."""
    s = np.int32(np.int32(np.int32(1868) * b) + np.int32(np.int32(9617) * g)
                 + np.int32(np.int32(4899) * r) + np.int32(8192))
    return np.int32(s >> np.int32(14))


@njit(cache=True, inline="always")
def _cb601(b8, g8, r8):
    """Cb of one BGR pixel (uint8 values) in OpenCV's 14-bit fixed point, Y computed, not stored;
    every intermediate int32 (numba widens int32 arithmetic to int64 otherwise: half the SIMD width)."""
    b = np.int32(b8)
    s = np.int32(np.int32(np.int32(1868) * b) + np.int32(np.int32(9617) * np.int32(g8))
                 + np.int32(np.int32(4899) * np.int32(r8)) + np.int32(8192))
    y = np.int32(s >> np.int32(14))
    c = np.int32(np.int32(np.int32(b - y) * np.int32(9241)) + np.int32(2105344))
    c = np.int32(c >> np.int32(14))
    return np.uint8(min(max(c, np.int32(0)), np.int32(255)))


@njit(cache=True)
def _cb_eq1_below(bgr, cb, words, limit, h_min, rowmin):
    """BGR -> Cb plane (OpenCV 14-bit fixed point; Y computed, not stored) and Eq. 1's
    ``T = min{t < limit : H_Cb(t) > h_min}`` (-1 if none), for the yellow-only case.

    ``cb`` is (H, Wp) uint8 with ``Wp >= W`` a multiple of 8 (pad columns are set to 255) and
    ``words`` the same memory as (H, Wp / 8) uint64. With ``limit > 128`` every pixel is
    histogrammed. With ``limit <= 128``, T is searched from the image's darkest Cb ``m0`` up:
    the counts of m0 .. m0 + 3 (four candidates) are taken exactly by vectorised compares over
    the rows whose minimum can hold them; only if none exceeds ``h_min`` is the rest histogrammed,
    and then only the 32-pixel chunks holding a value below ``limit`` (a SWAR byte test on four
    words decides), so the scalar scatter touches only chunks crossing a dark-Cb object.
    ``rowmin`` (H,) uint8 receives each row's minimum Cb when ``limit <= 128`` (for :func:`_cr_mean_at`).
    """
    h, w = bgr.shape[0], bgr.shape[1]
    sub = np.zeros((4, 256), np.int32)
    flat = bgr.reshape(h, w * 3)
    for i in range(h):  # conversion alone first: it vectorises best without the histogram code
        src = flat[i]
        o = cb[i]
        for j in range(w):
            o[j] = _cb601(src[3 * j], src[3 * j + 1], src[3 * j + 2])
        pad = o[w:]
        for j in range(pad.shape[0]):
            pad[j] = np.uint8(255)
    if limit > 128:
        for i in range(h):
            _hist_row(cb[i, :w], sub)
        for k in range(min(limit, 256)):
            if sub[0, k] + sub[1, k] + sub[2, k] + sub[3, k] > h_min:
                return k
        return -1
    lim8 = np.uint8(limit)
    m0 = np.uint8(255)
    for i in range(h):
        o = cb[i]
        m = np.uint8(255)
        for j in range(o.shape[0]):  # loop from 0 over the row view: vectorised minimum
            v = o[j]
            m = v if v < m else m
        rowmin[i] = m
        m0 = m if m < m0 else m0
    # Eq. 1's T is nearly always the darkest Cb itself (every sim frame with a yellow object but
    # 2 of ~75 here, and noisy test scenes): count the candidates m0, m0 + 1, ... exactly, one
    # vectorised compare per pixel of the rows that can hold them (~1 us), before any histogram.
    t = np.int64(m0)
    for _ in range(4):  # candidates of Eq. 1's T counted directly, from the darkest Cb up
        if t >= limit:
            return -1
        t8 = np.uint8(t)
        n = 0
        for i in range(h):
            if rowmin[i] > t8:
                continue
            o = cb[i]
            c = 0
            for j in range(w):
                c += o[j] == t8
            n += c
        if n > h_min:
            return t
        t += 1
    # otherwise the exact histogram of the 32-pixel chunks holding a value below `limit`
    ones = np.uint64(0x0101010101010101)
    high = ones * np.uint64(128)
    n_lim = ones * np.uint64(limit)
    nw = words.shape[1]
    for i in range(h):
        if rowmin[i] >= lim8:
            continue
        o = cb[i]
        wr = words[i]
        for q in range(0, nw, 4):
            x = np.uint64(0)
            for k in range(q, min(q + 4, nw)):
                y = wr[k]
                # byte < limit (<= 128), without borrows: ~((y | 0x80..) - limit..) & ~y & 0x80..
                x |= ~((y | high) - n_lim) & ~y & high
            if x != np.uint64(0):
                _hist_row(o[8 * q:min(8 * q + 32, w)], sub)
    for k in range(t, limit):  # the bins below t were counted exactly above, none > h_min
        if sub[0, k] + sub[1, k] + sub[2, k] + sub[3, k] > h_min:
            return k
    return -1


@njit(cache=True)
def _yellow_mask(bgr, limit, h_min, hue_check, tol, value):
    """The whole yellow-only YCbCr path in one call: Cb and Eq. 1's T (:func:`_cb_eq1_below`), the
    yellow hue check (:func:`_cr_mean_at`, :func:`_yellow_hue`), Eq. 2's strict band as inclusive
    integers (:func:`_gt` / :func:`_lt`, as :func:`_ycbcr_rules`) and the labelling; returns the
    (H, W) uint8 mask and T (-1: nothing labelled).

    Cb goes into the mask itself when W % 8 == 0 (labelled in place), else into a wider (H, Wp)
    buffer (uint64 words need Wp % 8 == 0). Rows whose recorded minimum Cb is above the band's
    upper bound hold no label and are only zeroed. Everything is allocated here, so the call from
    Python passes one array (each array argument costs the dispatcher ~0.2 us).
    """
    h, w = bgr.shape[0], bgr.shape[1]
    out = np.empty((h, w), np.uint8)
    plane = out if w % 8 == 0 else np.empty((h, w + 8 - w % 8), np.uint8)
    words = plane.view(np.uint64)
    rowmin = np.zeros(h, np.uint8)  # 0 = not recorded (limit > 128): every row is labelled
    t = _cb_eq1_below(bgr, plane, words, limit, h_min, rowmin)
    if t >= 0 and hue_check:
        if t >= 128:  # never yellow in hue: 128 - T < 0 < mean Cr - 128
            t = -1
        else:
            if not _yellow_hue(t, _cr_mean_at(bgr, plane, words, t, 64, rowmin)):
                t = -1
    lo = 1
    hi = 0
    if t >= 0:  # the yellow rule of _ycbcr_rules: Eq. 2's strict band as inclusive integers
        t4 = float(t)
        lo = max(_gt(t4 - tol * t4), 0)
        hi = min(_lt(t4 + tol * t4), 255)
    inplace = plane.shape[1] == w
    for i in range(h):
        o = out[i]
        if lo > hi or rowmin[i] > hi:
            for j in range(w):  # a memset
                o[j] = np.uint8(0)
        elif inplace:
            _band_row_inplace(o, lo, hi, value)
        else:
            _band_row(plane[i], o, lo, hi, value)
    return out, t


@njit(cache=True)
def _band_row_inplace(o, lo, hi, value):
    """o = value where lo <= o <= hi, else 0 (one row, in place)."""
    a = np.uint8(lo)
    b = np.uint8(hi)
    v = np.uint8(value)
    for j in range(o.shape[0]):
        x = o[j]
        o[j] = v if (x >= a) & (x <= b) else np.uint8(0)


@njit(cache=True)
def _band_row(src, o, lo, hi, value):
    """o = value where lo <= src <= hi, else 0 (one row; src may be longer than o). ``src`` must not
    be ``o`` (use :func:`_band_row_inplace`): a possible overlap makes LLVM drop to its scalar loop,
    10x slower."""
    a = np.uint8(lo)
    b = np.uint8(hi)
    v = np.uint8(value)
    for j in range(o.shape[0]):
        x = src[j]
        o[j] = v if (x >= a) & (x <= b) else np.uint8(0)


@njit(cache=True)
def _cr_mean_at(bgr, cb, words, t, max_n, rowmin):
    """Mean Cr (OpenCV's 14-bit fixed point) of up to ``max_n`` pixels whose Cb equals ``t``
    (``t < 128``), scanned from the top; -1.0 if none. Rows whose minimum Cb (``rowmin``, from
    :func:`_cb_eq1_below`, or 0 = unknown) is above ``t`` are skipped; in the others an exact SWAR
    zero-byte test of ``word ^ t`` picks the 8-pixel words holding ``t``, and only their pixels are
    looked at. The yellow hue check of Eq. 1's T costs only these pixels.
    """
    h, w = bgr.shape[0], bgr.shape[1]
    t8 = np.uint8(t)
    low7 = np.uint64(0x7F7F7F7F7F7F7F7F)
    tt = np.uint64(0x0101010101010101) * np.uint64(t)
    nw = words.shape[1]
    total = 0
    n = 0
    for i in range(h):
        if rowmin[i] > t8:
            continue
        o = cb[i]
        wr = words[i]
        src = bgr[i]
        for q in range(nw):
            z = wr[q] ^ tt
            if ~(((z & low7) + low7) | z | low7) == np.uint64(0):  # no byte of z is 0: no t here
                continue
            for j in range(8 * q, min(8 * q + 8, w)):
                if o[j] == t8:
                    b = np.int32(src[j, 0])
                    g = np.int32(src[j, 1])
                    r = np.int32(src[j, 2])
                    c = ((r - _y601(b, g, r)) * np.int32(11682) + np.int32(2105344)) >> np.int32(14)
                    total += min(max(c, 0), 255)
                    n += 1
                    if n >= max_n:
                        return total / n
    return total / n if n else -1.0


@njit(cache=True, inline="always")
def _hist_row(row, sub):
    """Add one uint8 row to four interleaved sub-histograms ``sub (4, 256)`` (breaks the
    store-to-load chain of repeated bins, ~2x on images with large flat regions)."""
    w = row.shape[0]
    j = 0
    while j + 4 <= w:
        sub[0, row[j]] += 1
        sub[1, row[j + 1]] += 1
        sub[2, row[j + 2]] += 1
        sub[3, row[j + 3]] += 1
        j += 4
    while j < w:
        sub[0, row[j]] += 1
        j += 1


@njit(cache=True)
def _cmy_hist(bgr, planes, hist, want):
    """BGR -> C = 255 - R, M = 255 - G, Y = 255 - B planes and their histograms, one pass."""
    h, w = bgr.shape[0], bgr.shape[1]
    for i in range(h):
        src = bgr[i]
        pc = planes[0, i]
        pm = planes[1, i]
        py = planes[2, i]
        for j in range(w):
            pc[j] = np.uint8(255) - src[j, 2]
            pm[j] = np.uint8(255) - src[j, 1]
            py[j] = np.uint8(255) - src[j, 0]
        for k in range(3):
            if want[k]:
                hk = hist[k]
                pk = planes[k, i]
                for j in range(w):
                    hk[pk[j]] += 1


@njit(cache=True)
def _label_ranges(planes, chans, lo, hi, vals, out):
    """out = vals[k] for the first k whose two channel ranges [lo, hi] (inclusive) hold, else 0."""
    h, w = out.shape
    for i in range(h):
        o = out[i]
        for j in range(w):
            o[j] = 0
    for kk in range(chans.shape[0]):
        k = chans.shape[0] - 1 - kk  # reverse priority: earlier cases overwrite later ones
        a_lo = np.int32(lo[k, 0])
        a_hi = np.int32(hi[k, 0])
        b_lo = np.int32(lo[k, 1])
        b_hi = np.int32(hi[k, 1])
        v = vals[k]
        for i in range(h):
            pa = planes[chans[k, 0], i]
            pb = planes[chans[k, 1], i]
            o = out[i]
            for j in range(w):
                a = np.int32(pa[j])
                b = np.int32(pb[j])
                if (a >= a_lo) & (a <= a_hi) & (b >= b_lo) & (b <= b_hi):
                    o[j] = v


@njit(cache=True)
def _hsi_label(bgr, h_lo, h_hi, s_lo, s_hi, vals, out):
    """Gonzalez & Woods HSI (H deg, S in [0, 1]) and the inclusive bounds of Eq. 19-20, one pass.

    A hue range with ``h_lo > h_hi`` wraps through 0 deg. The first colour k whose bounds hold
    labels the pixel.
    """
    h, w = out.shape
    k_n = vals.shape[0]
    for i in range(h):
        src = bgr[i]
        o = out[i]
        for j in range(w):
            b = float(src[j, 0])
            g = float(src[j, 1])
            r = float(src[j, 2])
            total = r + g + b
            mn = min(r, min(g, b))
            s = 1.0 - 3.0 * mn / total if total > 0.0 else 0.0
            num = 0.5 * ((r - g) + (r - b))
            den = math.sqrt((r - g) * (r - g) + (r - b) * (g - b))
            if den > 0.0:
                c = num / den
                c = min(1.0, max(-1.0, c))
                theta = math.degrees(math.acos(c))
                hue = theta if b <= g else 360.0 - theta
            else:
                hue = 0.0
            v = np.uint8(0)
            for k in range(k_n):
                if h_lo[k] <= h_hi[k]:
                    hok = (hue >= h_lo[k]) and (hue <= h_hi[k])
                else:
                    hok = (hue >= h_lo[k]) or (hue <= h_hi[k])
                if hok and s >= s_lo[k] and s <= s_hi[k]:
                    v = vals[k]
                    break
            o[j] = v


# --- histogram thresholds (Python, 256 bins) ------------------------------------------------
def histogram_peaks(hist: np.ndarray, h: int, radius: int) -> np.ndarray:
    """Bins that are peaks: count > ``h`` and >= every bin within ``radius`` (spec atrv.md, Eq. 3).

    Parameters
    ----------
    hist : (256,) int histogram of one 8-bit channel.
    h : minimum count (px) of Eq. 1.
    radius : neighbourhood half width (bins); 0 keeps every bin above ``h``.

    Returns
    -------
    (N,) int64 ascending bin indices.
    """
    hist = np.asarray(hist, np.int64)
    n = hist.shape[0]
    if radius > 0:
        padded = np.concatenate([np.full(radius, -1, np.int64), hist, np.full(radius, -1, np.int64)])
        win = np.lib.stride_tricks.sliding_window_view(padded, 2 * radius + 1)
        local = hist >= win.max(axis=1)
    else:
        local = np.ones(n, bool)
    return np.flatnonzero((hist > h) & local)


@njit(cache=True)
def _gt(x):
    """Smallest integer strictly greater than x (also called from Python)."""
    return math.floor(x) + 1


@njit(cache=True)
def _lt(x):
    """Largest integer strictly less than x (also called from Python)."""
    return math.ceil(x) - 1


@njit(cache=True)
def _yellow_hue(t, cr_mean):
    """The yellow hue check of Eq. 1's T: warm (mean Cr > 128) and nearer yellow than orange."""
    return cr_mean > 128.0 and (128.0 - t) >= (cr_mean - 128.0)


def _ycbcr_rules(hist: np.ndarray, p: ThresholdParams, planes: np.ndarray | None = None
                 ) -> list[tuple[str, int, int, int, int, int, int]]:
    """Eq. 1-3 as (colour, chan_a, lo_a, hi_a, chan_b, lo_b, hi_b), inclusive integer bounds.

    ``planes`` (Y, Cr, Cb) are needed for ``yellow_hue_check``."""
    tol, band = p.tolerance, p.neutral_band
    rules = []
    want = set(p.colours)
    empty = np.zeros(0, np.int64)
    need_peaks = bool(want & {"red", "blue"})  # Eq. 1 alone (yellow, green) needs no peak search
    cr_peaks = histogram_peaks(hist[_CR], p.h, p.peak_radius) if need_peaks else empty
    cb_peaks = histogram_peaks(hist[_CB], p.h, p.peak_radius) if "blue" in want else empty
    if "red" in want and cr_peaks.size:
        t1 = float(cr_peaks[-1])
        if band is None or t1 > 128 + band:
            rules.append(("red", _CR, _gt(t1 - tol * t1), 255, _CB, p.ycbcr_red_cb_min, p.ycbcr_red_cb_max))
    if "green" in want:
        rules.append(("green", _CB, p.ycbcr_green_cb_min, p.ycbcr_green_cb_max,
                      _CR, p.ycbcr_green_cr_min, p.ycbcr_green_cr_max))
    if "blue" in want and cb_peaks.size and cr_peaks.size:
        t2, t3 = float(cb_peaks[-1]), float(cr_peaks[0])
        if band is None or (t2 > 128 + band and t3 < 128 - band):
            rules.append(("blue", _CB, _gt(t2 - tol * t2), 255, _CR, 0, _lt(t3 + tol * t3)))
    if "yellow" in want:
        above = np.flatnonzero(hist[_CB] > p.h)  # Eq. 1: T = min{t : H(t) > h}
        if above.size:
            t4 = float(above[0])
            hue_ok = True
            if p.yellow_hue_check and planes is not None:
                at = planes[_CB] == int(t4)
                hue_ok = bool(at.any()) and _yellow_hue(int(t4), float(planes[_CR][at][:64].mean()))
            if hue_ok and (band is None or t4 < 128 - band):
                lo, hi = _gt(t4 - tol * t4), _lt(t4 + tol * t4)
                rules.append(("yellow", _CB, lo, hi, _CB, lo, hi))
    return rules


def _cmyk_rules(hist: np.ndarray, p: ThresholdParams) -> list[tuple[str, int, int, int, int, int, int]]:
    """Eq. 21-22 as (colour, chan_a, lo_a, hi_a, chan_b, lo_b, hi_b), inclusive integer bounds."""
    tol = p.tolerance
    want = set(p.colours)

    def top(k: int) -> float | None:
        pk = histogram_peaks(hist[k], p.h, p.peak_radius)
        if pk.size == 0:
            return None
        t = float(pk[-1])
        return t - tol * t

    t1, t2, t3 = top(_YE), top(_C), top(_M)
    rules = []
    if "red" in want and t3 is not None:
        rules.append(("red", _M, _gt(t3), 255, _C, p.cmyk_red_c_min, p.cmyk_red_c_max))
    if "green" in want and t1 is not None:
        rules.append(("green", _YE, int(math.ceil(t1)), 255, _M, p.cmyk_green_m_min, p.cmyk_green_m_max))
    if "blue" in want and t2 is not None:
        rules.append(("blue", _C, int(math.ceil(t2)), 255, _M, p.cmyk_blue_m_min, p.cmyk_blue_m_max))
    if "yellow" in want and t1 is not None:
        rules.append(("yellow", _YE, _gt(t1), 255, _C, 0, p.cmyk_yellow_c_max - 1))
    return rules


def _hsi_bounds(p: ThresholdParams) -> tuple[np.ndarray, ...]:
    rows = []
    for c in COLOUR_ORDER:
        if c not in p.colours:
            continue
        s_lo, s_hi = getattr(p, f"hsi_{c}_s_min"), getattr(p, f"hsi_{c}_s_max")
        if c == "yellow":  # Eq. 19: strict on S
            s_lo, s_hi = np.nextafter(s_lo, np.inf), np.nextafter(s_hi, -np.inf)
        rows.append((getattr(p, f"hsi_{c}_h_min_deg"), getattr(p, f"hsi_{c}_h_max_deg"), s_lo, s_hi,
                     LABEL_VALUES[c]))
    a = np.array([r[:4] for r in rows], np.float64).reshape(-1, 4)
    vals = np.array([r[4] for r in rows], np.uint8)
    return a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy(), a[:, 3].copy(), vals


# --- public function ------------------------------------------------------------------------
def labels_for(params: ThresholdParams) -> dict[int, str]:
    """The ``value -> name`` label map of a mask produced with ``params``."""
    return {LABEL_VALUES[c]: c for c in COLOUR_ORDER if c in params.colours}


def colour_planes(image: np.ndarray, space: str, want_hist: tuple[bool, bool, bool] = (True, True, True)):
    """The three 8-bit planes of ``space`` and their histograms (fused pass).

    Parameters
    ----------
    image : (H, W, 3) uint8, BGR.
    space : ``"ycbcr"`` -> planes (Y, Cr, Cb) exactly as ``cv2.COLOR_BGR2YCrCb``;
        ``"cmyk"`` -> planes (C, M, Y) = 255 - (R, G, B).
    want_hist : which planes' histograms to fill (YCbCr's Y histogram is never computed).

    Returns
    -------
    planes : (3, H, W) uint8.
    hist : (3, 256) int32 (zero rows where not wanted).
    """
    bgr = _check_bgr(image)
    planes = np.empty((3,) + bgr.shape[:2], np.uint8)
    hist = np.zeros((3, 256), np.int32)
    if space == "ycbcr":
        _ycrcb_hist(bgr, planes, hist, bool(want_hist[1]), bool(want_hist[2]))
    elif space == "cmyk":
        _cmy_hist(bgr, planes, hist, np.array(want_hist, np.bool_))
    else:
        raise ValueError(f"colour_planes: space {space!r} has no 8-bit planes; expected 'ycbcr' or 'cmyk'")
    return planes, hist


def _check_bgr(image: np.ndarray) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != _UINT8:
        raise ValueError(f"colour threshold needs an (H, W, 3) uint8 BGR image, got {arr.dtype} {arr.shape}")
    return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)


_UINT8 = np.dtype(np.uint8)


def threshold_image(image: np.ndarray, params: ThresholdParams | None = None, **overrides) -> np.ndarray:
    """Label the colours of ``params.colours`` in a BGR image (Tsalatsanis 2007, Eq. 1-3, 19-22).

    Parameters
    ----------
    image : (H, W, 3) uint8, BGR.
    params : threshold parameters (defaults: YCbCr, yellow only, the paper's bounds).
    **overrides : fields of :class:`ThresholdParams` replacing those of ``params``.

    Returns
    -------
    mask : (H, W) uint8 label image: red 255, green 200, blue 150, yellow 100, background 0.
        A colour whose adaptive threshold T cannot be found (no histogram bin above ``h``, or T
        in the neutral band) labels nothing, so an image without the object gives an empty mask.

    Notes
    -----
    YCbCr (Eq. 1-3, spec atrv.md §YCbCr): ``T4 = min{t : H_Cb(t) > h}``; yellow where
    ``T4 - tol*T4 < Cb < T4 + tol*T4``; T1/T2 the highest-intensity peaks of Cr/Cb lowered by
    ``tol*T``, T3 the lowest-intensity Cr peak raised by ``tol*T3``. CMYK (Eq. 21-22): T1, T2, T3
    the highest-intensity peaks of Y, C, M minus ``tol*T``; labels, not the original values of
    Eq. 21, are written. HSI (Eq. 19-20): fixed bounds, hue wrapping through 0 deg for red.
    """
    p = params or ThresholdParams()
    if overrides:
        p = ThresholdParams(**{**p.model_dump(), **overrides})
    bgr = _check_bgr(image)
    if p.space == "ycbcr" and p.colours == ("yellow",):  # the default, per frame: the short path
        return _yellow_ycbcr(bgr, p)
    out = np.empty(bgr.shape[:2], np.uint8)
    if p.space == "hsi":
        h_lo, h_hi, s_lo, s_hi, vals = _hsi_bounds(p)
        _hsi_label(bgr, h_lo, h_hi, s_lo, s_hi, vals, out)
        return out
    want = set(p.colours)  # colours never repeat (ThresholdParams): yellow alone took the short path
    if p.space == "ycbcr":
        want_hist = (False, bool(want & {"red", "blue"}), bool(want & {"blue", "yellow"}))
        planes, hist = colour_planes(bgr, "ycbcr", want_hist)
        rules = _ycbcr_rules(hist, p, planes)
    else:
        want_hist = (bool(want & {"blue"}), bool(want & {"red"}), bool(want & {"green", "yellow"}))
        planes, hist = colour_planes(bgr, "cmyk", want_hist)
        rules = _cmyk_rules(hist, p)
    rules.sort(key=lambda r: COLOUR_ORDER.index(r[0]))
    if not rules:
        out[:] = 0
        return out
    chans = np.array([[r[1], r[4]] for r in rules], np.int64)
    lo = np.array([[r[2], r[5]] for r in rules], np.int32)
    hi = np.array([[r[3], r[6]] for r in rules], np.int32)
    vals = np.array([LABEL_VALUES[r[0]] for r in rules], np.uint8)
    _label_ranges(planes, chans, lo, hi, vals, out)
    return out


def _yellow_ycbcr(bgr: np.ndarray, p: ThresholdParams) -> np.ndarray:
    """Eq. 1-2 for the single-colour (yellow) case: only Cb is computed, into the mask returned.

    With a neutral band, a T at or above ``128 - band`` is rejected anyway, so only the bins
    below it are counted; T and the band are then those :func:`_ycbcr_rules` gives on the full
    histogram (its bins below the limit are exact, and none of them exceeds ``h`` exactly when
    the full T lies at or above the limit, where the band check rejects it). One kernel call
    (:func:`_yellow_mask`) does T, the hue check and the band.
    """
    band = p.neutral_band
    return _yellow_mask(bgr, 256 if band is None else 128 - band, p.h, p.yellow_hue_check, p.tolerance, YELLOW)[0]


def warmup() -> None:
    """Compile (or load from cache) every kernel of this module on a tiny image."""
    img = np.zeros((4, 4, 3), np.uint8)
    img[1:3, 1:3] = (20, 220, 230)  # a yellow patch, so the yellow-only fast path labels something
    for space in ("ycbcr", "hsi", "cmyk"):
        threshold_image(img, space=space, colours=COLOUR_ORDER, h=0, neutral_band=None)
        threshold_image(img, space=space, h=0)  # the default single-colour (yellow) path
    wide = np.zeros((4, 8, 3), np.uint8)  # widths divisible by 8 take the in-place yellow band
    wide[1:3, 2:6] = (20, 220, 230)
    threshold_image(wide, h=0)


# --- plugins --------------------------------------------------------------------------------
class Threshold(Plugin):
    """Colour threshold of one image -> label mask (Tsalatsanis 2007, Eq. 1-3, 19-22)."""

    Params = ThresholdParams

    image = Input(Image, policy="fifo", depth=1, encodings=("bgr8",), description="(H, W, 3) uint8 BGR camera image; the newest: frames that arrive while this stage is busy replace each other instead of queueing")
    mask = Output(Mask, description="label image: red 255, green 200, blue 150, yellow 100")

    def process(self, image: Image) -> dict[str, Mask]:
        data = threshold_image(image.data, self.params)
        return {"mask": Mask(header=image.header, data=data, labels=labels_for(self.params))}


class ThresholdStereo(Plugin):
    """Colour threshold of both images of a stereo pair, each with its own histogram thresholds."""

    Params = ThresholdParams

    stereo = Input(StereoPair, policy="fifo", depth=1, encodings=("bgr8",), description="left/right (H, W, 3) uint8 BGR images; the newest: pairs that arrive while this stage is busy replace each other instead of queueing")
    masks = Output(StereoMasks, description="left/right label images")

    def process(self, stereo: StereoPair) -> dict[str, StereoMasks]:
        labels = labels_for(self.params)
        left = Mask(header=stereo.left.header, data=threshold_image(stereo.left.data, self.params), labels=labels)
        right = Mask(header=stereo.right.header, data=threshold_image(stereo.right.data, self.params), labels=labels)
        return {"masks": StereoMasks(header=stereo.header, left=left, right=right)}
