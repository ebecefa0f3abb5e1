"""Moravec interest operator and per-region interest points (Tsalatsanis 2007, Eq. 4-5).

For every pixel p and the 5x5 window S centred on it (spec atrv.md §Filter and interest points)::

    I1 = sum_S (f(x, y) - f(x, y+1))^2       I2 = sum_S (f(x, y) - f(x+1, y))^2
    I3 = sum_S (f(x, y) - f(x+1, y+1))^2     I4 = sum_S (f(x, y) - f(x+1, y-1))^2
    I(p) = min(I1, I2, I3, I4)                                                  (Eq. 5)

with x the column u and y the row v, so the four shifts are down, right, down-right and
up-right. A straight vertical or horizontal edge scores 0 (one shift runs along it); a corner
scores > 0. This is *not* ``skimage.feature.corner_moravec`` (which tests only diagonal shifts).
Pixels closer than 3 px to the image border (window radius 2 plus the shift) get 0.

Interest points (**interpretation**, spec atrv.md §Correspondence): the bounding box of each
object (each label of the mask, or all non-zero pixels) is split into 2x2 quadrants; each
quadrant's point is its pixel of maximum interest. ``region = 4 * label_rank + quadrant`` with
quadrants 0 top-left, 1 top-right, 2 bottom-left, 3 bottom-right and ``label_rank`` the label's
index in the mask's label values sorted high to low (red 0, green 1, blue 2, yellow 3 when all
four are declared), so left and right images number their regions alike. Split at a column
between two objects side by side (``split_u``; ``features.moravec_stereo``'s ``split_objects``),
each side is an object of its own: ``region = 4 * (2 * label_rank + side) + quadrant``, side 0
left. Alternatively the ``top_k`` global maxima with greedy non-max suppression (``region = -1``).

Examples
--------
>>> import numpy as np
>>> m = np.zeros((30, 30), np.uint8); m[10:20, 8:22] = 255
>>> pts, scores, region = interest_points(m)
>>> region.tolist(), pts.astype(int).tolist()
([0, 1, 2, 3], [[9, 11], [19, 11], [9, 17], [19, 17]])
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from nav_core.jit import njit
from pydantic import Field

from nav_core.plugin import Input, Output, Plugin, PluginParams
from plugins.stereo.geometry import two_objects_gap
from schemas.messages import Image, InterestPoints, Mask, StereoInterestPoints, StereoMasks, StereoPair

MARGIN = 3  # window radius 2 + shift 1: pixels nearer the border have no full Eq. 4 window


@njit(cache=True)
def _vstep(f, r, c0, nc, cs, g):
    """Add row ``r`` of the four squared-difference images (cols ``c0 .. c0+nc-1``) to the column
    sums ``cs[k]`` and drop the row it replaces in the 5-row ring slot ``g`` (Eq. 4, int32)."""
    fa = f[r, c0:]
    fan = f[r + 1, c0:]
    fau = f[r - 1, c0:]
    for j in range(nc):
        xa = np.int32(fa[j])
        p = np.int32(xa - np.int32(fan[j]))  # I1: (x, y) - (x, y+1)
        e = np.int32(p * p)
        cs[0, j] = np.int32(cs[0, j] + np.int32(e - g[0, j]))
        g[0, j] = e
        p = np.int32(xa - np.int32(fa[j + 1]))  # I2: (x, y) - (x+1, y)
        e = np.int32(p * p)
        cs[1, j] = np.int32(cs[1, j] + np.int32(e - g[1, j]))
        g[1, j] = e
        p = np.int32(xa - np.int32(fan[j + 1]))  # I3: (x, y) - (x+1, y+1)
        e = np.int32(p * p)
        cs[2, j] = np.int32(cs[2, j] + np.int32(e - g[2, j]))
        g[2, j] = e
        p = np.int32(xa - np.int32(fau[j + 1]))  # I4: (x, y) - (x+1, y-1)
        e = np.int32(p * p)
        cs[3, j] = np.int32(cs[3, j] + np.int32(e - g[3, j]))
        g[3, j] = e


@njit(cache=True)
def _hstep(cs, o, n):
    """``o[t] = min_k sum_{i<5} cs[k, t+i]`` for t < n: the horizontal 5-box and Eq. 5's min."""
    for t in range(n):
        s1 = np.int32(np.int32(np.int32(cs[0, t] + cs[0, t + 1]) + np.int32(cs[0, t + 2] + cs[0, t + 3])) + cs[0, t + 4])
        s2 = np.int32(np.int32(np.int32(cs[1, t] + cs[1, t + 1]) + np.int32(cs[1, t + 2] + cs[1, t + 3])) + cs[1, t + 4])
        s3 = np.int32(np.int32(np.int32(cs[2, t] + cs[2, t + 1]) + np.int32(cs[2, t + 2] + cs[2, t + 3])) + cs[2, t + 4])
        s4 = np.int32(np.int32(np.int32(cs[3, t] + cs[3, t + 1]) + np.int32(cs[3, t + 2] + cs[3, t + 3])) + cs[3, t + 4])
        o[t] = min(min(s1, s2), min(s3, s4))


@njit(cache=True)
def _moravec_rect(f, va, vb, ua, ub, out, ov, ou):
    """Eq. 4-5 for rows ``va <= v < vb`` and cols ``ua <= u < ub`` into ``out[v - ov, u - ou]``.

    Needs ``3 <= va``, ``vb <= h - 3``, ``3 <= ua``, ``ub <= w - 3`` (full windows only). Column
    sums of the four squared-difference images run down the rows over a 5-row ring (one 2-D
    array, so LLVM sees one base pointer and vectorises), then a horizontal 5-box per row; all
    loops start at 0 over slice views, arithmetic in int32.
    """
    nc = ub - ua + 4
    c0 = ua - 2
    n = ub - ua
    cs = np.zeros((4, nc), np.int32)
    ring = np.zeros((5, 4, nc), np.int32)
    for r in range(va - 2, vb + 2):
        _vstep(f, r, c0, nc, cs, ring[(r - va + 2) % 5])
        if r >= va + 2:
            _hstep(cs, out[r - 2 - ov, ua - ou:], n)


@njit(cache=True)
def _moravec(f, out):
    """Eq. 4-5 on a uint8 image: ``out[v, u] = min_k sum_{5x5} D_k`` (int32), 0 within 3 px of the border."""
    h, w = f.shape
    if h < 7 or w < 7:
        for i in range(h):
            o = out[i]
            for j in range(w):
                o[j] = 0
        return
    for i in range(3):
        o = out[i]
        p = out[h - 1 - i]
        for j in range(w):
            o[j] = 0
            p[j] = 0
    for i in range(3, h - 3):
        o = out[i]
        for j in range(3):
            o[j] = 0
            o[w - 1 - j] = 0
    _moravec_rect(f, 3, h - 3, 3, w - 3, out, 0, 0)


@njit(cache=True)
def _label_bboxes(mask, per_label, boxes):
    """Bounding boxes ``boxes[L] = (u0, v0, u1, v1)`` (inclusive) of each label L (or all as 1).

    ``boxes`` starts at -1. One vectorised pass gives the union box (row and column ORs) and the
    smallest and largest label; with one label that is its box, else labels are told apart by a
    run-length scan inside the union box (one update per run, not per pixel).
    """
    h, w = mask.shape
    colany = np.zeros(w, np.uint8)
    v0 = -1
    v1 = -1
    gmax = np.uint8(0)
    gmin = np.uint8(255)  # smallest non-zero label
    for i in range(h):
        row = mask[i]
        mx = np.uint8(0)
        mn = np.uint8(255)
        for j in range(w):
            x = row[j]
            colany[j] = np.uint8(colany[j] | x)
            mx = max(mx, x)
            mn = min(mn, x if x != 0 else np.uint8(255))
        if mx != 0:
            if v0 < 0:
                v0 = i
            v1 = i
            gmax = max(gmax, mx)
            gmin = min(gmin, mn)
    if v0 < 0:
        return
    u0 = 0
    while colany[u0] == 0:
        u0 += 1
    u1 = w - 1
    while colany[u1] == 0:
        u1 -= 1
    if not per_label or gmax == gmin:  # one object: the union box
        lab = 1 if not per_label else np.int64(gmax)
        boxes[lab, 0] = u0
        boxes[lab, 1] = v0
        boxes[lab, 2] = u1
        boxes[lab, 3] = v1
        return
    for i in range(v0, v1 + 1):
        row = mask[i]
        prev = 0
        for j in range(u0, u1 + 1):
            lab = np.int64(row[j])
            if lab != prev:
                if prev != 0 and j - 1 > boxes[prev, 2]:
                    boxes[prev, 2] = j - 1
                if lab != 0:
                    if boxes[lab, 0] < 0:
                        boxes[lab, 0] = j
                        boxes[lab, 1] = i
                        boxes[lab, 2] = j
                    elif j < boxes[lab, 0]:
                        boxes[lab, 0] = j
                    boxes[lab, 3] = i
                prev = lab
        if prev != 0 and u1 > boxes[prev, 2]:
            boxes[prev, 2] = u1


@njit(cache=True)
def _region_points(mask, f, per_label, declared, extra, margin, min_score):
    """Quadrant maxima of each object's bounding box (+ margin), Moravec computed on that box only.

    ``declared[L]`` flags the declared label values (``extra``: how many declared values exceed
    255). Labels are visited high to low, quadrants 0..3, so the output is sorted by
    ``region = 4 * rank + quadrant``. Each quadrant's point is the first (row-major) pixel of
    its maximum, as ``np.argmax`` on the interest image would give; pixels within 3 px of the
    border count as 0.
    """
    h, w = mask.shape
    boxes = np.full((256, 4), -1, np.int64)
    _label_bboxes(mask, per_label, boxes)
    pts = np.empty((1024, 2), np.float32)
    scores = np.empty(1024, np.float32)
    region = np.empty(1024, np.int32)
    n = 0
    rank = extra
    for lab in range(255, 0, -1):
        if boxes[lab, 0] < 0:
            if per_label and declared[lab]:
                rank += 1
            continue
        if not per_label:
            rank = 0
        bu0 = boxes[lab, 0]
        bv0 = boxes[lab, 1]
        bu1 = boxes[lab, 2]
        bv1 = boxes[lab, 3]
        um = (bu0 + bu1) // 2
        vm = (bv0 + bv1) // 2
        ra = max(bv0 - margin, 0)
        rb = min(bv1 + margin, h - 1) + 1
        ca = max(bu0 - margin, 0)
        cb = min(bu1 + margin, w - 1) + 1
        va = max(ra, 3)
        vb = min(rb, h - 3)
        ua = max(ca, 3)
        ub = min(cb, w - 3)
        roi = np.empty((max(vb - va, 0), max(ub - ua, 0)), np.int32)
        if va < vb and ua < ub:
            _moravec_rect(f, va, vb, ua, ub, roi, va, ua)
        for q in range(4):
            qa = ra if q < 2 else vm + 1
            qb = vm + 1 if q < 2 else rb
            pa = ca if q % 2 == 0 else um + 1
            pb = um + 1 if q % 2 == 0 else cb
            if qb <= qa or pb <= pa:
                continue
            best = 0
            bu = pa
            bv = qa
            ja = max(pa, ua) - ua
            jb = min(pb, ub) - ua
            for v in range(max(qa, va), min(qb, vb)):
                row = roi[v - va]
                mx = np.int32(0)
                for j in range(ja, jb):
                    mx = max(mx, row[j])
                if mx > best:
                    best = mx
                    for j in range(ja, jb):
                        if row[j] == mx:
                            bu = ua + j
                            break
                    bv = v
            if best > min_score:
                pts[n, 0] = bu
                pts[n, 1] = bv
                scores[n] = best
                region[n] = 4 * rank + q
                n += 1
        rank += 1
    return pts[:n].copy(), scores[:n].copy(), region[:n].copy()


@njit(cache=True)
def _nms_pick(order, width, k, radius, picked):
    """Greedy non-max suppression: the first ``k`` flat indices of ``order`` (score-descending)
    farther than ``radius`` (Chebyshev, px) from every earlier pick. Returns the count."""
    n = 0
    for idx in order:
        if n >= k:
            break
        v = idx // width
        u = idx - v * width
        ok = True
        for m in range(n):
            pv = picked[m] // width
            pu = picked[m] - pv * width
            if abs(pv - v) <= radius and abs(pu - u) <= radius:
                ok = False
                break
        if ok:
            picked[n] = idx
            n += 1
    return n


def _as_u8(image: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 2 or arr.dtype != np.uint8:
        raise ValueError(f"moravec: {what} must be (H, W) uint8, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr)


def moravec(image: np.ndarray) -> np.ndarray:
    """Moravec interest image (Tsalatsanis 2007, Eq. 4-5; spec atrv.md).

    Parameters
    ----------
    image : (H, W) uint8 (a filtered mask, or a grey image).

    Returns
    -------
    (H, W) int32 interest values ``min(I1, I2, I3, I4)`` (grey levels squared); 0 within 3 px of
    the border and for images smaller than 7x7.
    """
    f = _as_u8(image, "image")
    out = np.empty(f.shape, np.int32)
    _moravec(f, out)
    return out


def grey_masked(bgr: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``cv2.cvtColor(bgr, COLOR_BGR2GRAY)`` (or a grey image as is) where ``mask > 0``, else 0."""
    img = np.ascontiguousarray(bgr, dtype=np.uint8)
    if img.ndim == 2:
        grey = img
    else:
        import cv2  # lazy: heavy import, only needed for on='grey'

        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if grey.shape != mask.shape:
        raise ValueError(f"moravec: image {grey.shape} and mask {mask.shape} differ in size")
    return np.where(mask > 0, grey, np.uint8(0)).astype(np.uint8)


def interest_points(
    mask: np.ndarray,
    image: np.ndarray | None = None,
    mode: str = "regions",
    per_label: bool = True,
    label_values: list[int] | None = None,
    bbox_margin: int = 2,
    top_k: int = 16,
    nms_radius: int = 5,
    min_score: int = 0,
    split_u: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interest points of a (filtered) mask (Tsalatsanis 2007, §3.6, Eq. 4-5).

    Parameters
    ----------
    mask : (H, W) uint8 label image, 0 = background.
    image : optional (H, W, 3) BGR or (H, W) grey uint8; when given, Moravec runs on the grey
        image inside the mask instead of on the mask.
    mode : ``"regions"`` (2x2 quadrants of each object's bounding box) or ``"top_k"``.
    per_label : one object per label value (else all non-zero pixels form one object).
    label_values : the label values that define ``label_rank`` (default: those present); pass
        the mask's declared labels so left and right images number regions alike.
    bbox_margin : px added around each bounding box (the interest peaks of a corner lie on both
        sides of the object's edge).
    top_k, nms_radius : number of global maxima and their suppression radius (px, Chebyshev).
    min_score : points need an interest value above this.
    split_u : regions mode: a column between two objects side by side (e.g.
        :func:`plugins.stereo.geometry.gap_column`). Each object's pixels left of it (columns
        ``<= floor(split_u)``) and right of it are then two objects, each with its own 2x2
        quadrants: ``region = 4 * (2 * label_rank + side) + quadrant``, side 0 left, 1 right.
        Each side's interest values are computed with the other side's pixels blanked, so no
        window reaches across the split.

    Returns
    -------
    points : (N, 2) float32 pixel coordinates (u, v).
    scores : (N,) float32 interest values.
    region : (N,) int32 region index (``-1`` in top_k mode).
    """
    m = _as_u8(mask, "mask")
    f = m if image is None else grey_masked(image, m)
    if mode == "regions":
        declared, extra = _declared(label_values)
        args = (bool(per_label), declared, extra, int(bbox_margin), math.floor(min_score))
        if split_u is None:
            return _region_points(m, f, *args)
        if not (math.isfinite(split_u) and 0 <= split_u < m.shape[1] - 1):
            raise ValueError(f"moravec: split_u must be a column inside the image (0 .. {m.shape[1] - 1}), got {split_u!r}")
        return _split_region_points(m, f, int(math.floor(split_u)), args)
    if mode != "top_k":
        raise ValueError(f"moravec: mode {mode!r} unknown; expected 'regions' or 'top_k'")
    interest = moravec(f)
    w = m.shape[1]
    flat = interest.ravel()
    cand = np.flatnonzero(flat > min_score)
    order = cand[np.argsort(-flat[cand], kind="stable")]
    picked = np.empty(max(top_k, 1), np.int64)
    n = _nms_pick(order, w, top_k, nms_radius, picked)
    idx = picked[:n]
    pts = np.stack([idx % w, idx // w], axis=1).astype(np.float32).reshape(-1, 2)
    return pts, flat[idx].astype(np.float32), np.full(n, -1, np.int32)


def _split_region_points(m: np.ndarray, f: np.ndarray, split: int, args: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_region_points` on each side of column ``split`` (the other side blanked), regions
    renumbered ``4 * (2 * rank + side) + quadrant`` and merged in region order."""
    parts = []
    for side in (0, 1):
        ms, fs = m.copy(), f.copy()
        if side == 0:
            ms[:, split + 1:] = 0
            fs[:, split + 1:] = 0
        else:
            ms[:, :split + 1] = 0
            fs[:, :split + 1] = 0
        pts, scores, region = _region_points(ms, fs, *args)
        parts.append((pts, scores, 4 * (2 * (region // 4) + side) + region % 4))
    pts = np.concatenate([p[0] for p in parts]).reshape(-1, 2)
    scores = np.concatenate([p[1] for p in parts])
    region = np.concatenate([p[2] for p in parts]).astype(np.int32)
    order = np.argsort(region, kind="stable")
    return pts[order], scores[order], region[order]


_DECLARED: dict[tuple[int, ...], tuple[np.ndarray, int]] = {}


def _declared(label_values: list[int] | None) -> tuple[np.ndarray, int]:
    """(flags of the declared label values 1..255, count of declared values above 255), cached."""
    key = tuple(sorted({int(v) for v in label_values})) if label_values else ()
    hit = _DECLARED.get(key)
    if hit is None:
        flags = np.zeros(256, np.uint8)
        for v in key:
            if 0 < v <= 255:
                flags[v] = 1
        flags.setflags(write=False)
        hit = (flags, sum(1 for v in key if v > 255))
        if len(_DECLARED) < 64:
            _DECLARED[key] = hit
    return hit


def warmup() -> None:
    """Compile (or load from cache) every kernel of this module on a tiny mask."""
    m = np.zeros((9, 9), np.uint8)
    m[3:6, 3:6] = 255
    interest_points(m)
    interest_points(m, mode="top_k")
    interest_points(m, split_u=4.0)
    two_objects_gap(m)  # moravec_stereo's split decision


class MoravecParams(PluginParams):
    """Parameters of the interest-point stage (Tsalatsanis 2007, §3.6; spec atrv.md)."""

    mode: Literal["regions", "top_k"] = Field(
        "regions", description="regions: max of each 2x2 bounding-box quadrant (paper, interpretation); "
        "top_k: global maxima with non-max suppression",
    )
    on: Literal["mask", "grey"] = Field(
        "mask", description="compute Eq. 4-5 on the filtered mask (paper) or on the grey image inside the mask "
        "(needs the image input)",
    )
    per_label: bool = Field(True, description="one object per label value (else all non-zero pixels)")
    bbox_margin: int = Field(2, ge=0, description="px added around each bounding box (window radius)")
    top_k: int = Field(16, ge=1, description="points in top_k mode")
    nms_radius: int = Field(5, ge=0, description="non-max suppression radius in top_k mode (px, Chebyshev)")
    min_score: int = Field(0, ge=0, description="points need an interest value above this (grey levels^2)")


class MoravecStereoParams(MoravecParams):
    """:class:`MoravecParams` plus the split of two objects side by side (regions mode)."""

    split_objects: bool = Field(
        True, description="regions mode: when both masks hold exactly two objects side by side (split_gap_px "
        "object-free columns between them), give each its own 2x2 quadrants (4 points per obstacle) instead of splitting "
        "one box around both. Interpretation (the paper segments 'the area that contains the object of interest' "
        "and handles the two closest obstacles); false: one box around all pixels of a label"
    )
    split_gap_px: int = Field(
        3, ge=1, description="object-free columns between two objects for split_objects. The split travels "
        "with the points (split_u) through stereo.correspond to stereo.range, which gives one value per "
        "object at that column whatever its own split_gap_px"
    )


def _points(mask: Mask, image: Image | None, p: MoravecParams, split_u: float | None = None) -> InterestPoints:
    if p.on == "grey" and image is None:
        raise ValueError("features.moravec: on='grey' needs the 'image' input wired")
    pts, scores, region = interest_points(
        mask.data, image.data if p.on == "grey" else None, mode=p.mode, per_label=p.per_label,
        label_values=list(mask.labels), bbox_margin=p.bbox_margin, top_k=p.top_k,
        nms_radius=p.nms_radius, min_score=p.min_score, split_u=split_u,
    )
    return InterestPoints(header=mask.header, points=pts, scores=scores, region=region, split_u=split_u)


class Moravec(Plugin):
    """Moravec interest points of a filtered mask (Tsalatsanis 2007, Eq. 4-5)."""

    Params = MoravecParams

    mask = Input(Mask, description="filtered label image")
    image = Input(Image, required=False, description="camera image, only for on='grey'")
    points = Output(InterestPoints, description="(u, v) px, interest values, region indices")

    def process(self, mask: Mask, image: Image | None = None) -> dict[str, InterestPoints]:
        return {"points": _points(mask, image, self.params)}


class MoravecStereo(Plugin):
    """Moravec interest points of both filtered masks of a stereo pair.

    In regions mode, exactly two objects side by side in both masks (``split_objects``) get 4 points
    each, the quadrant maxima of each one's own bounding box, so each obstacle's pairs are its own
    corners whatever the two objects' heights and widths (one box split around both pairs the
    corners of different objects in some layouts). Three objects keep one box: the two images'
    widest gaps may then lie between different objects, and pairing by region would mix them. (Two
    of three objects that overlap in one camera's view are one blob there, and the images can then
    split between different objects: the paper's limit of "the two closest obstacles".)
    """

    Params = MoravecStereoParams

    masks = Input(StereoMasks, description="left/right filtered label images")
    stereo = Input(StereoPair, required=False, description="camera images, only for on='grey'")
    points = Output(StereoInterestPoints, description="left/right interest points")

    def process(self, masks: StereoMasks, stereo: StereoPair | None = None) -> dict[str, StereoInterestPoints]:
        p = self.params
        split_l = split_r = None
        if p.mode == "regions" and p.split_objects:
            split_l = two_objects_gap(masks.left.data, 0, p.split_gap_px)
            split_r = two_objects_gap(masks.right.data, 0, p.split_gap_px) if split_l is not None else None
            if split_r is None:
                split_l = None
        left = _points(masks.left, stereo.left if stereo is not None else None, p, split_l)
        right = _points(masks.right, stereo.right if stereo is not None else None, p, split_r)
        return {"points": StereoInterestPoints(header=masks.header, left=left, right=right)}
