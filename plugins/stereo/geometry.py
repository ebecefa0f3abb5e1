"""Pixel geometry and object regions shared by the ATRV stereo stages (one home for them).

The paper's centred abscissa ``x_p = u - (W - 1) / 2`` and pixel scale ``k = (2 / W) tan(HFOV / 2)``
(Tsalatsanis 2007, Eq. 7), the camera-tilt correction, the §3.8 combining rule, and the object
bounding box / 2x2 region maxima that the region correspondence and the monocular range pair up.
``stereo.correspond``, ``stereo.range`` and ``stereo.monocular`` import these from here.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from nav_core.jit import njit

#: number of regions of the region method (2x2 quadrants of the object's bounding box)
N_REGIONS = 4

def pixel_scale(hfov_rad: float, width: int) -> float:
    """``k = (2 / W) tan(hfov / 2)`` (rad-free, per px): Eq. 7 and 11-12's ``(2/320) tan 24.4``."""
    return 2.0 / float(width) * math.tan(0.5 * float(hfov_rad))


def centred(u: np.ndarray, width: int) -> np.ndarray:
    """The paper's centred abscissa ``x_p = u - (W - 1) / 2`` (px, right positive)."""
    return np.asarray(u, np.float64) - 0.5 * (width - 1)


def untilt_u(u: np.ndarray, v: np.ndarray, width: int, height: int, k: float, tilt_rad: float) -> np.ndarray:
    """The abscissa a level camera would see: ``x_p / (cos t - k y_p sin t)`` back in pixels.

    For a camera pitched down by ``tilt_rad`` the tangent of a ray's horizontal bearing is
    ``k x_p / (cos t - k y_p sin t)`` (``y_p = v - (H - 1) / 2``, down positive, square pixels);
    this returns ``u`` such that the paper's ``k x_p`` gives that tangent. Identity at ``t = 0``.
    """
    xp = centred(u, width)
    if not tilt_rad:
        return xp + 0.5 * (width - 1)
    den = math.cos(tilt_rad) - k * centred(v, height) * math.sin(tilt_rad)
    return xp / den + 0.5 * (width - 1)


def combine(
    z: np.ndarray, y: np.ndarray, u: np.ndarray, mode: Literal["single", "edges", "auto"] = "single",
    split_u: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's combining rule for the region measurements (§3.8).

    "In case of two obstacles or one obstacle located at an angle, the distance has two values,
    the average of the measurements which correspond to the same vertical edge"; one obstacle:
    drop the smallest and the largest, average the rest.

    Parameters
    ----------
    z, y : (N,) float
        Valid depths (m) and lateral offsets (m).
    u : (N,) float
        Image abscissa (px) of each measurement, to tell the left vertical edge from the right.
    mode : ``"single"``, ``"edges"`` or ``"auto"``
    split_u : float or None
        The column between two objects side by side (:func:`gap_column`, in the same image as
        ``u``): ``edges`` splits there (else at the middle of the measurements' span), and
        ``auto`` is ``edges`` when it is given, ``single`` otherwise.

    Returns
    -------
    ranges, lateral : (M,) float64
        ``single``: M = 1, the mean of all but the smallest and the largest Z (the mean of all
        when N <= 2); its lateral the mean of the same measurements'. ``edges``: M = 2 (left
        edge, right edge; 1 if all points share one side), each the mean of that edge's values;
        a side with three or more (``features.moravec_stereo``'s ``split_objects`` gives each of
        two obstacles its own four) gets the one-obstacle rule (its min and max dropped).
        ``auto``: ``edges`` when ``split_u`` is given, else ``single``.

    Examples
    --------
    >>> combine(np.array([1.0, 2.0, 2.2, 9.0]), np.zeros(4), np.arange(4.0))[0].tolist()
    [2.1]
    """
    z = np.asarray(z, np.float64)
    y = np.asarray(y, np.float64)
    u = np.asarray(u, np.float64)
    if mode not in ("single", "edges", "auto"):
        raise ValueError(f"combine must be 'single', 'edges' or 'auto', got {mode!r}")
    if z.size == 0:
        return np.zeros(0), np.zeros(0)
    if mode == "single" or (mode == "auto" and split_u is None):
        zz, yy = _drop_extremes(z, y)
        return np.array([zz]), np.array([yy])
    # at the gap between the two objects: the middle of the points' span put a wide obstacle's
    # points into both groups
    split = 0.5 * (u.min() + u.max()) if split_u is None else float(split_u)
    left = u < split
    groups = [_drop_extremes(z[g], y[g]) for g in (left, ~left) if g.any()]
    return np.array([g[0] for g in groups]), np.array([g[1] for g in groups])


def _drop_extremes(z: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The one-obstacle rule: the mean of all but the smallest and the largest Z (of all when
    there are two or fewer), with the same measurements' mean lateral offset. A side of ``edges``
    with three (one pair dropped by the epipolar check, or three quadrants of one box around both
    on one side of the gap) takes their median: measured on the two-obstacle study, the mean of
    three gave max 7.6 % / mean 2.8 % against 4.5 % / 1.4 % (rotated rig, seed 0)."""
    if z.size <= 2:
        return float(z.mean()), float(y.mean())
    mid = np.argsort(z, kind="stable")[1:-1]
    return float(z[mid].mean()), float(y[mid].mean())


@njit(cache=True)
def _column_gap(mask, label, min_gap):
    """``(width, centre, count)`` of the object-free column runs between the first and the last
    object column: the widest run's width and middle (px), and how many runs are ``min_gap`` or
    wider; ``(-1, -1.0, 0)`` without object pixels (``label == 0``: any non-zero pixel)."""
    h, w = mask.shape
    colany = np.zeros(w, np.uint8)
    for v in range(h):
        row = mask[v]
        if label == 0:
            for u in range(w):
                colany[u] = max(colany[u], np.uint8(1) if row[u] != 0 else np.uint8(0))
        else:
            for u in range(w):
                colany[u] = max(colany[u], np.uint8(1) if row[u] == label else np.uint8(0))
    first = -1
    widest = 0
    centre = -1.0
    count = 0
    run = 0
    for u in range(w):
        if colany[u]:
            if first >= 0 and run > 0 and run >= min_gap:
                count += 1
            if first >= 0 and run > widest:
                widest = run
                centre = u - 0.5 * (run + 1)  # the middle of columns u - run .. u - 1
            if first < 0:
                first = u
            run = 0
        elif first >= 0:
            run += 1
    if first < 0:
        return -1, -1.0, 0
    return widest, centre, count


def objects_apart(mask: np.ndarray, label: int = 0, min_gap_px: int = 3) -> bool:
    """Whether the mask holds objects side by side with at least ``min_gap_px`` object-free columns
    between them: two obstacles for §3.8's combining rule (one obstacle at an angle stays one span).

    Examples
    --------
    >>> m = np.zeros((10, 40), np.uint8); m[2:6, 3:10] = 100; m[4:8, 20:30] = 100
    >>> objects_apart(m), objects_apart(m, min_gap_px=11)
    (True, False)
    """
    return gap_column(mask, label, min_gap_px) is not None


def gap_column(mask: np.ndarray, label: int = 0, min_gap_px: int = 3) -> float | None:
    """The middle column (px) of the widest object-free gap of at least ``min_gap_px`` columns
    between objects side by side in the mask, or None (one object, or none).

    Examples
    --------
    >>> m = np.zeros((10, 40), np.uint8); m[2:6, 3:10] = 100; m[4:8, 20:30] = 100
    >>> gap_column(m)
    14.5
    """
    width, centre, _ = _column_gap(_as_u8(mask, "mask"), int(label), max(int(min_gap_px), 1))
    return float(centre) if width >= int(min_gap_px) else None


def two_objects_gap(mask: np.ndarray, label: int = 0, min_gap_px: int = 3) -> float | None:
    """:func:`gap_column` when the mask holds exactly two objects side by side (one object-free gap
    of at least ``min_gap_px`` columns), else None: three objects, or one, or none.

    Examples
    --------
    >>> m = np.zeros((10, 40), np.uint8); m[2:6, 3:10] = 100; m[4:8, 20:30] = 100
    >>> two_objects_gap(m)
    14.5
    >>> m[2:6, 34:38] = 100; two_objects_gap(m) is None
    True
    """
    width, centre, count = _column_gap(_as_u8(mask, "mask"), int(label), max(int(min_gap_px), 1))
    return float(centre) if count == 1 and width >= int(min_gap_px) else None


# --- object regions -------------------------------------------------------------------------
def _as_u8(image: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (H, W) uint8 image, got shape {a.shape}")
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8, got {a.dtype}")
    return np.ascontiguousarray(a)


@njit(cache=True)
def _mask_bbox(mask, label, out):
    """Inclusive bbox ``out = (u0, v0, u1, v1)`` of the object pixels; -1s when there are none.

    Object pixels are ``mask != 0`` for ``label == 0``, else ``mask == label``. Column and row
    "any" flags are accumulated with vectorisable maxima, then scanned.
    """
    h, w = mask.shape
    colany = np.zeros(w, np.uint8)
    v0 = -1
    v1 = -1
    for v in range(h):
        row = mask[v]
        rmax = np.uint8(0)
        if label == 0:
            for u in range(w):
                a = np.uint8(1) if row[u] != 0 else np.uint8(0)
                colany[u] = max(colany[u], a)
                rmax = max(rmax, a)
        else:
            for u in range(w):
                a = np.uint8(1) if row[u] == label else np.uint8(0)
                colany[u] = max(colany[u], a)
                rmax = max(rmax, a)
        if rmax:
            if v0 < 0:
                v0 = v
            v1 = v
    u0 = -1
    u1 = -1
    for u in range(w):
        if colany[u]:
            if u0 < 0:
                u0 = u
            u1 = u
    out[0] = u0
    out[1] = v0
    out[2] = u1
    out[3] = v1


@njit(cache=True)
def _region_argmax(points, scores, region, given, u0, v0, u1, v1, n_regions, best):
    """Index of the highest-score point per region (-1 if the region is empty).

    With ``given`` the points' own region indices are used; otherwise a point's region is its 2x2
    quadrant of the inclusive bbox (u0, v0, u1, v1) and points outside the bbox are ignored.
    Ties keep the first point.
    """
    cu = 0.5 * (u0 + u1 + 1)
    cv = 0.5 * (v0 + v1 + 1)
    for r in range(n_regions):
        best[r] = -1
    for p in range(points.shape[0]):
        if given:
            r = region[p]
        else:
            u = points[p, 0]
            v = points[p, 1]
            if u < u0 - 0.5 or u > u1 + 0.5 or v < v0 - 0.5 or v > v1 + 0.5:
                continue
            r = (2 if v >= cv else 0) + (1 if u >= cu else 0)
        if r < 0 or r >= n_regions:
            continue
        s = scores[p]
        if not (s == s):
            continue
        if best[r] < 0 or s > scores[best[r]]:
            best[r] = p


def mask_bbox(mask: np.ndarray, label: int = 0) -> tuple[int, int, int, int] | None:
    """Inclusive bounding box ``(u0, v0, u1, v1)`` (pixels) of the object in a mask, or None.

    Parameters
    ----------
    mask : (H, W) uint8
        Label image, 0 = background.
    label : int
        Object label; 0 means any non-zero pixel.

    Examples
    --------
    >>> m = np.zeros((10, 10), np.uint8); m[2:4, 3:7] = 100
    >>> mask_bbox(m)
    (3, 2, 6, 3)
    """
    out = np.empty(4, np.int64)
    _mask_bbox(_as_u8(mask, "mask"), int(label), out)
    if out[0] < 0:
        return None
    return int(out[0]), int(out[1]), int(out[2]), int(out[3])


def region_maxima(
    points: np.ndarray,
    scores: np.ndarray,
    mask: np.ndarray,
    region: np.ndarray | None = None,
    label: int = 0,
) -> np.ndarray:
    """Index of each 2x2-quadrant region's interest point (its maximum interest value).

    Parameters
    ----------
    points : (N, 2) float
        Interest points ``(u, v)``, pixels.
    scores : (N,) float
        Moravec interest values (Eq. 5).
    mask : (H, W) uint8
        Thresholded image whose object bounding box defines the quadrants.
    region : (N,) int or None
        Region indices already assigned by the feature stage (``4 * object + quadrant``, object the
        label rank, or ``2 * rank + side`` when features.moravec_stereo split two objects,
        quadrants 0..3 row-major, -1 none; ``features.moravec``'s numbering); used when given and
        any is >= 0, otherwise the 2x2 quadrants of the mask's object bbox are computed here.
    label : int
        Object label in ``mask`` (0 = any non-zero).

    Returns
    -------
    (R,) int64
        Point index per region (R >= 4), -1 where a region has no point (or the mask no object).

    References
    ----------
    Tsalatsanis 2007, §3.6-3.7 (region maxima, four regions); spec atrv.md §Correspondence.
    """
    pts = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 2))
    sc = np.ascontiguousarray(np.asarray(scores, np.float64).reshape(-1))
    if sc.shape[0] != pts.shape[0]:
        raise ValueError(f"{pts.shape[0]} points but {sc.shape[0]} scores")
    given = region is not None and len(region) == len(pts) and bool(np.any(np.asarray(region) >= 0))
    if given:
        reg = np.ascontiguousarray(np.asarray(region, np.int64))
        best = np.full(max(int(reg.max()) + 1, N_REGIONS), -1, np.int64)
        _region_argmax(pts, sc, reg, True, 0, 0, 0, 0, best.shape[0], best)
        return best
    best = np.full(N_REGIONS, -1, np.int64)
    bbox = mask_bbox(mask, label)
    if bbox is None:
        return best
    _region_argmax(pts, sc, np.zeros(0, np.int64), False, *bbox, N_REGIONS, best)
    return best
