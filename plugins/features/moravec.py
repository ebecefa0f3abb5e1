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
four are declared), so left and right images number their regions alike. Alternatively the
``top_k`` global maxima with greedy non-max suppression (``region = -1``).

Examples
--------
>>> import numpy as np
>>> m = np.zeros((30, 30), np.uint8); m[10:20, 8:22] = 255
>>> pts, scores, region = interest_points(m)
>>> region.tolist(), pts.astype(int).tolist()
([0, 1, 2, 3], [[9, 11], [19, 11], [9, 17], [19, 17]])
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from nav_core.plugin import Input, Output, Plugin, PluginParams
from schemas.messages import Image, InterestPoints, Mask, StereoInterestPoints, StereoMasks, StereoPair

MARGIN = 3  # window radius 2 + shift 1: pixels nearer the border have no full Eq. 4 window


@njit(cache=True)
def _moravec(f, out):
    """Eq. 4-5 on a uint8 image: ``out[v, u] = min_k sum_{5x5} D_k`` (int32), 0 within 3 px of the border.

    Running column sums over a 5-row ring of squared differences, then a horizontal 5-box from
    slice views (loops start at 0 so LLVM vectorises them).
    """
    h, w = f.shape
    for i in range(h):
        o = out[i]
        for j in range(w):
            o[j] = 0
    if h < 7 or w < 7:
        return
    wd = w - 1
    ring = np.zeros((4, 5, wd), np.int32)
    cs = np.zeros((4, wd), np.int32)
    cs1 = cs[0]
    cs2 = cs[1]
    cs3 = cs[2]
    cs4 = cs[3]
    n = w - 6
    for r in range(1, h - 1):
        slot = r % 5
        g1 = ring[0, slot]
        g2 = ring[1, slot]
        g3 = ring[2, slot]
        g4 = ring[3, slot]
        c = f[r]
        dn = f[r + 1]
        up = f[r - 1]
        c1 = c[1:]
        dn1 = dn[1:]
        up1 = up[1:]
        for u in range(wd):
            x = np.int32(c[u])
            d1 = x - np.int32(dn[u])
            d2 = x - np.int32(c1[u])
            d3 = x - np.int32(dn1[u])
            d4 = x - np.int32(up1[u])
            e1 = d1 * d1
            e2 = d2 * d2
            e3 = d3 * d3
            e4 = d4 * d4
            cs1[u] += e1 - g1[u]
            cs2[u] += e2 - g2[u]
            cs3[u] += e3 - g3[u]
            cs4[u] += e4 - g4[u]
            g1[u] = e1
            g2[u] = e2
            g3[u] = e3
            g4[u] = e4
        v = r - 2
        if v >= 3 and v <= h - 4:
            o = out[v, 3:]
            a1 = cs1[1:]
            b1 = cs1[2:]
            m1 = cs1[3:]
            p1 = cs1[4:]
            q1 = cs1[5:]
            a2 = cs2[1:]
            b2 = cs2[2:]
            m2 = cs2[3:]
            p2 = cs2[4:]
            q2 = cs2[5:]
            a3 = cs3[1:]
            b3 = cs3[2:]
            m3 = cs3[3:]
            p3 = cs3[4:]
            q3 = cs3[5:]
            a4 = cs4[1:]
            b4 = cs4[2:]
            m4 = cs4[3:]
            p4 = cs4[4:]
            q4 = cs4[5:]
            for t in range(n):
                s1 = a1[t] + b1[t] + m1[t] + p1[t] + q1[t]
                s2 = a2[t] + b2[t] + m2[t] + p2[t] + q2[t]
                s3 = a3[t] + b3[t] + m3[t] + p3[t] + q3[t]
                s4 = a4[t] + b4[t] + m4[t] + p4[t] + q4[t]
                o[t] = min(min(s1, s2), min(s3, s4))


@njit(cache=True)
def _label_bboxes(mask, per_label, boxes):
    """Bounding boxes ``boxes[L] = (u0, v0, u1, v1)`` (inclusive) of each label L (or all as 1)."""
    h, w = mask.shape
    for i in range(h):
        row = mask[i]
        for j in range(w):
            lab = np.int64(row[j])
            if lab == 0:
                continue
            if not per_label:
                lab = 1
            if boxes[lab, 0] < 0:
                boxes[lab, 0] = j
                boxes[lab, 1] = i
                boxes[lab, 2] = j
                boxes[lab, 3] = i
            else:
                if j < boxes[lab, 0]:
                    boxes[lab, 0] = j
                if j > boxes[lab, 2]:
                    boxes[lab, 2] = j
                boxes[lab, 3] = i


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

    Returns
    -------
    points : (N, 2) float32 pixel coordinates (u, v).
    scores : (N,) float32 interest values.
    region : (N,) int32 region index (``-1`` in top_k mode).
    """
    m = _as_u8(mask, "mask")
    f = m if image is None else grey_masked(image, m)
    interest = moravec(f)
    h, w = m.shape
    pts: list[tuple[int, int]] = []
    scores: list[int] = []
    regions: list[int] = []
    if mode == "top_k":
        flat = interest.ravel()
        cand = np.flatnonzero(flat > min_score)
        order = cand[np.argsort(-flat[cand], kind="stable")]
        picked = np.empty(max(top_k, 1), np.int64)
        n = _nms_pick(order, w, top_k, nms_radius, picked)
        for idx in picked[:n]:
            pts.append((int(idx % w), int(idx // w)))
            scores.append(int(flat[idx]))
            regions.append(-1)
    elif mode == "regions":
        boxes = np.full((256, 4), -1, np.int64)
        _label_bboxes(m, per_label, boxes)
        present = [int(v) for v in np.flatnonzero(boxes[:, 0] >= 0)]
        if per_label:
            ranks = sorted(set(label_values or []) | set(present), reverse=True)
        else:
            ranks = [1]
        for lab in present:
            rank = ranks.index(lab)
            u0, v0, u1, v1 = (int(x) for x in boxes[lab])
            um, vm = (u0 + u1) // 2, (v0 + v1) // 2
            us = ((max(u0 - bbox_margin, 0), um + 1), (um + 1, min(u1 + bbox_margin, w - 1) + 1))
            vs = ((max(v0 - bbox_margin, 0), vm + 1), (vm + 1, min(v1 + bbox_margin, h - 1) + 1))
            for q in range(4):
                (ua, ub), (va, vb) = us[q % 2], vs[q // 2]
                if ub <= ua or vb <= va:
                    continue
                block = interest[va:vb, ua:ub]
                k = int(np.argmax(block))
                best = int(block.flat[k])
                if best > min_score:
                    pts.append((ua + k % (ub - ua), va + k // (ub - ua)))
                    scores.append(best)
                    regions.append(4 * rank + q)
        order = np.argsort(regions, kind="stable")
        pts = [pts[i] for i in order]
        scores = [scores[i] for i in order]
        regions = [regions[i] for i in order]
    else:
        raise ValueError(f"moravec: mode {mode!r} unknown; expected 'regions' or 'top_k'")
    return (np.array(pts, np.float32).reshape(-1, 2), np.array(scores, np.float32),
            np.array(regions, np.int32))


def warmup() -> None:
    """Compile (or load from cache) every kernel of this module on a tiny mask."""
    m = np.zeros((9, 9), np.uint8)
    m[3:6, 3:6] = 255
    interest_points(m)
    interest_points(m, mode="top_k")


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


def _points(mask: Mask, image: Image | None, p: MoravecParams) -> InterestPoints:
    if p.on == "grey" and image is None:
        raise ValueError("features.moravec: on='grey' needs the 'image' input wired")
    pts, scores, region = interest_points(
        mask.data, image.data if p.on == "grey" else None, mode=p.mode, per_label=p.per_label,
        label_values=list(mask.labels), bbox_margin=p.bbox_margin, top_k=p.top_k,
        nms_radius=p.nms_radius, min_score=p.min_score,
    )
    return InterestPoints(header=mask.header, points=pts, scores=scores, region=region)


class Moravec(Plugin):
    """Moravec interest points of a filtered mask (Tsalatsanis 2007, Eq. 4-5)."""

    Params = MoravecParams

    mask = Input(Mask, description="filtered label image")
    image = Input(Image, required=False, description="camera image, only for on='grey'")
    points = Output(InterestPoints, description="(u, v) px, interest values, region indices")

    def process(self, mask: Mask, image: Image | None = None) -> dict[str, InterestPoints]:
        return {"points": _points(mask, image, self.params)}


class MoravecStereo(Plugin):
    """Moravec interest points of both filtered masks of a stereo pair."""

    Params = MoravecParams

    masks = Input(StereoMasks, description="left/right filtered label images")
    stereo = Input(StereoPair, required=False, description="camera images, only for on='grey'")
    points = Output(StereoInterestPoints, description="left/right interest points")

    def process(self, masks: StereoMasks, stereo: StereoPair | None = None) -> dict[str, StereoInterestPoints]:
        p = self.params
        left = _points(masks.left, stereo.left if stereo is not None else None, p)
        right = _points(masks.right, stereo.right if stereo is not None else None, p)
        return {"points": StereoInterestPoints(header=masks.header, left=left, right=right)}
