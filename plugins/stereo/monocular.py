"""Stereo from motion with one camera (Tsalatsanis 2007, Eq. 8/18, §6, Fig. 24).

The robot drives straight toward the scene by ``B`` (from odometry) between two captures. A
point at centred abscissa ``x_p1`` in the first capture and ``x_p2`` in the second (px,
``x_p = u - (W - 1) / 2``) is at depth ``Z = x_p2 B / (x_p2 - x_p1)`` at the first capture (the
paper prints the denominator as ``x_p1 - x_p2``, a sign convention; spec atrv.md §Distance) and
at ``Z - B`` at the second, which is what is reported. The camera's optical axis is assumed
parallel to the direction of travel (a mono camera, or the reference camera of a parallel rig).

Correspondence between the captures:

- ``interest_points``: the Moravec region maxima of both captures, paired by region index.
  With ``refine: radial`` each region maximum of the second capture is instead re-found in the
  first capture along its epipolar line, which for a straight drive is the ray from the focus of
  expansion (the level image centre) through the point: the first capture's zero-mean Eq. 6
  window is sampled at the levelled positions ``s (a, b)`` for scales ``s = Z2 / Z1`` in 1-px
  steps of the point's radius, the best ``s`` (parabolic sub-pixel peak with ``subpixel``) gives
  the point in the first capture, and Eq. 8 is applied to the radial distance from the focus of
  expansion (``r1 = s r2``, ``Z2 = r1 B / (r2 - r1)``; on the x axis this is Eq. 8 itself). Region
  maxima of the two captures are not generally the same physical corner (a quadrant's strongest
  Moravec corner changes with scale and with the box's top face), which this avoids. A window
  should hold one depth: seen from above, the silhouette's top edge at a top corner is the top
  face's far edge, behind the face the point shows, so the points whose window holds a top edge
  of the object (background above object in the mask) are matched on the horizontal gradient
  (``top_edges: vertical``: only vertical edges set their scale).
- ``subtraction`` (Fig. 24): the two thresholded images are XOR-ed; each row of the difference is
  line-scanned for runs, and a run bounded on one side by the old object and on the other by the
  new one gives one edge's old and new position (pixel boundaries, ``u -/+ 0.5``).
  With ``pairing: vertical_edges`` the rows are not paired: once the robot has moved, the same
  row is not the same point (with B = Z2 / 2 the front face of one capture shares no row with the
  other's), so each capture's own vertical silhouette edges are taken by line scan
  (:func:`vertical_edges`: a vertical edge keeps one levelled abscissa on every row it spans) and
  Eq. 8 is applied to the left pair and the right pair. Not in the paper.

Combining: as the stereo stage (:func:`plugins.stereo.range_uncalibrated.combine`).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from nav_core.jit import njit
from pydantic import Field

from nav_core.plugin import Input, OddInt, Output, Plugin, PluginParams
from plugins.stereo.geometry import centred, combine, gap_column, mask_bbox, pixel_scale, region_maxima, untilt_u
from plugins.stereo.range_uncalibrated import free_space
from schemas.messages import Header, Image, InterestPoints, Mask, Message, Odometry, RangeEstimate


@njit(cache=True)
def _line_scan_edges(m1, m2, label, row_step, out):
    """Edge pairs ``out[n] = (u_old, u_new, v)`` from runs of ``m1 XOR m2`` (Fig. 24); returns n.

    A run ``[a, b]`` of differing pixels on a row is kept when one neighbour (``a - 1`` or
    ``b + 1``) is object in both images (the part that did not move) and the run does not touch
    the image border; the edge was then at the run's inner boundary in the image that lacks the
    run and at its outer boundary in the other. Positions are pixel boundaries (``u +/- 0.5``).
    """
    h, w = m1.shape
    n = 0
    for v in range(0, h, row_step):
        r1 = m1[v]
        r2 = m2[v]
        u = 0
        while u < w:
            o1 = (r1[u] != 0) if label == 0 else (r1[u] == label)
            o2 = (r2[u] != 0) if label == 0 else (r2[u] == label)
            if o1 == o2:
                u += 1
                continue
            a = u
            grew = o2
            while u < w:
                p1 = (r1[u] != 0) if label == 0 else (r1[u] == label)
                p2 = (r2[u] != 0) if label == 0 else (r2[u] == label)
                if p1 == p2 or p2 != grew:
                    break
                u += 1
            b = u - 1
            if a == 0 or b == w - 1 or n >= out.shape[0]:
                continue
            la1 = (r1[a - 1] != 0) if label == 0 else (r1[a - 1] == label)
            la2 = (r2[a - 1] != 0) if label == 0 else (r2[a - 1] == label)
            rb1 = (r1[b + 1] != 0) if label == 0 else (r1[b + 1] == label)
            rb2 = (r2[b + 1] != 0) if label == 0 else (r2[b + 1] == label)
            inner_right = rb1 and rb2  # object continues right of the run: a left edge
            inner_left = la1 and la2  # object continues left of the run: a right edge
            if inner_right == inner_left:
                continue
            inner = b + 0.5 if inner_right else a - 0.5
            outer = a - 0.5 if inner_right else b + 0.5
            # grown object: the old edge is at the inner boundary, the new at the outer one
            out[n, 0] = inner if grew else outer
            out[n, 1] = outer if grew else inner
            out[n, 2] = v
            n += 1
    return n


def edge_pairs(mask1: np.ndarray, mask2: np.ndarray, label: int = 0, row_step: int = 1) -> np.ndarray:
    """Corresponding edge abscissae of two thresholded captures by subtraction (Fig. 24).

    Parameters
    ----------
    mask1, mask2 : (H, W) uint8
        Thresholded images of the first and second capture.
    label : int
        Object label (0 = any non-zero pixel).
    row_step : int
        Scan every ``row_step``-th row.

    Returns
    -------
    (N, 3) float64
        ``(u_first, u_second, v)`` per edge crossing (px, pixel-boundary positions).

    Examples
    --------
    >>> a = np.zeros((4, 20), np.uint8); a[:, 8:12] = 255
    >>> b = np.zeros((4, 20), np.uint8); b[:, 6:14] = 255
    >>> edge_pairs(a, b)[:2].tolist()
    [[7.5, 5.5, 0.0], [11.5, 13.5, 0.0]]
    """
    m1 = np.ascontiguousarray(mask1, np.uint8)
    m2 = np.ascontiguousarray(mask2, np.uint8)
    if m1.shape != m2.shape or m1.ndim != 2:
        raise ValueError(f"masks must be equal (H, W) images, got {m1.shape} and {m2.shape}")
    out = np.empty((8 * m1.shape[0], 3), np.float64)
    n = _line_scan_edges(m1, m2, int(label), max(int(row_step), 1), out)
    return out[:n].copy()


def _longest_flat_run(a: np.ndarray, v: np.ndarray, tol: float) -> tuple[int, int]:
    """``(i, j)``: the longest slice of consecutive rows ``v[i:j]`` over which ``a`` spans at most
    ``tol`` (two pointers with running max/min deques, O(n))."""
    from collections import deque

    best = (0, 0)
    i = 0
    hi: deque = deque()
    lo: deque = deque()
    for j in range(len(a)):
        if j and v[j] != v[j - 1] + 1:  # a gap in the rows: a new run
            i = j
            hi.clear()
            lo.clear()
        while hi and a[hi[-1]] <= a[j]:
            hi.pop()
        hi.append(j)
        while lo and a[lo[-1]] >= a[j]:
            lo.pop()
        lo.append(j)
        while a[hi[0]] - a[lo[0]] > tol:
            i += 1
            while hi[0] < i:
                hi.popleft()
            while lo[0] < i:
                lo.popleft()
        if j + 1 - i > best[1] - best[0]:
            best = (i, j + 1)
    return best


def vertical_edges(mask: np.ndarray, label: int, width: int, height: int, k: float, tilt_rad: float = 0.0,
                   tol_px: float = 1.0, min_rows: int = 3) -> np.ndarray:
    """The left and right vertical silhouette edge of one thresholded capture, by line scan.

    A vertical edge of the object has one levelled abscissa (:func:`untilt_u`) on every row it
    spans, while the top face's receding edges drift: per side, the edge is the longest run of
    consecutive rows whose first (last) object pixel boundary stays within ``tol_px`` levelled,
    rows touching the image border left out.

    Returns
    -------
    (2, 3) float64
        Per side (left, right): ``(levelled u, image u, middle row v)`` of that run (pixel
        boundaries, ``u -/+ 0.5``); NaN where no run has ``min_rows`` rows.
    """
    m = np.asarray(mask)
    obj = (m == label) if label else (m != 0)
    out = np.full((2, 3), np.nan)
    rows = np.flatnonzero(obj.any(axis=1))
    if rows.size == 0:
        return out
    sub = obj[rows]
    first = sub.argmax(axis=1)
    last = m.shape[1] - 1 - sub[:, ::-1].argmax(axis=1)
    for side, (col, border, half) in enumerate(((first, first == 0, -0.5), (last, last == m.shape[1] - 1, 0.5))):
        v = rows[~border]
        raw = col[~border] + half
        a = untilt_u(raw, v.astype(np.float64), width, height, k, tilt_rad)
        i, j = _longest_flat_run(a, v, tol_px)
        if j - i >= min_rows:
            out[side] = (float(np.median(a[i:j])), float(np.median(raw[i:j])), float(v[(i + j - 1) // 2]))
    return out


def depth_from_motion(
    u1: np.ndarray, u2: np.ndarray, baseline_m: float, width: int, min_shift_px: float = 0.5,
    lateral_m: float = 0.0, f_px: float | None = None,
) -> np.ndarray:
    """Depth at the *second* capture, ``Z - B`` with ``Z = x_p2 B / (x_p2 - x_p1)`` (Eq. 8/18), m.

    Parameters
    ----------
    u1, u2 : (N,) float
        Abscissa (px) of the same point in the first and second capture.
    baseline_m : float
        Distance driven straight toward the scene between the captures (m).
    width : int
        Image width (px).
    min_shift_px : float
        Points that moved less than this outward (px) are NaN (ill-conditioned near the centre).
    lateral_m : float
        Sideways travel of the camera between the captures, left positive (m), in the second
        capture's axes; 0 is the paper's straight drive. Then ``Z2 = (x_p1 B + f L) / (x_p2 - x_p1)``
        (the same ray intersection as Eq. 8 with the first camera centre at ``(-B, -L)``).
    f_px : float
        Focal length in px (``1 / k``), needed when ``lateral_m`` is not 0.

    Examples
    --------
    >>> round(float(depth_from_motion(np.array([200.0]), np.array([220.0]), 0.5, 320)[0]), 3)
    1.012
    """
    x1, x2 = centred(u1, width), centred(u2, width)
    if lateral_m:
        if f_px is None:
            raise ValueError("depth_from_motion: f_px is needed with lateral_m")
        shift = x2 - x1
        with np.errstate(divide="ignore", invalid="ignore"):
            z2 = (x1 * baseline_m + f_px * lateral_m) / shift
        ok = np.isfinite(z2) & (np.abs(shift) >= min_shift_px) & (z2 > 0)
        return np.where(ok, z2, np.nan)
    shift = x2 - x1
    outward = np.sign(x2) * shift
    with np.errstate(divide="ignore", invalid="ignore"):
        z = x2 * baseline_m / shift
    ok = np.isfinite(z) & (outward >= min_shift_px) & (np.sign(x1) == np.sign(x2)) & (z > baseline_m)
    return np.where(ok, z - baseline_m, np.nan)


class Monocular(Plugin):
    """Range from one camera and odometry, stereo from motion (Tsalatsanis 2007, Eq. 8/18, §6).

    Keeps the previous capture (its region maxima or mask) with the odometry at that capture;
    when the robot has since moved forward by ``B >= min_baseline_m`` it reports the depth at the
    current capture and the current capture becomes the reference. With ``derotate`` (interest
    points) the odometry's heading change and sideways travel between the captures are undone
    (rotation about the camera centre, then the ray intersection with the first camera at
    ``(-B, -L)``), so the robot may turn while it measures; otherwise, as in the paper, a turn
    larger than ``max_turn_rad`` restarts from the current capture. Until then it reports
    ``valid=False`` with the reason.
    """

    class Params(PluginParams):
        method: Literal["interest_points", "subtraction"] = Field(
            "interest_points", description="interest_points: pair Moravec region maxima; subtraction: XOR + line scan (Fig. 24)"
        )
        min_baseline_m: float = Field(0.1, gt=0, description="straight travel needed between two captures, m")
        max_turn_rad: float = Field(0.02, ge=0, description="largest heading change between captures without derotation, rad (paper: none)")
        derotate: bool = Field(True, description="interest_points: undo the odometry heading change between captures on the first capture's points (rotation about the camera centre), so the robot need not drive dead straight; the paper drives straight")
        max_derotate_rad: float = Field(0.35, ge=0, description="largest heading change that derotation accepts, rad")
        min_shift_px: float = Field(0.5, ge=0, description="smallest outward image motion of a point, px")
        hfov_rad: float | None = Field(None, gt=0, lt=math.pi, description="horizontal FOV, rad; None = profile (paper: 48.8 deg)")
        width: int | None = Field(None, ge=1, description="image width, px; None = the mask's width")
        combine: Literal["single", "edges", "auto"] = Field(
            "auto", description="combining rule (§3.8), as stereo.range's: single, edges, or auto (edges when the "
            "second capture's mask holds two objects side by side, split_gap_px apart)")
        split_gap_px: int = Field(3, ge=1, description="combine: auto: object-free columns (px) between two objects")
        label: int = Field(0, ge=0, le=255, description="object label; 0 = any non-zero")
        row_step: int = Field(1, ge=1, description="subtraction: scan every n-th row")
        pairing: Literal["rows", "vertical_edges"] = Field(
            "rows", description="subtraction: rows = Eq. 8 on the two captures' edges of the same row (Fig. 24); "
            "vertical_edges = Eq. 8 on each capture's own vertical silhouette edges (not in the paper: once the robot "
            "has moved the same row is not the same point, and row pairs mix the front face of one capture with the "
            "top face of the other)")
        tilt_rad: float | None = Field(None, gt=-0.5 * math.pi, lt=0.5 * math.pi,
                                       description="downward camera pitch, rad; None = profile camera.tilt_rad (0 if absent); paper: 0")
        refine: Literal["none", "radial"] = Field(
            "none", description="interest_points: none = pair region maxima by region index (paper); radial = re-find each "
                                "second-capture region maximum in the first capture along its epipolar ray from the focus "
                                "of expansion by zero-mean Eq. 6 on the image input's Cb plane (needs the image input)")
        subpixel: bool = Field(False, description="refine=radial: parabolic sub-pixel peak of the correlation over the scale")
        window: OddInt = Field(9, ge=3, description="refine=radial: correlation window side, px, odd (paper Eq. 6: 9)")
        min_scale: float = Field(0.2, gt=0, lt=1, description="refine=radial: smallest Z2 / Z1 searched (B <= 4 Z2)")
        top_edges: Literal["vertical", "all"] = Field(
            "vertical", description="refine=radial: what sets the scale of a point whose window holds a top edge of "
            "the object (a column with background above object in the mask: a top corner): vertical = the vertical "
            "edges only (Eq. 6 on the plane's horizontal gradient); all = the plane itself, as every other point. Seen "
            "from above, the silhouette's top edge there is the top face's far edge, behind the face "
            "the point shows (20 cm box, cameras at 0.6 m: 0.4 m behind, under a pixel at >= 4 m), and it "
            "dominates the radial motion near the image centre: with all the depth came out 2-6 % too large")
        top_width: OddInt = Field(
            7, ge=3, description="refine=radial, top_edges=vertical: window columns of those points (rows: "
            "window). Columns farther from the vertical edge hold the top face's other edges (receding sides, a yawed "
            "box's slanted far edge), at other depths; on the range study's 4 seeds 7 gave a sub-pixel mean signed "
            "error of +0.3 %, 9 of +1.0 %, 5 of +0.1 % with a worse max")
        track_max_travel_m: float = Field(
            1.0, ge=0, description="between two measurements (too short a baseline, a turn), report the last "
            "measured obstacle dead-reckoned by the odometry (method monocular:<method>+tracked) while the object is "
            "still in the mask, the robot has travelled at most this far (path length) and turned at most 90 deg "
            "since; 0 = off (the paper: no range "
            "between measurements, so the robot drove blind while it turned)")

    mask = Input(Mask, sync="capture", description="thresholded image of the current capture")
    points = Input(InterestPoints, sync="capture", required=False, description="Moravec points of the capture")
    odom = Input(Odometry, policy="latest", description="odometry at the capture (latest)")
    image = Input(Image, sync="capture", required=False, description="colour image of the capture (refine=radial)")
    range = Output(RangeEstimate)

    def setup(self) -> None:
        p = self.params
        self._hfov = float(self.ctx.setting(p.hfov_rad, "camera", "hfov_rad"))
        self._prev: dict[str, Any] | None = None
        self._tilt = float(p.tilt_rad if p.tilt_rad is not None else self.ctx.profile("camera", "tilt_rad", 0.0))
        self._track: dict[str, Any] | None = None  # the last measurement, for dead reckoning

    def _capture(self, mask: Mask, points: InterestPoints | None, odom: Odometry,
                 image: Image | None = None) -> dict[str, Any]:
        cap: dict[str, Any] = {"odom": odom, "mask": mask.data}
        if image is not None and self.params.refine == "radial":
            cap["plane"] = cb_plane(image.data)
        if points is not None and len(points.points):
            best = region_maxima(points.points, points.scores, mask.data, points.region, self.params.label)
            cap["regions"] = {r: points.points[i].astype(np.float64) for r, i in enumerate(best) if i >= 0}
        return cap

    def process(self, mask: Mask, odom: Odometry, points: InterestPoints | None = None,
                image: Image | None = None) -> dict[str, Message]:
        if not hasattr(self, "_prev"):
            self.setup()
        p = self.params
        header = Header(seq=mask.header.seq, stamp_ns=mask.header.stamp_ns, frame_id="camera")
        cur = self._capture(mask, points, odom, image)

        def invalid(reason: str) -> dict[str, Message]:
            tracked = self._tracked(mask, odom, reason)
            if tracked is not None:
                return {"range": RangeEstimate(header=header, method=f"monocular:{p.method}+tracked", **tracked)}
            return {"range": RangeEstimate(header=header, method=f"monocular:{p.method}", valid=False, reason=reason)}

        prev = self._prev
        if prev is None:
            self._prev = cur
            return invalid("first capture kept; waiting for the robot to move")
        o1 = prev["odom"]
        dtheta = math.atan2(math.sin(odom.theta - o1.theta), math.cos(odom.theta - o1.theta))
        derot = p.derotate and p.method == "interest_points" and p.refine == "none"
        limit = p.max_derotate_rad if derot else p.max_turn_rad
        if abs(dtheta) > limit:
            self._prev = cur
            return invalid(f"robot turned {dtheta:.3f} rad between captures; restarting")
        # camera centres from odometry and the mount offset; B is the travel along the current axis
        cx = float(self.ctx.profile("camera", "x_m", 0.0))
        c1 = (o1.x + cx * math.cos(o1.theta), o1.y + cx * math.sin(o1.theta))
        c2 = (odom.x + cx * math.cos(odom.theta), odom.y + cx * math.sin(odom.theta))
        b = (c2[0] - c1[0]) * math.cos(odom.theta) + (c2[1] - c1[1]) * math.sin(odom.theta)
        lat = -(c2[0] - c1[0]) * math.sin(odom.theta) + (c2[1] - c1[1]) * math.cos(odom.theta)
        if b < p.min_baseline_m:
            return invalid(f"baseline {b:.3f} m < min_baseline_m {p.min_baseline_m}")
        self._prev = cur
        fields = monocular_range(prev, cur, b, p, self._hfov, dtheta if derot else 0.0, lat if derot else 0.0,
                                 self._tilt)
        if fields.get("valid"):
            fields["free_left_m"], fields["free_right_m"] = mono_free_space(
                mask.data, float(np.min(fields["ranges"])), self._hfov, p.label)
            self._track = {"odom": odom, "last": odom, "travel": 0.0, "turn": 0.0,
                           "ranges": np.asarray(fields["ranges"], float),
                           "lateral": np.asarray(fields["lateral"], float), "seq": mask.header.seq}
        elif self._track is not None:
            return invalid(fields.get("reason", "no measurement"))
        return {"range": RangeEstimate(header=header, method=f"monocular:{p.method}", **fields)}

    def _tracked(self, mask: Mask, odom: Odometry, why: str) -> dict[str, Any] | None:
        """The last measurement's obstacle points moved into the current robot frame by the odometry,
        while the object is in ``mask`` and the travel since is within ``track_max_travel_m``."""
        tr, p = self._track, self.params
        if tr is None or p.track_max_travel_m <= 0:
            return None
        o1, last = tr["odom"], tr["last"]
        # path length and turn since the measurement (odometry at each capture), not the straight line:
        # turning in place or driving back and forth must not keep an old track alive for ever
        tr["travel"] += math.hypot(odom.x - last.x, odom.y - last.y)
        tr["turn"] += abs(math.atan2(math.sin(odom.theta - last.theta), math.cos(odom.theta - last.theta)))
        tr["last"] = odom
        if (tr["travel"] > p.track_max_travel_m or tr["turn"] > 0.5 * math.pi
                or mask_bbox(mask.data, p.label) is None):
            return None
        cx = float(self.ctx.profile("camera", "x_m", 0.0))  # ranges are from the camera, poses of the robot
        ranges, lateral = dead_reckon(tr["ranges"] + cx, tr["lateral"], (o1.x, o1.y, o1.theta),
                                      (odom.x, odom.y, odom.theta))
        ranges = ranges - cx
        ahead = ranges > 0
        if not ahead.any():
            return None
        ranges, lateral = ranges[ahead], lateral[ahead]
        fl, fr = mono_free_space(mask.data, float(ranges.min()), self._hfov, p.label)
        return {"ranges": ranges, "lateral": lateral, "bearings": np.arctan2(lateral, ranges), "valid": True,
                "free_left_m": fl, "free_right_m": fr,
                "reason": f"dead-reckoned from the measurement of seq {tr['seq']} ({why})"}


def dead_reckon(ranges: np.ndarray, lateral: np.ndarray, pose1: tuple[float, float, float],
                pose2: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle points ``(x = ranges, y = lateral)`` of the robot frame at ``pose1`` (odometry
    ``x, y, theta``; m, rad) expressed in the robot frame at ``pose2`` (REP-103, planar).

    Examples
    --------
    >>> dead_reckon(np.array([2.0]), np.array([0.0]), (0, 0, 0), (0.5, 0, 0))
    (array([1.5]), array([0.]))
    """
    x1, y1, t1 = pose1
    x2, y2, t2 = pose2
    wx = x1 + np.cos(t1) * ranges - np.sin(t1) * lateral
    wy = y1 + np.sin(t1) * ranges + np.cos(t1) * lateral
    dx, dy = wx - x2, wy - y2
    return np.cos(t2) * dx + np.sin(t2) * dy, -np.sin(t2) * dx + np.cos(t2) * dy


def mono_free_space(mask: np.ndarray, z_m: float, hfov_rad: float, label: int = 0) -> tuple[float, float]:
    """Free lateral space left and right of the object (Eq. 15-17) seen by one camera (m; NaN
    without the object): the stereo stage's :func:`~plugins.stereo.range_uncalibrated.free_space`
    with the one mask on both sides."""
    return free_space(mask, mask, z_m, z_m, rig="parallel", hfov_rad=hfov_rad, label=label)


def cb_plane(image: np.ndarray) -> np.ndarray:
    """The Cb plane (BT.601 full range, spec atrv.md Eq. 1-2) of a BGR image as float32 (grey: as is).

    Examples
    --------
    >>> float(cb_plane(np.full((1, 1, 3), 128, np.uint8))[0, 0])
    128.0
    """
    img = np.asarray(image)
    if img.ndim == 2:
        return img.astype(np.float32)
    b, g, r = (img[..., i].astype(np.float32) for i in range(3))
    return np.float32(128.0) - 0.168736 * r - 0.331264 * g + 0.5 * b


def _level(u: np.ndarray, v: np.ndarray, width: int, height: int, k: float, tilt_rad: float):
    """Levelled normalised image coordinates ``(X/Z, Y/Z)`` (right, down) of pixels of a camera
    pitched down by ``tilt_rad`` (the inverse of :func:`_unlevel`)."""
    xn, yn = k * centred(u, width), k * centred(v, height)
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    den = c - yn * s
    return xn / den, (yn * c + s) / den


def _unlevel(a: np.ndarray, b: np.ndarray, width: int, height: int, k: float, tilt_rad: float):
    """Pixel ``(u, v)`` of the levelled normalised coordinates ``(a, b)`` (see :func:`_level`)."""
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    zn = b * s + c
    return a / zn / k + 0.5 * (width - 1), (b * c - s) / zn / k + 0.5 * (height - 1)


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` at float pixel positions (NaN outside the image)."""
    h, w = img.shape
    u0, v0 = np.floor(u), np.floor(v)
    ok = (u0 >= 0) & (v0 >= 0) & (u0 < w - 1) & (v0 < h - 1)
    iu, iv = np.where(ok, u0, 0).astype(np.intp), np.where(ok, v0, 0).astype(np.intp)
    fu, fv = u - iu, v - iv
    out = (img[iv, iu] * (1 - fu) * (1 - fv) + img[iv, iu + 1] * fu * (1 - fv)
           + img[iv + 1, iu] * (1 - fu) * fv + img[iv + 1, iu + 1] * fu * fv)
    return np.where(ok, out, np.nan)


def horizontal_gradient(plane: np.ndarray) -> np.ndarray:
    """Central difference of a plane along u (0 in the first and the last column): the vertical
    edges only, a horizontal edge gives 0.

    Examples
    --------
    >>> horizontal_gradient(np.array([[0.0, 0.0, 2.0, 2.0]])).tolist()
    [[0.0, 1.0, 1.0, 0.0]]
    """
    p = np.asarray(plane, np.float64)
    g = np.zeros_like(p)
    g[:, 1:-1] = 0.5 * (p[:, 2:] - p[:, :-2])
    return g


def radial_match(plane1: np.ndarray, plane2: np.ndarray, points2: np.ndarray, hfov_rad: float,
                 tilt_rad: float = 0.0, window: int = 9, min_scale: float = 0.2,
                 subpixel: bool = True, vertical: np.ndarray | None = None,
                 vertical_width: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Re-find second-capture points in the first capture along their radial epipolar lines.

    For a straight drive toward the scene (the paper's monocular set-up) a point at levelled
    normalised coordinates ``(a, b)`` in the second capture was at ``s (a, b)`` in the first, with
    ``s = Z2 / Z1`` in ``(0, 1)``. The ``window`` x ``window`` patch of ``plane2`` around each point
    is compared by zero-mean Eq. 6 (normalised cross-correlation) with ``plane1`` sampled
    bilinearly at the scaled positions of the same pixels, for ``s`` in steps that move the point
    by 1 px; the best ``s`` (refined by a parabola through the peak and its neighbours when
    ``subpixel``) is returned. Tsalatsanis 2007 Eq. 6 and Eq. 8/18; spec atrv.md §Correspondence.

    Parameters
    ----------
    plane1, plane2 : (H, W) float
        One image plane (e.g. :func:`cb_plane`) of the first and the second capture.
    points2 : (N, 2) float
        ``(u, v)`` of the points in the second capture (px).
    hfov_rad : float
        Horizontal field of view (rad).
    tilt_rad : float
        Downward camera pitch (rad).
    window : int
        Correlation window side (px).
    min_scale : float
        Smallest ``s`` searched.
    subpixel : bool
        Parabolic peak of the correlation over ``s``.
    vertical : (N,) bool or None
        Points matched on :func:`horizontal_gradient` of the planes, so that only vertical edges set
        their scale: a window that holds edges at two depths (a box's top corner seen from above:
        its horizontal edge is the top face's far edge, its vertical edge the front face's) is
        otherwise matched on the mix.
    vertical_width : int or None
        Window columns of the ``vertical`` points (its rows stay ``window``); None = ``window``.

    Returns
    -------
    scale : (N,) float64
        ``s = Z2 / Z1`` (NaN where no peak inside the search range, or too near the focus of
        expansion for 1 px of motion).
    score : (N,) float64
        The correlation at the peak.

    Examples
    --------
    >>> yy, xx = np.mgrid[0:60, 0:80].astype(np.float64)
    >>> p1 = np.exp(-((xx - 52.5) ** 2 + (yy - 29.5) ** 2) / 8.0)
    >>> p2 = np.exp(-((xx - 62.5) ** 2 + (yy - 29.5) ** 2) / 8.0)
    >>> s, _ = radial_match(p1, p2, np.array([[62.5, 29.5]]), 1.0)
    >>> round(float(s[0]), 2)
    0.57
    """
    p1 = np.asarray(plane1, np.float64)
    p2 = np.asarray(plane2, np.float64)
    pts = np.asarray(points2, np.float64).reshape(-1, 2)
    vert = np.zeros(len(pts), bool) if vertical is None else np.asarray(vertical, bool).reshape(-1)
    if vert.shape != (len(pts),):
        raise ValueError(f"radial_match: vertical has {vert.size} flags for {len(pts)} points")
    g1, g2 = (horizontal_gradient(p1), horizontal_gradient(p2)) if vert.any() else (p1, p2)
    h, w = p2.shape
    k = pixel_scale(hfov_rad, w)
    half = int(window) // 2
    offsets = []  # (du, dv) of the window's pixels: plane points, vertical points
    for hu in (half, half if vertical_width is None else int(vertical_width) // 2):
        dv, du = np.mgrid[-half:half + 1, -hu:hu + 1]
        offsets.append((du.ravel().astype(np.float64), dv.ravel().astype(np.float64)))
    scale = np.full(len(pts), np.nan)
    score = np.full(len(pts), np.nan)
    for i, (u, v) in enumerate(pts):
        f1, f2 = (g1, g2) if vert[i] else (p1, p2)
        du, dv = offsets[int(vert[i])]
        uu, vv = u + du, v + dv
        g = _bilinear(f2, uu, vv)
        if not np.isfinite(g).all():
            continue
        g = g - g.mean()
        gn = math.sqrt(float(g @ g))
        a, b = _level(uu, vv, w, h, k, tilt_rad)
        r_px = math.hypot(float(_level(np.array([u]), np.array([v]), w, h, k, tilt_rad)[0][0]),
                          float(_level(np.array([u]), np.array([v]), w, h, k, tilt_rad)[1][0])) / k
        if r_px < 1.0 or gn == 0:
            continue
        steps = np.arange(1.0, (1.0 - min_scale) * r_px + 1e-9, 1.0)
        if steps.size < 3:
            continue
        ss = 1.0 - steps / r_px
        u1, v1 = _unlevel(ss[:, None] * a[None], ss[:, None] * b[None], w, h, k, tilt_rad)
        f = _bilinear(f1, u1, v1)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = f - np.mean(f, axis=1, keepdims=True)  # rows with a sample outside the image stay NaN
            num = f @ g
            den = np.sqrt(np.sum(f * f, axis=1)) * gn
            r = np.where(np.isfinite(num) & (den > 0), num / den, -np.inf)
        j = int(np.argmax(r))
        if not np.isfinite(r[j]) or j == 0 or j == r.size - 1:
            continue
        off = 0.0
        if subpixel:
            c0, c1, c2 = r[j - 1], r[j], r[j + 1]
            d = c0 - 2 * c1 + c2
            off = 0.5 * (c0 - c2) / d if np.isfinite(c0) and np.isfinite(c2) and d < 0 else 0.0
        scale[i] = 1.0 - (steps[j] + off) / r_px
        score[i] = r[j]
    return scale, score


def holds_top_edge(mask: np.ndarray, points: np.ndarray, window: int, label: int = 0) -> np.ndarray:
    """(N,) bool: the ``window`` x ``window`` box around each point holds a top edge of the object,
    a column in which a background pixel lies right above an object pixel (a top corner's window;
    not one on a vertical side, at a bottom corner or inside the object).

    Examples
    --------
    >>> m = np.zeros((20, 20), np.uint8); m[5:15, 5:15] = 100
    >>> holds_top_edge(m, np.array([[5.0, 5.0], [5.0, 10.0], [10.0, 14.0]]), 5).tolist()
    [True, False, False]
    """
    m = np.asarray(mask)
    obj = (m == label) if label else (m != 0)
    h, w = obj.shape
    half = int(window) // 2
    out = np.zeros(len(points), bool)
    for i, (u, v) in enumerate(np.asarray(points, np.float64).reshape(-1, 2)):
        iu, iv = int(round(u)), int(round(v))
        win = obj[max(iv - half, 0): min(iv + half + 1, h), max(iu - half, 0): min(iu + half + 1, w)]
        out[i] = bool((~win[:-1] & win[1:]).any())
    return out


def derotate_u(u: np.ndarray, dtheta: float, width: int, hfov_rad: float) -> np.ndarray:
    """Where a point seen at abscissa ``u`` would appear after the camera yawed by ``dtheta``.

    Pure rotation about the camera centre (CCW positive, REP-103): the bearing ``atan(-x_p k)``
    of the point drops by ``dtheta``; ``x_p = u - (W - 1) / 2`` and ``k = (2 / W) tan(HFOV / 2)``.

    Examples
    --------
    >>> float(derotate_u(np.array([159.5]), 0.0, 320, 0.85)[0])
    159.5
    """
    k = pixel_scale(hfov_rad, width)
    bearing = np.arctan(-k * centred(np.asarray(u, np.float64), width))
    return -np.tan(bearing - dtheta) / k + (width - 1) / 2.0


def _apart(cur: dict[str, Any], p: Any, w: int, hgt: int, kk: float, tilt_rad: float) -> float | None:
    """combine: auto / edges: the levelled column (as the measurements' u) of the gap between two
    objects side by side in the second capture's mask (§3.8's two obstacles), or None."""
    if p.combine == "single":
        return None
    g = gap_column(cur["mask"], p.label, p.split_gap_px)
    box = mask_bbox(cur["mask"], p.label)
    if g is None or box is None:
        return None
    v = np.array([0.5 * (box[1] + box[3])])
    return float(untilt_u(np.array([g]), v, w, hgt, kk, tilt_rad)[0])


def monocular_range(prev: dict[str, Any], cur: dict[str, Any], baseline_m: float, p: Any, hfov_rad: float,
                    dtheta: float = 0.0, lateral_m: float = 0.0, tilt_rad: float = 0.0) -> dict[str, Any]:
    """RangeEstimate fields from two captures (see :class:`Monocular`); never raises on bad data.

    ``dtheta`` (rad) is the heading change between the captures, undone on the first capture's
    points before Eq. 8, and ``lateral_m`` the sideways travel (both 0 for the paper's straight
    drive). A camera pitched down by ``tilt_rad`` is levelled first (:func:`untilt_u`).
    """
    w = int(p.width or cur["mask"].shape[1])
    hgt = int(cur["mask"].shape[0])
    kk = pixel_scale(hfov_rad, w)
    if p.method == "subtraction" and p.pairing == "vertical_edges":
        e1 = vertical_edges(prev["mask"], p.label, w, hgt, kk, tilt_rad)
        e2 = vertical_edges(cur["mask"], p.label, w, hgt, kk, tilt_rad)
        both = np.isfinite(e1[:, 0]) & np.isfinite(e2[:, 0])
        u1, u2 = e1[both, 0], e2[both, 0]
    elif p.method == "subtraction":
        pairs = edge_pairs(prev["mask"], cur["mask"], p.label, p.row_step)
        u1 = untilt_u(pairs[:, 0], pairs[:, 2], w, hgt, kk, tilt_rad)
        u2 = untilt_u(pairs[:, 1], pairs[:, 2], w, hgt, kk, tilt_rad)
    elif p.refine == "radial":
        if "plane" not in prev or "plane" not in cur:
            return {"valid": False, "reason": "refine=radial needs the image input of both captures"}
        r2 = cur.get("regions", {})
        if not r2:
            return {"valid": False, "reason": "no region maxima in the second capture"}
        pts2 = np.array([r2[r] for r in sorted(r2)], np.float64)
        sc, _ = radial_match(prev["plane"], cur["plane"], pts2, hfov_rad, tilt_rad, p.window, p.min_scale,
                             p.subpixel,
                             holds_top_edge(cur["mask"], pts2, p.window, p.label) if p.top_edges == "vertical" else None,
                             p.top_width)
        a2, b2 = _level(pts2[:, 0], pts2[:, 1], w, hgt, kk, tilt_rad)
        with np.errstate(invalid="ignore"):
            shift = (1.0 - sc) * np.hypot(a2, b2) / kk  # radial image motion, px
            z = np.where(np.isfinite(sc) & (shift >= p.min_shift_px), baseline_m * sc / (1.0 - sc), np.nan)
        u2 = untilt_u(pts2[:, 0], pts2[:, 1], w, hgt, kk, tilt_rad)
        ok = np.isfinite(z)
        if not ok.any():
            return {"valid": False, "reason": f"no radial match among {z.size} points"}
        y = -a2[ok] * z[ok]
        ranges, lateral = combine(z[ok], y, u2[ok], p.combine, _apart(cur, p, w, hgt, kk, tilt_rad))
        return {"ranges": ranges, "lateral": lateral, "bearings": np.arctan2(lateral, ranges), "valid": True,
                "depths": z, "reason": f"baseline {baseline_m:.3f} m, {int(ok.sum())} radial matches"}
    else:
        r1, r2 = prev.get("regions", {}), cur.get("regions", {})
        common = sorted(set(r1) & set(r2))
        u1 = untilt_u(np.array([r1[r][0] for r in common], np.float64),
                      np.array([r1[r][1] for r in common], np.float64), w, hgt, kk, tilt_rad)
        u2 = untilt_u(np.array([r2[r][0] for r in common], np.float64),
                      np.array([r2[r][1] for r in common], np.float64), w, hgt, kk, tilt_rad)
        if dtheta and u1.size:
            u1 = derotate_u(u1, dtheta, w, hfov_rad)
    if u1.size == 0:
        return {"valid": False, "reason": f"no corresponding points between the captures ({p.method})"}
    z = depth_from_motion(u1, u2, baseline_m, w, p.min_shift_px, lateral_m, 1.0 / pixel_scale(hfov_rad, w))
    ok = np.isfinite(z)
    if not ok.any():
        return {"valid": False, "reason": f"no valid depth among {z.size} points (too little image motion)"}
    k = pixel_scale(hfov_rad, w)
    y = -k * centred(u2[ok], w) * z[ok]
    if p.method == "subtraction":
        # many rows per edge: a median per edge side is the robust equivalent of the region rule
        split = 0.5 * (u2[ok].min() + u2[ok].max())
        sides = [s for s in (u2[ok] < split, u2[ok] >= split) if s.any()]
        zs = np.array([np.median(z[ok][s]) for s in sides])
        ys = np.array([np.median(y[s]) for s in sides])
        us = np.array([np.median(u2[ok][s]) for s in sides])
        ranges, lateral = combine(zs, ys, us, p.combine, _apart(cur, p, w, hgt, kk, tilt_rad))
    else:
        ranges, lateral = combine(z[ok], y, u2[ok], p.combine, _apart(cur, p, w, hgt, kk, tilt_rad))
    depths = np.zeros(0) if p.method == "subtraction" else z  # subtraction: medians of many rows per edge
    return {"ranges": ranges, "lateral": lateral, "bearings": np.arctan2(lateral, ranges), "valid": True,
            "depths": depths, "reason": f"baseline {baseline_m:.3f} m"}


def warmup() -> None:
    """Compile (or load from the cache) the line-scan and column-gap kernels once on tiny inputs."""
    a = np.zeros((4, 20), np.uint8)
    a[:, 8:12] = 255
    edge_pairs(a, np.roll(a, 1, axis=1))
    gap_column(a)
