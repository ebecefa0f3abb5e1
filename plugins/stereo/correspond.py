"""Left/right interest-point correspondence: region pairing or normalised cross-correlation.

Tsalatsanis, Valavanis, Tsourveloudis (2007), §3.7 and Eq. 6; spec ``atrv.md`` §Correspondence.

Two methods:

- ``regions`` (the one the ATRV-mini ran): the object's bounding box in each thresholded image is
  split into 2x2 quadrants (**interpretation** of the paper's "four regions", as the spec states),
  each quadrant's interest point is its pixel of maximum Moravec value, and the quadrants of the
  left and right image are paired by index. Region indices are row-major:
  0 top-left, 1 top-right, 2 bottom-left, 3 bottom-right (image coordinates, u right, v down).
- ``correlation``: every interest point of the right image is searched for in the left image
  along its row (plus/minus ``dy_range`` rows) by the correlation coefficient of Eq. 6,

  ``r = sum f(dx+i, dy+j) g(i, j) / sqrt(sum f^2(dx+i, dy+j) * sum g^2(i, j))`` over a 9x9 window,

  which is OpenCV's ``TM_CCORR_NORMED`` (f: left, g: right; a window with a zero norm scores 0,
  as in OpenCV). Disparity ``d = u_left - u_right`` (pixels); it is positive in front of a
  parallel rig and negative beyond the convergence distance of a toed-in rig.

Kernels: :func:`correlation_map` (full-image map, the same array as ``cv2.matchTemplate``) and
:func:`match_points` (all interest points of a frame in one call).

Option ``refine: epipolar`` (not in the paper): after the region method, each right region point
is re-found in the left image by Eq. 6 along its *epipolar line* within ``refine_radius`` columns
of the region's left point (:func:`match_epipolar`), on the grey images (``image: grey``) with the
parabolic sub-pixel peak. The region maxima of the two images are not always the same physical
point: Moravec responds all along the staircase of a slanted mask edge, and a side face seen by one
camera only changes the silhouette's corners. The line follows from the paper's known quantities
(W, HFOV, toe-in) plus the cameras' pitch, as in ``stereo.range``: :func:`epipolar_geometry`.

Option ``refine: face_edge`` (not in the paper; the range study's sub-pixel variant): each region
pair is re-measured on the face's own vertical edge (quadrants 0/2: left edge, 1/3: right edge),
row by row, in the anti-aliased colour pair (:func:`face_edges`). A 9x9 window at a silhouette
corner measures the mix of what it holds: below a top corner the top face's receding edge and the
front face, at other depths than the corner; beyond a vertical edge a side face that the
thresholded mask leaves out (it is darker: another Cb) but that is the silhouette in the grey
image, and, when the edge lies between the two cameras, in one image only. The face's edge, found
per row by unmixing face, side face and background, is the same physical line in both images.
Pairs whose edge lacks its other corner (cut by the image border) get ``refine: epipolar``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from nav_core.jit import njit
from pydantic import Field, ValidationInfo, field_validator

from nav_core.plugin import Input, OddInt, Output, Plugin, PluginParams
from plugins.stereo.geometry import _as_u8, mask_bbox, region_maxima
from schemas.messages import Correspondences, Header, Message, StereoInterestPoints, StereoMasks, StereoPair


# --- kernels ------------------------------------------------------------------------------------
@njit(cache=True, fastmath=True)
def _taps9(row, g, j, acc, nx):
    """``acc[x] += sum_i g[j, i] * row[x + i]`` for a 9-wide template (one base pointer: vectorises).

    ``fastmath`` only lets LLVM fuse and reorder: every operand is an integer below 2^24, so the
    float32 sums are exact in any order.
    """
    g0, g1, g2, g3, g4 = g[j, 0], g[j, 1], g[j, 2], g[j, 3], g[j, 4]
    g5, g6, g7, g8 = g[j, 5], g[j, 6], g[j, 7], g[j, 8]
    for x in range(nx):
        acc[x] += (
            g0 * row[x] + g1 * row[x + 1] + g2 * row[x + 2] + g3 * row[x + 3] + g4 * row[x + 4]
            + g5 * row[x + 5] + g6 * row[x + 6] + g7 * row[x + 7] + g8 * row[x + 8]
        )


@njit(cache=True, fastmath=True)
def _taps9x2(row, g, j, acc0, acc1, nx):
    """One input row feeding two output rows: template row ``j`` into ``acc0``, ``j - 1`` into ``acc1``."""
    a0, a1, a2, a3, a4 = g[j, 0], g[j, 1], g[j, 2], g[j, 3], g[j, 4]
    a5, a6, a7, a8 = g[j, 5], g[j, 6], g[j, 7], g[j, 8]
    b0, b1, b2, b3, b4 = g[j - 1, 0], g[j - 1, 1], g[j - 1, 2], g[j - 1, 3], g[j - 1, 4]
    b5, b6, b7, b8 = g[j - 1, 5], g[j - 1, 6], g[j - 1, 7], g[j - 1, 8]
    for x in range(nx):
        p0, p1, p2, p3, p4 = row[x], row[x + 1], row[x + 2], row[x + 3], row[x + 4]
        p5, p6, p7, p8 = row[x + 5], row[x + 6], row[x + 7], row[x + 8]
        acc0[x] += a0 * p0 + a1 * p1 + a2 * p2 + a3 * p3 + a4 * p4 + a5 * p5 + a6 * p6 + a7 * p7 + a8 * p8
        acc1[x] += b0 * p0 + b1 * p1 + b2 * p2 + b3 * p3 + b4 * p4 + b5 * p5 + b6 * p6 + b7 * p7 + b8 * p8


@njit(cache=True)
def _normalise_row(acc, colsq, tw, gsum2, nx, wsum, orow):
    """``orow[x] = acc[x] / sqrt(sum(colsq[x:x+tw]) * gsum2)``, 0 where the norm is 0 (as OpenCV).

    The window sums are built by ``tw`` whole-row passes into ``wsum`` so every loop vectorises.
    """
    for x in range(nx):
        wsum[x] = colsq[x]
    for i in range(1, tw):
        seg = colsq[i : i + nx]
        for x in range(nx):
            wsum[x] += seg[x]
    for x in range(nx):
        den = np.sqrt(wsum[x] * gsum2)
        orow[x] = acc[x] / den if den > 0.0 else np.float32(0.0)


@njit(cache=True)
def _ccorr_strip(f, g, gsum2, y0, x0, ny, nx, out):
    """Eq. 6 for the windows whose top-left corners are ``f[y0:y0+ny, x0:x0+nx]``.

    ``f`` float32 (H, W) holding uint8 values, ``g`` float32 (th, tw) template, ``gsum2`` = sum g^2
    (float32), ``out`` float32 (>= ny, >= nx). float32 sums of 8-bit products are exact
    (81 * 255^2 < 2^24). A 9-wide template is unrolled and two output rows share each input row's
    loads; window energies come from column sums of squares updated by one row in, one row out.
    """
    th, tw = g.shape
    span = nx + tw - 1
    acc0 = np.empty(nx, np.float32)
    acc1 = np.empty(nx, np.float32)
    colsq = np.zeros(span, np.float32)
    wsum = np.empty(nx, np.float32)
    for j in range(th - 1):
        row = f[y0 + j, x0 : x0 + span]
        for x in range(span):
            colsq[x] += row[x] * row[x]
    y = 0
    while y < ny:
        pair = tw == 9 and th >= 2 and y + 1 < ny
        acc0[:] = 0.0
        acc1[:] = 0.0
        if pair:
            for k in range(th + 1):
                row = f[y0 + y + k, x0 : x0 + span]
                if k == 0:
                    _taps9(row, g, 0, acc0, nx)
                elif k == th:
                    _taps9(row, g, th - 1, acc1, nx)
                else:
                    _taps9x2(row, g, k, acc0, acc1, nx)
        else:
            for j in range(th):
                row = f[y0 + y + j, x0 : x0 + span]
                if tw == 9:
                    _taps9(row, g, j, acc0, nx)
                else:
                    for i in range(tw):
                        gv = g[j, i]
                        seg = row[i : i + nx]
                        for x in range(nx):
                            acc0[x] += gv * seg[x]
        for q in range(2 if pair else 1):
            yy = y + q
            new = f[y0 + yy + th - 1, x0 : x0 + span]
            for x in range(span):
                colsq[x] += new[x] * new[x]
            _normalise_row(acc1 if q == 1 else acc0, colsq, tw, gsum2, nx, wsum, out[yy])
            old = f[y0 + yy, x0 : x0 + span]
            for x in range(span):
                colsq[x] -= old[x] * old[x]
        y += 2 if pair else 1


@njit(cache=True)
def _ccorr_map(image, templ, out):
    """Full-image TM_CCORR_NORMED map of ``templ`` over ``image`` (both uint8) into ``out``."""
    th, tw = templ.shape
    f = image.astype(np.float32)
    g = templ.astype(np.float32)
    gsum2 = np.float32(0.0)
    for j in range(th):
        for i in range(tw):
            gsum2 += g[j, i] * g[j, i]
    _ccorr_strip(f, g, gsum2, 0, 0, out.shape[0], out.shape[1], out)


@njit(cache=True)
def _match_points(left, right, pts, half, dmin, dmax, dy_range, subpixel, out_uv, out_score):
    """Match each right-image point ``pts[p] = (u, v)`` (int32) in the left image (Eq. 6).

    Searches ``u + d`` for ``d`` in [dmin, dmax] and rows ``v + dy``, ``|dy| <= dy_range``, clipped
    so that every window lies inside the image; the first maximum in row-major (dy, d) order wins,
    as with ``cv2.minMaxLoc``. ``subpixel`` refines u by a parabola through the peak and its two
    horizontal neighbours. Points whose template leaves the image, whose template is all zero, or
    with an empty search range get NaN. Only the searched strip of ``left`` is converted to float.
    """
    h, w = left.shape
    hr, wr = right.shape
    th = 2 * half + 1
    ndmax = max(min(dmax, w) - max(dmin, -w) + 1, 1)
    buf = np.empty((2 * dy_range + 1, ndmax), np.float32)
    strip = np.empty((2 * dy_range + th, ndmax + th - 1), np.float32)
    g = np.empty((th, th), np.float32)
    for p in range(pts.shape[0]):
        u = np.int64(pts[p, 0])
        v = np.int64(pts[p, 1])
        out_uv[p, 0] = np.nan
        out_uv[p, 1] = np.nan
        out_score[p] = np.nan
        if u - half < 0 or v - half < 0 or u + half >= wr or v + half >= hr:
            continue
        gsum2 = np.float32(0.0)
        for j in range(th):
            for i in range(th):
                a = np.float32(right[v - half + j, u - half + i])
                g[j, i] = a
                gsum2 += a * a
        if gsum2 == 0.0:
            continue
        dlo = max(dmin, half - u)
        dhi = min(dmax, w - 1 - half - u)
        ylo = max(-dy_range, half - v)
        yhi = min(dy_range, h - 1 - half - v)
        if dlo > dhi or ylo > yhi:
            continue
        ny = yhi - ylo + 1
        nx = dhi - dlo + 1
        ys = v + ylo - half
        xs = u + dlo - half
        for yy in range(ny + th - 1):
            src = left[ys + yy, xs : xs + nx + th - 1]
            dst = strip[yy]
            for xx in range(nx + th - 1):
                dst[xx] = src[xx]
        _ccorr_strip(strip, g, gsum2, 0, 0, ny, nx, buf)
        best = np.float32(-1.0)
        by = 0
        bx = 0
        for yy in range(ny):
            for xx in range(nx):
                if buf[yy, xx] > best:
                    best = buf[yy, xx]
                    by = yy
                    bx = xx
        sub = 0.0
        if subpixel and bx > 0 and bx < nx - 1:
            a0 = np.float64(buf[by, bx - 1])
            a1 = np.float64(buf[by, bx])
            a2 = np.float64(buf[by, bx + 1])
            den = a0 - 2.0 * a1 + a2
            if den < 0.0:
                sub = min(0.5, max(-0.5, 0.5 * (a0 - a2) / den))
        out_uv[p, 0] = u + dlo + bx + sub
        out_uv[p, 1] = v + ylo + by
        out_score[p] = best


@njit(cache=True)
def _bilinear_window(f, uc, vc, half, up, out):
    """``out[j, i] = f`` bilinearly sampled at ``(uc - half + i, vc - up + j)``; False if outside.

    ``out`` has ``up + down + 1`` rows (``down`` = its row count - 1 - ``up``) and ``2 half + 1`` columns.
    """
    h, w = f.shape
    v0 = np.int64(np.floor(vc))
    u0 = np.int64(np.floor(uc))
    down = out.shape[0] - 1 - up
    if u0 - half < 0 or v0 - up < 0 or u0 + half + 1 >= w or v0 + down + 1 >= h:
        return False
    a = vc - v0
    b = uc - u0
    for j in range(out.shape[0]):
        r0 = f[v0 - up + j]
        r1 = f[v0 - up + j + 1]
        for i in range(2 * half + 1):
            x = u0 - half + i
            out[j, i] = ((1.0 - a) * ((1.0 - b) * r0[x] + b * r0[x + 1])
                         + a * ((1.0 - b) * r1[x] + b * r1[x + 1]))
    return True


@njit(cache=True)
def _ncc(win, g, zero_mean):
    """Eq. 6 (``TM_CCORR_NORMED``) of two equal windows; zero-mean (``TM_CCOEFF_NORMED``) if asked."""
    n = win.shape[0] * win.shape[1]
    mw = 0.0
    mg = 0.0
    if zero_mean:
        for j in range(win.shape[0]):
            for i in range(win.shape[1]):
                mw += win[j, i]
                mg += g[j, i]
        mw /= n
        mg /= n
    num = 0.0
    sw = 0.0
    sg = 0.0
    for j in range(win.shape[0]):
        for i in range(win.shape[1]):
            x = win[j, i] - mw
            y = g[j, i] - mg
            num += x * y
            sw += x * x
            sg += y * y
    den = np.sqrt(sw * sg)
    return num / den if den > 0.0 else 0.0


@njit(cache=True)
def _epipolar_match(left, right, guess, rpts, half, up, down, radius, geo, zero_mean, subpixel, out_uv, out_score):
    """Re-find each right point ``rpts[p]`` in the left image along its epipolar line.

    ``geo`` (13,) float64: ``f, cx, cy, sin_tilt`` then the left camera's forward x, right x, up x,
    up z and the right camera's forward x, forward z, right x, up x, up z (base frame; see
    :func:`epipolar_geometry`). The right pixel's ray fixes ``q = d_z / d_x`` (the tangent of its
    elevation about the baseline, which both cameras share); candidate left columns are
    ``round(guess u) +- radius`` with the row on the line ``q``, windows sampled bilinearly; the
    best Eq. 6 score wins and ``subpixel`` refines u by a parabola through it and its neighbours
    (v follows the line). The window of point ``p`` spans ``2 half + 1`` columns and the rows
    ``v - up[p] .. v + down[p]`` (``up = down = half``: the paper's square window). Unmatched points
    get NaN.
    """
    h, w = right.shape
    tw = 2 * half + 1
    nrmax = 1
    for p in range(rpts.shape[0]):
        nrmax = max(nrmax, up[p] + down[p] + 1)
    gbuf = np.empty((nrmax, tw), np.float64)
    wbuf = np.empty((nrmax, tw), np.float64)
    f, cx, cy, st = geo[0], geo[1], geo[2], geo[3]
    lfx, lrx, lux, luz = geo[4], geo[5], geo[6], geo[7]
    rfx, rfz, rrx, rux, ruz = geo[8], geo[9], geo[10], geo[11], geo[12]
    nc = 2 * radius + 1
    sc = np.empty(nc, np.float64)
    vs = np.empty(nc, np.float64)
    for p in range(rpts.shape[0]):
        out_uv[p, 0] = np.nan
        out_uv[p, 1] = np.nan
        out_score[p] = np.nan
        u = np.int64(rpts[p, 0])
        v = np.int64(rpts[p, 1])
        pu, pd = up[p], down[p]
        if pu < 0 or pd < 0 or u - half < 0 or v - pu < 0 or u + half >= w or v + pd >= h:
            continue
        g = gbuf[: pu + pd + 1]
        win = wbuf[: pu + pd + 1]
        for j in range(pu + pd + 1):
            for i in range(tw):
                g[j, i] = right[v - pu + j, u - half + i]
        xn = (u - cx) / f
        yn = (v - cy) / f
        dx = rfx + xn * rrx - yn * rux
        dz = rfz - yn * ruz
        if dx <= 0.0:
            continue
        q = dz / dx
        den = q * lux - luz
        if den == 0.0:
            continue
        c0 = np.int64(guess[p, 0])
        best = -2.0
        bk = -1
        for k in range(nc):
            uc = c0 - radius + k
            yl = (q * (lfx + (uc - cx) / f * lrx) + st) / den
            vc = yl * f + cy
            vs[k] = vc
            sc[k] = -2.0
            if _bilinear_window(left, np.float64(uc), vc, half, pu, win):
                sc[k] = _ncc(win, g, zero_mean)
                if sc[k] > best:
                    best = sc[k]
                    bk = k
        if bk < 0:
            continue
        sub = 0.0
        if subpixel and bk > 0 and bk < nc - 1 and sc[bk - 1] > -2.0 and sc[bk + 1] > -2.0:
            a0 = sc[bk - 1]
            a1 = sc[bk]
            a2 = sc[bk + 1]
            d2 = a0 - 2.0 * a1 + a2
            if d2 < 0.0:
                sub = min(0.5, max(-0.5, 0.5 * (a0 - a2) / d2))
        nb = bk + 1 if sub > 0.0 else bk - 1
        out_uv[p, 0] = c0 - radius + bk + sub
        out_uv[p, 1] = vs[bk] + abs(sub) * (vs[nb] - vs[bk]) if 0 <= nb < nc else vs[bk]
        out_score[p] = best


@njit(cache=True)
def _face_edge_x(P, Q, q_face, rows, u0, side, span, pure, clear, omin, no_side):
    """Sub-pixel column of a face's vertical edge, the median over ``rows`` (NaN if no row has one).

    ``P`` (H, W) float64: face-equivalent coverage (1 on the face, 0 on any background, linear in
    the mix; a side face of the same material, ``k`` times as bright, gives ``k``). ``Q`` (H, W)
    float64: the channel in which the object is darkest against the background, ``q_face`` its
    value on the face (``k q_face`` on the side face). Per row the segment ``u0 +- span`` is read
    from the outside (``side`` 0: a left edge, the object to the right; 1: a right edge) to the
    first two pixels with ``P >= pure`` (the face's interior start ``i0``); the last pixel before it
    with ``P < clear`` is the local background ``q_bg``. A pixel mixing face ``a``, side face ``b`` and
    background has ``P = a + k b`` and ``q_bg - Q = a (q_bg - q_face) + b (q_bg - k q_face)``; its
    apparent ``k_i = P q_bg / (q_bg - Q + P q_face)`` is 1 without side face and ``k`` on a pixel of
    side face and background alone. ``k`` is the median over the rows of the smallest ``k_i`` among
    pixels with object coverage ``(q_bg - Q) / (q_bg - q_face) >= omin``; if ``k >= no_side`` there is
    no side face and ``a = P``, else ``b = (q_bg - Q - P (q_bg - q_face)) / (q_bg (1 - k))`` and
    ``a = P - k b`` (three-colour unmixing). The edge lies ``sum(a)`` pixels outside the interior
    start's pixel boundary.
    """
    h, w = P.shape
    nr = rows.shape[0]
    n = 2 * span + 1
    start = np.full(nr, -1, np.int64)
    los = np.zeros(nr, np.int64)
    his = np.zeros(nr, np.int64)
    qbg = np.zeros(nr, np.float64)
    pp = np.zeros((nr, n), np.float64)
    qq = np.zeros((nr, n), np.float64)
    kmins = np.empty(max(nr, 1), np.float64)
    nk = 0
    sp = np.empty(n, np.float64)
    sq = np.empty(n, np.float64)
    for r in range(nr):
        v = rows[r]
        if v < 0 or v >= h:
            continue
        lo = max(0, u0 - span)
        hi = min(w, u0 + span + 1)
        m = hi - lo
        if m < 4:
            continue
        for i in range(m):
            u = lo + i if side == 0 else hi - 1 - i
            sp[i] = P[v, u]
            sq[i] = Q[v, u]
        i0 = -1
        for i in range(1, m - 1):
            if sp[i] >= pure and sp[i + 1] >= pure:
                i0 = i
                break
        if i0 < 2:
            continue
        jb = -1
        for i in range(i0):
            if sp[i] < clear:
                jb = i
        if jb < 0:
            continue
        qb = sq[jb]
        den = qb - q_face
        if den == 0.0 or qb <= 0.0:
            continue
        kmin = np.inf
        for i in range(i0):
            a = max(sp[i], 0.0)
            pp[r, i] = a
            qq[r, i] = sq[i]
            d = qb - sq[i] + a * q_face
            if (qb - sq[i]) / den >= omin and d > 0.0:
                kmin = min(kmin, a * qb / d)
        start[r] = i0
        los[r] = lo
        his[r] = hi
        qbg[r] = qb
        if kmin < np.inf:
            kmins[nk] = kmin
            nk += 1
    k = np.median(kmins[:nk]) if nk > 0 else 1.0
    xs = np.empty(max(nr, 1), np.float64)
    nx = 0
    for r in range(nr):
        i0 = start[r]
        if i0 < 0:
            continue
        acc = 0.0
        for i in range(i0):
            if k >= no_side:
                acc += min(pp[r, i], 1.0)
            else:
                b = max((qbg[r] - qq[r, i] - pp[r, i] * (qbg[r] - q_face)) / (qbg[r] * (1.0 - k)), 0.0)
                acc += min(max(pp[r, i] - k * b, 0.0), 1.0)
        x = i0 - 0.5 - acc
        xs[nx] = los[r] + x if side == 0 else his[r] - 1 - x
        nx += 1
    return np.median(xs[:nx]) if nx > 0 else np.nan


# --- public functions ---------------------------------------------------------------------------
def correlation_map(image: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Correlation coefficient (Eq. 6) of ``template`` at every position of ``image``.

    Parameters
    ----------
    image : (H, W) uint8
        The searched image ``f`` (left image in the paper).
    template : (th, tw) uint8
        The window ``g`` around an interest point of the other image (9x9 in the paper).

    Returns
    -------
    (H - th + 1, W - tw + 1) float32
        ``r`` for the window whose top-left corner is at each pixel; the same array as
        ``cv2.matchTemplate(image, template, cv2.TM_CCORR_NORMED)`` (0 where a norm is 0).

    References
    ----------
    Tsalatsanis 2007, Eq. 6; spec atrv.md §Correspondence.

    Examples
    --------
    >>> img = np.zeros((20, 20), np.uint8); img[5:10, 5:10] = 255
    >>> r = correlation_map(img, img[3:12, 3:12].copy())
    >>> tuple(int(i) for i in np.unravel_index(np.argmax(r), r.shape))
    (3, 3)
    """
    f = _as_u8(image, "image")
    g = _as_u8(template, "template")
    th, tw = g.shape
    if th > f.shape[0] or tw > f.shape[1]:
        raise ValueError(f"template {g.shape} is larger than the image {f.shape}")
    out = np.empty((f.shape[0] - th + 1, f.shape[1] - tw + 1), np.float32)
    _ccorr_map(f, g, out)
    return out


def match_points(
    left: np.ndarray,
    right: np.ndarray,
    points: np.ndarray,
    *,
    min_disparity: int = -320,
    max_disparity: int = 320,
    dy_range: int = 2,
    window: int = 9,
    subpixel: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Find each right-image interest point in the left image by maximum correlation (Eq. 6).

    Parameters
    ----------
    left, right : (H, W) uint8
        Thresholded masks or grey images of the left (``f``) and right (``g``) camera.
    points : (N, 2) float
        Interest points ``(u, v)`` of the right image, pixels; rounded to the nearest pixel.
    min_disparity, max_disparity : int
        Search range of ``d = u_left - u_right`` (pixels), clipped to the image.
    dy_range : int
        Rows searched above and below ``v`` (pixels; the paper's ``d_y``).
    window : int
        Odd side of the square window ``S`` (pixels; 9 in the paper).
    subpixel : bool
        Refine ``u_left`` by a parabola through the peak and its horizontal neighbours.

    Returns
    -------
    uv : (N, 2) float32
        Matched left-image points ``(u, v)``; NaN where the point could not be matched (template
        outside the image or all zero, empty search range).
    score : (N,) float32
        Peak correlation coefficient ``r`` in [0, 1]; NaN where unmatched.

    References
    ----------
    Tsalatsanis 2007, Eq. 6 (9x9 window, disparity search); spec atrv.md §Correspondence.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> left = rng.integers(0, 256, (40, 80), dtype=np.uint8)
    >>> right = np.roll(left, -5, axis=1)
    >>> uv, r = match_points(left, right, np.array([[30.0, 20.0]]), min_disparity=0, max_disparity=20)
    >>> uv.tolist(), round(float(r[0]), 3)
    ([[35.0, 20.0]], 1.0)
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd number of pixels, got {window}")
    if max_disparity < min_disparity:
        raise ValueError(f"max_disparity {max_disparity} < min_disparity {min_disparity}")
    if dy_range < 0:
        raise ValueError(f"dy_range must be >= 0, got {dy_range}")
    f = _as_u8(left, "left")
    g = _as_u8(right, "right")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = pts.shape[0]
    uv = np.full((n, 2), np.nan, np.float32)
    score = np.full(n, np.nan, np.float32)
    finite = np.isfinite(pts).all(axis=1)
    ipts = np.zeros((n, 2), np.int32)
    ipts[finite] = np.rint(pts[finite]).astype(np.int32)
    ipts[~finite] = -(10**6)  # outside every image: the kernel leaves them NaN
    _match_points(f, g, ipts, window // 2, int(min_disparity), int(max_disparity), int(dy_range), bool(subpixel), uv, score)
    return uv, score


def correspond_regions(
    left_points: np.ndarray,
    left_scores: np.ndarray,
    right_points: np.ndarray,
    right_scores: np.ndarray,
    left_mask: np.ndarray,
    right_mask: np.ndarray,
    *,
    left_region: np.ndarray | None = None,
    right_region: np.ndarray | None = None,
    label: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair the region maxima of the left and right image by region index (§3.7).

    Returns
    -------
    left, right : (M, 2) float32
        Paired points ``(u, v)`` in the left and right image (4 per object), in region order.
    score : (M,) float32
        The smaller of the two Moravec values of each pair.
    region : (M,) int32
        Region index of each pair (quadrant = region % 4: 0 top-left, 1 top-right, 2 bottom-left,
        3 bottom-right).

    References
    ----------
    Tsalatsanis 2007, §3.7 "Interesting points correspondence"; spec atrv.md §Correspondence.
    """
    lp = np.asarray(left_points, np.float64).reshape(-1, 2)
    rp = np.asarray(right_points, np.float64).reshape(-1, 2)
    ls = np.asarray(left_scores, np.float64).reshape(-1)
    rs = np.asarray(right_scores, np.float64).reshape(-1)
    bl = region_maxima(lp, ls, left_mask, left_region, label)
    br = region_maxima(rp, rs, right_mask, right_region, label)
    n = min(bl.shape[0], br.shape[0])
    bl, br = bl[:n], br[:n]
    keep = np.flatnonzero((bl >= 0) & (br >= 0))
    il, ir = bl[keep], br[keep]
    return (
        lp[il].astype(np.float32),
        rp[ir].astype(np.float32),
        np.minimum(ls[il], rs[ir]).astype(np.float32),
        keep.astype(np.int32),
    )


def epipolar_geometry(
    *, rig: str, hfov_rad: float, width: int, height: int, toe_in_rad: float = 0.0, tilt_rad: float = 0.0
) -> np.ndarray:
    """The (13,) float64 rig description :func:`match_epipolar`'s kernel needs.

    The uncalibrated rig of the paper plus the cameras' common downward pitch: pinhole cameras
    with ``f = (W / 2) / tan(hfov / 2)``, principal point ``((W - 1) / 2, (H - 1) / 2)``, the left one
    turned inward (yaw ``-alpha``) and the right one yaw ``+alpha`` for a ``toed_in`` rig, both
    pitched down by ``tilt``, centres on one horizontal line (the baseline, the robot's y axis).
    A pixel's ray in the robot frame is ``d = fwd + x_n right - y_n up`` (``x_n = (u - c_x) / f``,
    ``y_n = (v - c_y) / f``); every plane through the baseline is an epipolar plane, so a left and
    a right ray meet only if they share ``q = d_z / d_x``.

    Returns
    -------
    (13,) float64
        ``f, c_x, c_y, sin(tilt)``, left ``fwd_x, right_x, up_x, up_z``, right ``fwd_x, fwd_z,
        right_x, up_x, up_z``.
    """
    alpha = float(toe_in_rad) if rig == "toed_in" else 0.0
    t = float(tilt_rad)
    f = 0.5 * width / math.tan(0.5 * hfov_rad)
    out = [f, 0.5 * (width - 1), 0.5 * (height - 1), math.sin(t)]
    for k, yaw in enumerate((-alpha, alpha)):
        fwd = np.array([math.cos(t) * math.cos(yaw), math.cos(t) * math.sin(yaw), -math.sin(t)])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        up = np.cross(right, fwd)
        out += [fwd[0], right[0], up[0], up[2]] if k == 0 else [fwd[0], fwd[2], right[0], up[0], up[2]]
    return np.array(out, np.float64)


def epipolar_row(u_left: np.ndarray, right_uv: np.ndarray, geo: np.ndarray) -> np.ndarray:
    """Row ``v`` (px) of the left image's epipolar line of each right pixel at the columns ``u_left``.

    ``right_uv`` (N, 2) and ``u_left`` (N,) pixels, ``geo`` from :func:`epipolar_geometry`
    (a direct numpy transcription of the line the kernel follows).
    """
    f, cx, cy, st, lfx, lrx, lux, luz, rfx, rfz, rrx, rux, ruz = (float(x) for x in geo)
    r = np.asarray(right_uv, np.float64).reshape(-1, 2)
    xn, yn = (r[:, 0] - cx) / f, (r[:, 1] - cy) / f
    q = (rfz - yn * ruz) / (rfx + xn * rrx - yn * rux)
    yl = (q * (lfx + (np.asarray(u_left, np.float64) - cx) / f * lrx) + st) / (q * lux - luz)
    return yl * f + cy


def check_epipolar(
    left: np.ndarray, right: np.ndarray, score: np.ndarray, geo: np.ndarray, tol_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keep the pairs whose left point lies within ``tol_px`` rows of the right point's epipolar line.

    A pair of region maxima that are different physical corners (a side face seen by one camera
    only, a corner cut by the image border) shows points at different depths, and on the ground or
    the top face a different depth is a different row. If no pair passes, none is returned: a range
    from two mismatched corners is wrong by up to the object's size (an object cut by the image
    border, seen from 1 m, gave 4 %), and no range is a defined output the motion algorithm handles.

    Returns the kept ``left, right, score`` (same dtypes); :func:`epipolar_keep` is the mask.
    """
    if np.asarray(left).reshape(-1, 2).shape[0] == 0:
        return left, right, score
    keep = epipolar_keep(left, right, geo, tol_px)
    return left[keep], right[keep], score[keep]


def epipolar_keep(left: np.ndarray, right: np.ndarray, geo: np.ndarray, tol_px: float) -> np.ndarray:
    """(N,) bool: the left point lies within ``tol_px`` rows of the right point's epipolar line."""
    lp = np.asarray(left).reshape(-1, 2)
    rp = np.asarray(right).reshape(-1, 2)
    return np.abs(lp[:, 1].astype(np.float64) - epipolar_row(lp[:, 0], rp, geo)) <= tol_px


def match_epipolar(
    left: np.ndarray,
    right: np.ndarray,
    left_guess: np.ndarray,
    right_points: np.ndarray,
    geo: np.ndarray,
    *,
    radius: int = 8,
    window: int = 9,
    subpixel: bool = True,
    zero_mean: bool = False,
    rows_below: np.ndarray | int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Re-find right-image points in the left image along their epipolar lines (Eq. 6 + geometry).

    For each right point the ``window`` x ``window`` template around it (rounded to the nearest
    pixel) is compared by Eq. 6 (``TM_CCORR_NORMED``; ``zero_mean``: ``TM_CCOEFF_NORMED``) with left
    windows centred on the epipolar line (:func:`epipolar_row`) at the integer columns
    ``round(left_guess u) +- radius``, sampled bilinearly where the line passes between rows.
    ``subpixel`` fits a parabola through the best score and its two neighbours in u: on
    anti-aliased images (a real lens, or the simulator's ``msaa_samples``) this locates edges to a
    fraction of a pixel; on binary masks it has nothing to interpolate. Searching the line, not
    rows +- d_y, removes the aperture problem on slanted edges (a window on an edge matches all
    along it, and the rows cross it at the wrong point).

    Parameters
    ----------
    left, right : (H, W) uint8
        Grey (or Cb, or mask) images of the left and right camera.
    left_guess : (N, 2) float
        Where to search around in the left image (e.g. the region method's left points).
    right_points : (N, 2) float
        Right-image points to find, pixels.
    geo : (13,) float64
        :func:`epipolar_geometry` of the rig.
    rows_below : (N,) int, int or None
        Rows of each window below its point (``window // 2`` rows above it always); None = ``window // 2``,
        the paper's square window. Fewer rows below a silhouette's top corner keep the window off the
        receding top-face edge and the front face below it, which lie at other depths than the corner.

    Returns
    -------
    uv : (N, 2) float64
        Matched left points; NaN where the template leaves the image or no window fits.
    score : (N,) float64
        Best correlation, NaN where unmatched.

    References
    ----------
    Tsalatsanis 2007, Eq. 6 (9x9 window); spec atrv.md §Correspondence.
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd number of pixels, got {window}")
    if radius < 1:
        raise ValueError(f"radius must be >= 1, got {radius}")
    f = _as_u8(left, "left").astype(np.float64)
    g = _as_u8(right, "right").astype(np.float64)
    lg = np.asarray(left_guess, np.float64).reshape(-1, 2)
    rp = np.asarray(right_points, np.float64).reshape(-1, 2)
    if lg.shape != rp.shape:
        raise ValueError(f"{lg.shape[0]} left guesses but {rp.shape[0]} right points")
    n = rp.shape[0]
    ok = np.isfinite(lg).all(axis=1) & np.isfinite(rp).all(axis=1)
    ir = np.full((n, 2), -(10**6), np.int64)
    il = np.zeros((n, 2), np.int64)
    ir[ok] = np.rint(rp[ok]).astype(np.int64)
    il[ok] = np.rint(lg[ok]).astype(np.int64)
    uv = np.full((n, 2), np.nan)
    score = np.full(n, np.nan)
    half = window // 2
    below = np.full(n, half, np.int64) if rows_below is None else np.broadcast_to(
        np.asarray(rows_below, np.int64), (n,)).copy()
    if (below < 0).any():
        raise ValueError(f"rows_below must be >= 0, got {below.min()}")
    _epipolar_match(f, g, il, ir, half, np.full(n, half, np.int64), below, int(radius), np.asarray(geo, np.float64),
                    bool(zero_mean), bool(subpixel), uv, score)
    return uv, score


def face_planes(image: np.ndarray, mask: np.ndarray, label: int = 0) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The two planes :func:`face_edges` reads an image through (None without object or background).

    The face colour ``F`` is the median BGR of the object's mask pixels, the background chroma
    ``b`` the median BGR around the object's bounding box (6 rows, 8 columns out, mask excluded).
    ``P = (I . w) / (F . w)`` with ``w`` the part of ``F`` orthogonal to ``b``: 0 on a background of
    that chroma at any brightness, 1 on the face, linear in a pixel's mix of the two. ``Q`` is the
    channel ``c`` with the smallest ``F_c / b_c`` (blue for a yellow object), where a darker side face
    of the same material differs least from the face; ``q_face = F_c``.

    Parameters
    ----------
    image : (H, W, 3) uint8, BGR
    mask : (H, W) uint8
        Thresholded image; object = ``mask == label`` (any non-zero for 0).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) BGR, got shape {img.shape}")
    m = (np.asarray(mask) == label) if label else (np.asarray(mask) != 0)
    bbox = mask_bbox(np.ascontiguousarray(m.astype(np.uint8)))
    if bbox is None:
        return None
    u0, v0, u1, v1 = bbox
    h, w = m.shape
    ring = np.zeros_like(m)
    ring[max(0, v0 - 6): min(h, v1 + 7), max(0, u0 - 8): min(w, u1 + 9)] = True
    ring &= ~m
    if not ring.any():
        return None
    f = img.astype(np.float64)
    face = np.median(f[m], axis=0)
    bg = np.median(f[ring], axis=0)
    nb = float(np.linalg.norm(bg))
    if nb == 0.0:
        return None
    bh = bg / nb
    wv = face - float(face @ bh) * bh
    fw = float(face @ wv)
    if fw <= 0.0:
        return None
    c = int(np.argmin(face / np.maximum(bg, 1e-9)))
    return np.ascontiguousarray(f @ wv / fw), np.ascontiguousarray(f[..., c]), float(face[c])


def face_edges(
    left_image: np.ndarray,
    right_image: np.ndarray,
    left_mask: np.ndarray,
    right_mask: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    region: np.ndarray,
    right_corners: np.ndarray,
    geo: np.ndarray,
    *,
    label: int = 0,
    skip_top: float = 0.3,
    skip_bottom_px: int = 1,
    span: int = 6,
    pure: float = 0.97,
    clear: float = 0.03,
    min_coverage: float = 0.6,
    no_side: float = 0.95,
) -> tuple[np.ndarray, np.ndarray]:
    """Re-measure region pairs on the face's own vertical edges, row by row (not in the paper).

    A region pair's right point and the other corner of its vertical edge (quadrants 0/2 left edge,
    1/3 right edge, in ``right_corners``) bound the edge's rows in the right image; ``skip_top`` of
    them below the top corner (the top face, whose receding edges lie at other depths) and
    ``skip_bottom_px`` above the bottom corner are left out, the top pair takes the upper half of the
    rest and the bottom pair the lower half. In those rows, and in as many left rows centred on the
    epipolar line, :func:`_face_edge_x` locates the face's edge to a fraction of a pixel, on anti-
    aliased colour images (:func:`face_planes`), separating a side face seen beyond the edge by its
    brightness: the thresholded mask holds the face, not the darker side face, and a side face seen
    by one camera only (an edge between the two cameras) is the silhouette's edge in that image
    alone. The pair becomes the two edges' points half a pixel inside the face, on the middle row
    (right) and its epipolar line (left): the physical points measured.

    Parameters
    ----------
    left_image, right_image : (H, W, 3) uint8, BGR
    left_mask, right_mask : (H, W) uint8
        Thresholded images (the object's face).
    left, right : (N, 2) float
        Region pairs (pixels), e.g. from :func:`correspond_regions`.
    region : (N,) int
        Their region indices (``4 * object + quadrant``; see :mod:`plugins.features.moravec`).
    right_corners : (R, 2) float
        The right image's region maximum of every region index (NaN where none).
    geo : (13,) float64
        :func:`epipolar_geometry` of the rig.

    Returns
    -------
    left_uv, right_uv : (N, 2) float64
        The re-measured pairs; NaN rows where a pair's edge has no other corner or no row shows the
        face's edge (keep the pair, or refine it otherwise).

    References
    ----------
    Tsalatsanis 2007, §3.7 (four regions); spec atrv.md §Correspondence.
    """
    lp = np.asarray(left, np.float64).reshape(-1, 2)
    rp = np.asarray(right, np.float64).reshape(-1, 2)
    reg = np.asarray(region, np.int64).reshape(-1)
    corners = np.asarray(right_corners, np.float64).reshape(-1, 2)
    n = lp.shape[0]
    out_l = np.full((n, 2), np.nan)
    out_r = np.full((n, 2), np.nan)
    if n == 0:
        return out_l, out_r
    planes_l = face_planes(left_image, left_mask, label)
    planes_r = face_planes(right_image, right_mask, label)
    if planes_l is None or planes_r is None:
        return out_l, out_r
    args = (int(span), float(pure), float(clear), float(min_coverage), float(no_side))
    for p in range(n):
        quad, side = int(reg[p] % 4), int(reg[p] % 2)
        top, bot = int(reg[p] - quad + side), int(reg[p] - quad + side + 2)
        if not np.isfinite(lp[p]).all() or not np.isfinite(rp[p]).all() or bot >= corners.shape[0]:
            continue
        vt, vb = corners[top, 1], corners[bot, 1]
        if not (np.isfinite(vt) and np.isfinite(vb)):
            continue
        r0 = int(round(vt + skip_top * (vb - vt)))
        r1 = int(round(vb - skip_bottom_px))
        if r1 - r0 + 1 >= 2:
            mid = (r0 + r1) // 2
            r0, r1 = (r0, mid) if quad < 2 else (mid + 1, r1)
        if r1 < r0:
            continue
        xr = _face_edge_x(*planes_r, np.arange(r0, r1 + 1, dtype=np.int64), int(round(rp[p, 0])), side, *args)
        if not np.isfinite(xr):
            continue
        vr = 0.5 * (r0 + r1)
        vl = float(epipolar_row(lp[p:p + 1, 0], np.array([[xr, vr]]), geo)[0])
        rows_l = np.arange(int(round(vl - (vr - r0))), int(round(vl + (r1 - vr))) + 1, dtype=np.int64)
        xl = _face_edge_x(*planes_l, rows_l, int(round(lp[p, 0])), side, *args)
        if not np.isfinite(xl):
            continue
        inward = 0.5 if side == 0 else -0.5
        out_r[p] = (xr + inward, vr)
        out_l[p] = (xl + inward, float(epipolar_row(np.array([xl + inward]), out_r[p:p + 1], geo)[0]))
    return out_l, out_r


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey of a BGR or mono image (``cv2.COLOR_BGR2GRAY``, BT.601 weights)."""
    a = np.asarray(image)
    if a.ndim == 2:
        return np.ascontiguousarray(a)
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_BGR2GRAY)


# --- plugin -------------------------------------------------------------------------------------
class Correspond(Plugin):
    """Left/right correspondence of interest points (Tsalatsanis 2007, §3.7, Eq. 6).

    ``regions`` pairs the four quadrant maxima of the object's bbox; ``correlation`` searches each
    right interest point in the left image by Eq. 6 (``TM_CCORR_NORMED``) on the thresholded
    masks (the paper) or, with ``image: grey``, on the grey images of the optional ``stereo`` input.
    """

    class Params(PluginParams):
        method: Literal["regions", "correlation"] = Field(
            "regions", description="regions: pair quadrant maxima (run on the robot, §3.7); correlation: Eq. 6 search"
        )
        label: int = Field(0, ge=0, le=255, description="object label in the masks; 0 = any non-zero pixel")
        window: OddInt = Field(9, ge=1, le=31, description="side of the correlation window S, px, odd (paper: 9x9)")
        min_disparity: int = Field(
            -320, description="smallest d = u_left - u_right searched, px (toed-in rigs give d < 0 beyond convergence)"
        )
        max_disparity: int = Field(320, description="largest d = u_left - u_right searched, px (clipped to the image)")

        @field_validator("max_disparity")
        @classmethod
        def _range_not_empty(cls, v: int, info: ValidationInfo) -> int:
            low = info.data.get("min_disparity")
            if low is not None and v < low:  # match_points refused it at the first frame (exit 1)
                raise ValueError(f"max_disparity {v} is below min_disparity {low}: no disparity would be searched")
            return v
        dy_range: int = Field(2, ge=0, le=16, description="rows searched above and below the point, px (paper's d_y)")
        subpixel: bool = Field(False, description="parabola fit on the correlation peak in u")
        image: Literal["mask", "grey"] = Field(
            "mask", description="correlate the thresholded masks (paper) or the grey images of `stereo`"
        )
        min_score: float = Field(0.0, ge=0.0, le=1.0, description="drop correlation matches with r below this")
        refine: Literal["none", "epipolar", "face_edge"] = Field(
            "none", description="regions only. epipolar: re-find each right region point in the left image by Eq. 6 "
            "along its epipolar line near the region's left point (match_epipolar; on `image`, with `subpixel` the "
            "parabola in u). face_edge: re-measure each pair on the face's own vertical edge, row by row, in the colour "
            "pair (face_edges: sub-pixel, a side face beyond the edge told apart by its brightness); pairs it cannot "
            "measure (their edge's other corner missing, e.g. cut by the image border) get the epipolar refinement. "
            "Not in the paper: the region maxima of slanted or one-camera-only silhouette edges are different "
            "physical points in the two images")
        refine_radius: int = Field(8, ge=1, le=64, description="epipolar refine: columns searched either side of the "
                                   "region's left point, px")
        refine_rows_below_top: int | None = Field(
            None, ge=0, le=15, description="epipolar refine: rows of the window below a top-region point (quadrants 0-1; "
            "window // 2 above); None = window // 2 (square). Below a silhouette's top corner lie the receding top-face "
            "edge and the front face, at other depths than the corner")
        edge_skip_top: float = Field(0.3, ge=0.0, lt=1.0, description="face_edge: fraction of an edge's rows below its "
                                     "top corner left out (the top face, whose receding edges lie at other depths)")
        edge_skip_bottom_px: int = Field(1, ge=0, le=10, description="face_edge: rows above an edge's bottom corner "
                                         "left out")
        refine_max_shift_px: float | None = Field(
            None, gt=0, description="epipolar refine: a refined left point more than this many columns from the region "
            "point keeps the region point (the match left the corner: a silhouette corner's window holds different "
            "background in the two views); None = no bound")
        epipolar_check_px: float | None = Field(
            None, gt=0, description="regions: drop pairs whose left point lies more than this many rows from the right "
            "point's epipolar line (epipolar_row): two different physical corners (a side face seen by one camera, "
            "a corner cut by the image border) are at different depths, hence rows; if no pair passes there is no range. "
            "Not in the paper; None = off")
        zero_mean: bool = Field(False, description="epipolar refine: zero-mean correlation (TM_CCOEFF_NORMED) instead "
                                "of Eq. 6's TM_CCORR_NORMED")
        rig: Literal["parallel", "toed_in"] | None = Field(
            None, description="epipolar refine: stereo rig; None = robot profile camera.rig")
        hfov_rad: float | None = Field(None, gt=0, lt=math.pi, description="epipolar refine: horizontal FOV, rad; "
                                       "None = profile (paper: 48.8 deg)")
        toe_in_rad: float | None = Field(None, ge=0, lt=0.5 * math.pi, description="epipolar refine: inward rotation "
                                         "of each camera, rad; None = profile (paper: 12 deg)")
        tilt_rad: float | None = Field(None, gt=-0.5 * math.pi, lt=0.5 * math.pi, description="epipolar refine: "
                                       "downward pitch of the cameras, rad; None = profile (0 if absent; paper: 0)")

    points = Input(StereoInterestPoints, sync="pair", description="Moravec interest points, left and right")
    masks = Input(StereoMasks, sync="pair", description="thresholded left and right images")
    stereo = Input(StereoPair, sync="pair", required=False, description="colour pair, for image: grey")
    correspondences = Output(Correspondences)

    @classmethod
    def check_params(cls, params, ctx) -> list[tuple[str, str]]:
        """A setting that reads the colour pair needs the optional ``stereo`` input wired: without
        it every frame would give no correspondences (and no range), found only in the report."""
        found = super().check_params(params, ctx)
        if ctx.connected("stereo"):
            return found
        wire = "wire inputs.stereo to the colour pair (e.g. stereo: sim/stereo)"
        if params.method == "correlation" and params.image == "grey":
            found.append(("image", f"image: grey correlates the grey images of input 'stereo', which is not wired: "
                                   f"{wire} or use image: mask"))
        elif params.method == "regions" and params.refine == "face_edge":
            found.append(("refine", f"refine: face_edge measures edges in the colour pair of input 'stereo', which "
                                    f"is not wired: {wire} or use refine: epipolar"))
        elif params.method == "regions" and params.refine != "none" and params.image == "grey":
            found.append(("image", f"image: grey refines on the grey images of input 'stereo', which is not wired: "
                                   f"{wire} or use image: mask"))
        return found

    def process(
        self, points: StereoInterestPoints, masks: StereoMasks, stereo: StereoPair | None = None
    ) -> dict[str, Message]:
        p = self.params
        lm, rm = masks.left.data, masks.right.data
        h, w = rm.shape
        header = Header(seq=masks.header.seq, stamp_ns=masks.header.stamp_ns, frame_id=masks.header.frame_id)
        split = points.right.split_u  # two objects' split (features.moravec_stereo): stereo.range combines by it
        if p.method == "regions":
            lp, rp, score, reg = correspond_regions(
                points.left.points, points.left.scores, points.right.points, points.right.scores, lm, rm,
                left_region=points.left.region, right_region=points.right.region, label=p.label,
            )
            if p.epipolar_check_px is not None and len(rp):
                keep = epipolar_keep(lp, rp, self._geometry(w, h), p.epipolar_check_px)
                lp, rp, score, reg = lp[keep], rp[keep], score[keep], reg[keep]
                if not len(rp):
                    return {"correspondences": Correspondences(
                        header=header, left=lp, right=rp, score=score, method="regions:epipolar-check-rejected-all",
                        image_width=w, image_height=h, split_u=split)}
            if p.refine != "none" and len(rp):
                if stereo is None and (p.image == "grey" or p.refine == "face_edge"):
                    empty = np.zeros((0, 2), np.float32)
                    return {"correspondences": Correspondences(
                        header=header, left=empty, right=empty, score=np.zeros(0, np.float32),
                        method=f"regions+{p.refine}:no-stereo", image_width=w, image_height=h, split_u=split)}
                lp, rp, score = self._refine(points, lm, rm, stereo, lp, rp, score, reg, w, h)
        else:
            if p.image == "grey":
                if stereo is None:
                    empty = np.zeros((0, 2), np.float32)
                    return {"correspondences": Correspondences(
                        header=header, left=empty, right=empty, score=np.zeros(0, np.float32),
                        method="correlation:no-stereo", image_width=w, image_height=h, split_u=split)}
                fl, fr = to_grey(stereo.left.data), to_grey(stereo.right.data)
            else:
                fl, fr = lm, rm
            rp = np.asarray(points.right.points, np.float32).reshape(-1, 2)
            uv, score = match_points(
                fl, fr, rp, min_disparity=p.min_disparity, max_disparity=p.max_disparity,
                dy_range=p.dy_range, window=p.window, subpixel=p.subpixel,
            )
            keep = np.isfinite(score) & (score >= p.min_score)
            lp, rp, score = uv[keep], rp[keep], score[keep]
        method = f"regions+{p.refine}" if p.method == "regions" and p.refine != "none" else p.method
        return {"correspondences": Correspondences(
            header=header, left=lp, right=rp, score=score, method=method, image_width=w, image_height=h, split_u=split)}

    def _refine(self, points, lm, rm, stereo, lp, rp, score, reg, w, h):
        """``refine: epipolar`` / ``face_edge`` of the region pairs; returns the kept ``left, right, score``."""
        p = self.params
        geo = self._geometry(w, h)
        lp, rp = lp.astype(np.float64), rp.astype(np.float64)
        out_l, out_r = np.full_like(lp, np.nan), rp.copy()
        sc = score.astype(np.float64)
        if p.refine == "face_edge" and np.ndim(stereo.left.data) == 3:
            best = region_maxima(points.right.points, points.right.scores, rm, points.right.region, p.label)
            corners = np.full((best.shape[0], 2), np.nan)
            corners[best >= 0] = np.asarray(points.right.points, np.float64).reshape(-1, 2)[best[best >= 0]]
            fl, fr = face_edges(stereo.left.data, stereo.right.data, lm, rm, lp, rp, reg, corners, geo, label=p.label,
                                skip_top=p.edge_skip_top, skip_bottom_px=p.edge_skip_bottom_px)
            done = np.isfinite(fl).all(axis=1) & np.isfinite(fr).all(axis=1)
            out_l[done], out_r[done] = fl[done], fr[done]
        rest = ~np.isfinite(out_l).all(axis=1)
        if rest.any():
            fl, fr = (to_grey(stereo.left.data), to_grey(stereo.right.data)) if p.image == "grey" else (lm, rm)
            below = None
            if p.refine_rows_below_top is not None:
                below = np.where(reg[rest] % 4 < 2, p.refine_rows_below_top, p.window // 2)
            uv, s2 = match_epipolar(fl, fr, lp[rest], rp[rest], geo, radius=p.refine_radius, window=p.window,
                                    subpixel=p.subpixel, zero_mean=p.zero_mean, rows_below=below)
            if p.refine_max_shift_px is not None:
                far = ~(np.abs(uv[:, 0] - lp[rest, 0]) <= p.refine_max_shift_px)
                uv[far], s2[far] = lp[rest][far], sc[rest][far]
            out_l[rest], sc[rest] = uv, s2
            keep = np.isfinite(out_l).all(axis=1) & np.isfinite(sc)
            keep[rest] &= sc[rest] >= p.min_score
        else:
            keep = np.ones(len(lp), bool)
        return out_l[keep].astype(np.float32), out_r[keep].astype(np.float32), sc[keep].astype(np.float32)

    def _geometry(self, w: int, h: int) -> np.ndarray:
        """:func:`epipolar_geometry` from the params, else the robot profile's camera (cached per size)."""
        cache = getattr(self, "_geo", None)
        if cache is not None and cache[0] == (w, h):
            return cache[1]
        p, ctx = self.params, self.ctx
        rig = ctx.setting(p.rig, "camera", "rig")
        alpha = float(p.toe_in_rad if p.toe_in_rad is not None else ctx.profile("camera", "toe_in_rad", 0.0))
        geo = epipolar_geometry(rig=rig, hfov_rad=float(ctx.setting(p.hfov_rad, "camera", "hfov_rad")), width=w,
                                height=h, toe_in_rad=alpha if rig == "toed_in" else 0.0,
                                tilt_rad=float(p.tilt_rad if p.tilt_rad is not None else ctx.profile("camera", "tilt_rad", 0.0)))
        self._geo = ((w, h), geo)
        return geo


def warmup() -> None:
    """Compile (or load from the cache) every correspondence kernel once on tiny inputs."""
    img = np.zeros((24, 32), np.uint8)
    img[8:16, 10:20] = 255
    correlation_map(img, img[4:13, 6:15])
    match_points(img, img, np.array([[14.0, 12.0]], np.float32), min_disparity=-4, max_disparity=4, subpixel=True)
    pts = np.array([[10.0, 8.0], [19.0, 8.0], [10.0, 15.0], [19.0, 15.0]], np.float32)
    sc = np.ones(4, np.float32)
    correspond_regions(pts, sc, pts, sc, img, img)
    geo = epipolar_geometry(rig="toed_in", hfov_rad=0.85, width=32, height=24, toe_in_rad=0.2, tilt_rad=0.1)
    match_epipolar(img, img, pts, pts, geo, radius=2, rows_below=1)
    colour = np.stack([np.where(img > 0, 11, 90), np.where(img > 0, 184, 96), np.where(img > 0, 205, 96)], -1)
    face_edges(colour.astype(np.uint8), colour.astype(np.uint8), img, img, pts, pts, np.arange(4), pts, geo)
