"""5x5 Gauss filter of a thresholded mask, then re-binarisation (Tsalatsanis 2007, §3.5).

The filter removes isolated background pixels that passed the colour threshold (spec atrv.md
§Filter and interest points). The blur is bit-exact with
``cv2.GaussianBlur(src, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101)`` on uint8: the separable
kernel ``[1, 4, 6, 4, 1] / 16`` in fixed point, ``(sum + 128) >> 8``.

Multi-colour masks (**interpretation**, spec atrv.md): each label L is filtered on its own binary
mask ``(mask == L) * 255`` and re-binarised to L where the blur is ``>= threshold``; where two
labels survive on one pixel, the higher label value (earlier in Eq. 3's case order) wins.

Examples
--------
>>> import numpy as np
>>> m = np.zeros((20, 20), np.uint8); m[5:15, 5:15] = 100; m[1, 18] = 100   # object + speck
>>> out = gauss_filter_mask(m)
>>> int(out[10, 10]), int(out[1, 18])
(100, 0)
"""

from __future__ import annotations

import functools

import numpy as np
from nav_core.jit import njit
from pydantic import Field

from nav_core.plugin import Input, Output, Plugin, PluginParams
from schemas.messages import Mask, StereoMasks


@functools.lru_cache(maxsize=64)
def _reflect101_cached(n: int, pad: int) -> np.ndarray:
    arr = reflect101_index(n, pad)
    arr.setflags(write=False)
    return arr


def reflect101_index(n: int, pad: int) -> np.ndarray:
    """Source index of positions ``-pad .. n-1+pad`` under OpenCV's BORDER_REFLECT_101.

    Returns
    -------
    (n + 2*pad,) int64, matching ``cv2.borderInterpolate(p, n, cv2.BORDER_REFLECT_101)``.
    """
    out = np.empty(n + 2 * pad, np.int64)
    for k, p in enumerate(range(-pad, n + pad)):
        if n == 1:
            out[k] = 0
            continue
        while p < 0 or p >= n:
            p = -p if p < 0 else 2 * n - 2 - p
        out[k] = p
    return out


@njit(cache=True)
def _vsum_row(r0, r1, r2, r3, r4, t):
    """t = r0 + 4 r1 + 6 r2 + 4 r3 + r4 (uint8 rows -> uint16, exact: <= 16 * 255).

    Each operation is cast back to uint16: numba widens to int64 otherwise (quarter SIMD width).
    """
    u4 = np.uint16(4)
    u6 = np.uint16(6)
    for j in range(t.shape[0]):
        t[j] = np.uint16(np.uint16(np.uint16(r0[j]) + np.uint16(r4[j]))
                         + np.uint16(u4 * np.uint16(np.uint16(r1[j]) + np.uint16(r3[j])))
                         + np.uint16(u6 * np.uint16(r2[j])))


@njit(cache=True)
def _vcount_row(r0, r1, r2, r3, r4, lab, t):
    """t = the [1,4,6,4,1] weighted count of ``== lab`` in the five rows (0..16, uint16)."""
    u4 = np.uint16(4)
    u6 = np.uint16(6)
    for j in range(t.shape[0]):
        t[j] = np.uint16(np.uint16(np.uint16(r0[j] == lab) + np.uint16(r4[j] == lab))
                         + np.uint16(u4 * np.uint16(np.uint16(r1[j] == lab) + np.uint16(r3[j] == lab)))
                         + np.uint16(u6 * np.uint16(r2[j] == lab)))


@njit(cache=True)
def _reflect_ends(tmp, cols, w):
    """Fill the two reflected entries at each end of the row buffer ``tmp`` (w + 4)."""
    tmp[0] = tmp[cols[0] + 2]
    tmp[1] = tmp[cols[1] + 2]
    tmp[w + 2] = tmp[cols[w + 2] + 2]
    tmp[w + 3] = tmp[cols[w + 3] + 2]


@njit(cache=True)
def _gauss5(src, rows, cols, dst):
    """5x5 [1,4,6,4,1]/16 Gauss of ``src`` in OpenCV's 8-bit fixed point: ``(sum + 128) >> 8``.

    ``rows`` / ``cols`` are the REFLECT_101 source indices of positions ``-2 .. n+1``. uint16
    throughout, exact (a full sum is <= 256 * 255 = 65280, + 128 still fits). Borders only touch
    the four reflected entries of the row buffer; the horizontal loop runs from 0 over shifted
    views, branch-free.
    """
    h, w = src.shape
    tmp = np.empty(w + 4, np.uint16)
    u4 = np.uint16(4)
    u6 = np.uint16(6)
    for i in range(h):
        _vsum_row(src[rows[i]], src[rows[i + 1]], src[rows[i + 2]], src[rows[i + 3]], src[rows[i + 4]],
                  tmp[2:w + 2])
        _reflect_ends(tmp, cols, w)
        a0 = tmp[0:]
        a1 = tmp[1:]
        a2 = tmp[2:]
        a3 = tmp[3:]
        a4 = tmp[4:]
        o = dst[i]
        for j in range(w):
            s = np.uint16(np.uint16(np.uint16(a0[j] + a4[j]) + np.uint16(u4 * np.uint16(a1[j] + a3[j])))
                          + np.uint16(u6 * a2[j]))
            o[j] = np.uint8(np.uint16(s + np.uint16(128)) >> np.uint16(8))


@njit(cache=True)
def _gauss5_label(src, rows, cols, dst, label, threshold, out_value, only_empty):
    """Blur of ``(src == label) * 255`` as :func:`_gauss5`, then ``dst = out_value`` where the blur
    is ``>= threshold`` (and, with ``only_empty``, where ``dst`` is still 0); other pixels untouched.

    The weighted count n (0..256) is blurred instead of the 0/255 mask: the blur is then
    ``(255 n + 128) >> 8``, exact in uint16. Kept apart from :func:`_gauss5`: one kernel with both
    branches ran 2x slower.
    """
    h, w = src.shape
    tmp = np.empty(w + 4, np.uint16)
    u4 = np.uint16(4)
    u6 = np.uint16(6)
    lab = np.uint8(label)
    ov = np.uint8(out_value)
    thr = np.uint16(threshold)
    for i in range(h):
        _vcount_row(src[rows[i]], src[rows[i + 1]], src[rows[i + 2]], src[rows[i + 3]], src[rows[i + 4]], lab,
                    tmp[2:w + 2])
        _reflect_ends(tmp, cols, w)
        a0 = tmp[0:]
        a1 = tmp[1:]
        a2 = tmp[2:]
        a3 = tmp[3:]
        a4 = tmp[4:]
        o = dst[i]
        for j in range(w):
            n = np.uint16(np.uint16(np.uint16(a0[j] + a4[j]) + np.uint16(u4 * np.uint16(a1[j] + a3[j])))
                          + np.uint16(u6 * a2[j]))
            blur = np.uint16(np.uint16(np.uint16(np.uint16(255) * n) + np.uint16(128)) >> np.uint16(8))
            cur = o[j]
            keep = blur >= thr
            if only_empty:
                keep = keep & (cur == np.uint8(0))
            o[j] = ov if keep else cur  # a select, not a conditional store: vectorises


@njit(cache=True)
def _present_labels(src, flags):
    """flags[v] = 1 for every value v in src (one pass; np.unique sorts and costs ~10x more)."""
    h, w = src.shape
    for y in range(h):
        row = src[y]
        for x in range(w):
            flags[row[x]] = 1


def _check_mask(mask: np.ndarray) -> np.ndarray:
    arr = np.asarray(mask)
    if arr.ndim != 2 or arr.dtype != np.uint8 or arr.size == 0:
        raise ValueError(f"gauss filter needs a non-empty (H, W) uint8 mask, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr)


def gauss5(image: np.ndarray) -> np.ndarray:
    """The 5x5 Gauss blur of a uint8 image, bit-exact with OpenCV's.

    Parameters
    ----------
    image : (H, W) uint8.

    Returns
    -------
    (H, W) uint8 equal to ``cv2.GaussianBlur(image, (5, 5), 0, borderType=cv2.BORDER_REFLECT_101)``.
    """
    src = _check_mask(image)
    h, w = src.shape
    dst = np.empty_like(src)
    _gauss5(src, _reflect101_cached(h, 2), _reflect101_cached(w, 2), dst)
    return dst


def gauss_filter_mask(mask: np.ndarray, threshold: int = 128, labels: list[int] | None = None) -> np.ndarray:
    """Gauss-filter each label's binary mask and re-binarise (Tsalatsanis 2007, §3.5).

    Parameters
    ----------
    mask : (H, W) uint8 label image, 0 = background.
    threshold : a pixel keeps label L where ``GaussianBlur((mask == L) * 255) >= threshold``
        (0-255; 128 keeps pixels whose weighted 5x5 neighbourhood is at least half L).
    labels : label values to filter (default: every non-zero value present). Higher values win
        where two labels survive on one pixel.

    Returns
    -------
    (H, W) uint8 filtered label image (labels not listed become 0).
    """
    src = _check_mask(mask)
    h, w = src.shape
    if labels is None:
        flags = np.zeros(256, np.uint8)
        _present_labels(src, flags)
        labels = [int(v) for v in np.flatnonzero(flags[1:]) + 1]
    out = np.zeros_like(src)
    rows, cols = _reflect101_cached(h, 2), _reflect101_cached(w, 2)
    for lab in sorted(set(int(v) for v in labels), reverse=True):
        if not 1 <= lab <= 255:
            raise ValueError(f"gauss filter: label {lab} is not in 1..255")
        _gauss5_label(src, rows, cols, out, lab, int(threshold), lab, True)
    return out


def warmup() -> None:
    """Compile (or load from cache) this module's kernel on a tiny mask."""
    m = np.zeros((5, 5), np.uint8)
    m[2, 2] = 255
    gauss5(m)
    gauss_filter_mask(m)


def _declared(mask: Mask) -> list[int] | None:
    """The mask's declared label values (None: find the values present)."""
    return [int(v) for v in mask.labels if 1 <= int(v) <= 255] or None


class GaussParams(PluginParams):
    """Parameters of the 5x5 Gauss filter (Tsalatsanis 2007, §3.5)."""

    threshold: int = Field(
        128, ge=1, le=255,
        description="re-binarisation level on the 0-255 blur of each label's binary mask; the paper gives "
        "none, 128 = majority of the weighted 5x5 neighbourhood",
    )


class Gauss(Plugin):
    """5x5 Gauss filter and re-binarisation of a label mask."""

    Params = GaussParams

    mask = Input(Mask, description="thresholded label image")
    filtered = Output(Mask, description="filtered label image, same labels")

    def process(self, mask: Mask) -> dict[str, Mask]:
        data = gauss_filter_mask(mask.data, self.params.threshold, _declared(mask))
        return {"filtered": Mask(header=mask.header, data=data, labels=mask.labels)}


class GaussStereo(Plugin):
    """5x5 Gauss filter and re-binarisation of both masks of a stereo pair."""

    Params = GaussParams

    masks = Input(StereoMasks, description="left/right thresholded label images")
    filtered = Output(StereoMasks, description="left/right filtered label images")

    def process(self, masks: StereoMasks) -> dict[str, StereoMasks]:
        t = self.params.threshold
        left = Mask(header=masks.left.header, data=gauss_filter_mask(masks.left.data, t, _declared(masks.left)),
                    labels=masks.left.labels)
        right = Mask(header=masks.right.header, data=gauss_filter_mask(masks.right.data, t, _declared(masks.right)),
                     labels=masks.right.labels)
        return {"filtered": StereoMasks(header=masks.header, left=left, right=right)}
