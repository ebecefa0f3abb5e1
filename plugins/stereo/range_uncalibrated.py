"""Range from two uncalibrated cameras: parallel (Eq. 9) and toed-in (Eq. 10-12) rigs.

Tsalatsanis, Valavanis, Tsourveloudis (2007), §3.8 and §4 (Eq. 7, 9-12, 15-17); spec ``atrv.md``
§Distance. Only the image width ``W``, the horizontal field of view and the baseline ``B`` are
known. With ``x_p = u - (W - 1) / 2`` the centred abscissa (px, right positive) and
``k = (2 / W) tan(hfov / 2)``:

- Eq. 7, lateral offset from a camera's axis: ``X = k x_p Z``.
- Eq. 9, parallel rig (left = 1): ``Z = B / (k (x_p1 - x_p2))``.
- Eq. 10-12, both cameras turned inward by ``alpha``, ``C = k x_p1``, ``D = k x_p2``:
  ``Z = B [cos^2 a + (D - C) sin a cos a - C D sin^2 a] / [(C - D) cos 2a + (1 + C D) sin 2a]``
  (the paper's Eq. 10 with numerator and denominator negated, as the spec corrects it; it is the
  intersection of ``X / Z = tan(atan C + a)`` and ``(X - B) / Z = tan(atan D - a)``).

Outputs follow REP-103 in the rig frame (origin midway between the cameras): ``ranges`` are the
depths Z (m) along the robot's x axis, ``lateral`` the y offsets (m, left positive), ``bearings``
``atan2(y, Z)``.

Combining (§3.8): ``single`` (one obstacle) drops the smallest and the largest measurement and
averages the rest (exactly the paper's rule for its four region pairs; 1-2 measurements are just
averaged); ``edges`` (two obstacles, or one at an angle) gives two values, the averages of the
measurements on the left and on the right vertical edge (split at the middle of the right-image
u range of the points; quadrants 0/2 and 1/3 of the region method).

Free space (Eq. 15-17), from the object's first / last pixel column ``u_first``, ``u_last``:
``X_left = k u_first Z``, ``X_right = k (W - 1 - u_last) Z``. Toed-in rig: the left length from
the right camera and the right length from the left camera (§4). Parallel rig
(**interpretation**, the paper does not say): the left length from the left camera and the right
length from the right camera, the camera displaced toward that side.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from nav_core.plugin import Input, Output, Plugin, PluginParams
from plugins.stereo.geometry import centred, combine, gap_column, mask_bbox, objects_apart, pixel_scale, untilt_u
from schemas.messages import Correspondences, Header, Message, RangeEstimate, StereoMasks


def depth_parallel(xp1: np.ndarray, xp2: np.ndarray, baseline_m: float, k: float) -> np.ndarray:
    """Depth of a parallel rig, Eq. 9: ``Z = B / (k (x_p1 - x_p2))`` (m; NaN for disparity <= 0).

    Parameters
    ----------
    xp1, xp2 : (N,) float
        Centred abscissae (px) in the left (1) and right (2) image.
    baseline_m : float
        Distance between the optical centres B (m).
    k : float
        :func:`pixel_scale`.

    Examples
    --------
    >>> float(depth_parallel(np.array([10.0]), np.array([0.0]), 0.45, pixel_scale(np.deg2rad(48.8), 320))[0])
    15.8...
    """
    d = np.asarray(xp1, np.float64) - np.asarray(xp2, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = baseline_m / (k * d)
    return np.where(d > 0, z, np.nan)


def depth_toed_in(xp1: np.ndarray, xp2: np.ndarray, baseline_m: float, k: float, alpha_rad: float) -> np.ndarray:
    """Depth of a rig whose cameras are each turned inward by ``alpha``, Eq. 10-12 (m).

    ``Z = B [cos^2 a + (D - C) sin a cos a - C D sin^2 a] / [(C - D) cos 2a + (1 + C D) sin 2a]``
    with ``C = k x_p1``, ``D = k x_p2`` (spec atrv.md §Distance, the corrected sign). NaN where the
    rays do not meet in front of the rig. Reduces to :func:`depth_parallel` at ``alpha = 0``.
    """
    c = k * np.asarray(xp1, np.float64)
    d = k * np.asarray(xp2, np.float64)
    ca, sa = math.cos(alpha_rad), math.sin(alpha_rad)
    num = ca * ca + (d - c) * sa * ca - c * d * sa * sa
    den = (c - d) * math.cos(2 * alpha_rad) + (1 + c * d) * math.sin(2 * alpha_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = baseline_m * num / den
    ok = (den > 0) & (num > 0) & (np.abs(np.arctan(c) + alpha_rad) < 0.5 * math.pi)
    return np.where(ok, z, np.nan)


def triangulate(
    left_uv: np.ndarray,
    right_uv: np.ndarray,
    *,
    rig: Literal["parallel", "toed_in"],
    baseline_m: float,
    hfov_rad: float,
    width: int,
    toe_in_rad: float = 0.0,
    tilt_rad: float = 0.0,
    height: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth Z and lateral y of matched points (Eq. 7, 9, 10-12).

    Parameters
    ----------
    left_uv, right_uv : (N, 2) float
        Matched pixels ``(u, v)`` in the left and right image.
    rig : ``"parallel"`` or ``"toed_in"``
    baseline_m : float
        Camera baseline B (m). Paper: 0.45.
    hfov_rad : float
        Horizontal field of view (rad). Paper: 2 x 24.4 deg.
    width : int
        Image width W (px). Paper: 320.
    toe_in_rad : float
        Inward rotation of each camera for ``toed_in`` (rad). Paper: 12 deg.
    tilt_rad : float
        Downward pitch of both cameras (rad; the profile's ``camera.tilt_rad``), applied after the
        toe-in (yaw about the vertical, then pitch in the camera frame). Eq. 9-12 need the tangent
        of each ray's *horizontal* bearing, which for a pitched camera is
        ``C' = k x_p / (cos t - k y_p sin t)`` with ``y_p = v - (H - 1) / 2`` (down positive, square
        pixels) instead of ``C = k x_p``; at ``t = 0`` this is the paper's equation. Paper: 0.
    height : int
        Image height H (px), needed when ``tilt_rad`` is not 0.

    Returns
    -------
    z : (N,) float64
        Depth (m) along the robot's x axis; NaN where invalid (non-positive disparity, NaN input).
    y : (N,) float64
        Lateral offset (m, REP-103 left positive) from the rig's midpoint:
        ``B / 2 - Z tan(atan C + alpha)`` (Eq. 7 seen from the left camera).

    Examples
    --------
    >>> z, y = triangulate(np.array([[169.5, 0]]), np.array([[159.5, 0]]), rig="parallel",
    ...                    baseline_m=0.45, hfov_rad=np.deg2rad(48.8), width=320)
    >>> round(float(z[0]), 3), round(float(y[0]), 3)
    (15.872, -0.225)
    """
    lp = np.asarray(left_uv, np.float64).reshape(-1, 2)
    rp = np.asarray(right_uv, np.float64).reshape(-1, 2)
    k = pixel_scale(hfov_rad, width)
    xp1, xp2 = centred(lp[:, 0], width), centred(rp[:, 0], width)
    if tilt_rad:
        if not height:
            raise ValueError("triangulate: the image height is needed to undo a camera tilt")
        xp1 = centred(untilt_u(lp[:, 0], lp[:, 1], width, height, k, tilt_rad), width)
        xp2 = centred(untilt_u(rp[:, 0], rp[:, 1], width, height, k, tilt_rad), width)
    alpha = float(toe_in_rad) if rig == "toed_in" else 0.0
    if rig == "parallel":
        z = depth_parallel(xp1, xp2, baseline_m, k)
    elif rig == "toed_in":
        z = depth_toed_in(xp1, xp2, baseline_m, k, alpha)
    else:
        raise ValueError(f"rig must be 'parallel' or 'toed_in', got {rig!r}")
    x_left = z * np.tan(np.arctan(k * xp1) + alpha)
    return z, 0.5 * baseline_m - x_left


def free_space(
    left_mask: np.ndarray,
    right_mask: np.ndarray,
    z_left: float,
    z_right: float,
    *,
    rig: Literal["parallel", "toed_in"],
    hfov_rad: float,
    label: int = 0,
) -> tuple[float, float]:
    """Free lateral space left and right of the obstacle, Eq. 15-17 (m; NaN without an object).

    ``X_left = k (u_first - 0) Z_left`` and ``X_right = k (W - 1 - u_last) Z_right`` with the
    object's first / last pixel column; toed-in rig: left from the right camera's mask, right from
    the left camera's (§4); parallel: left from the left mask, right from the right mask
    (interpretation, see the module docstring).
    """
    src_left, src_right = (right_mask, left_mask) if rig == "toed_in" else (left_mask, right_mask)
    out = []
    for mask, z, side in ((src_left, z_left, "left"), (src_right, z_right, "right")):
        w = mask.shape[1]
        bbox = mask_bbox(mask, label)
        if bbox is None or not math.isfinite(z):
            out.append(float("nan"))
            continue
        k = pixel_scale(hfov_rad, w)
        px = bbox[0] if side == "left" else (w - 1 - bbox[2])
        out.append(k * px * z)
    return out[0], out[1]


def estimate_range(
    left_uv: np.ndarray,
    right_uv: np.ndarray,
    *,
    rig: Literal["parallel", "toed_in"],
    baseline_m: float,
    hfov_rad: float,
    width: int,
    toe_in_rad: float = 0.0,
    tilt_rad: float = 0.0,
    height: int | None = None,
    mode: Literal["single", "edges", "auto"] = "single",
    left_mask: np.ndarray | None = None,
    right_mask: np.ndarray | None = None,
    label: int = 0,
    split_gap_px: int = 3,
    split_u: float | None = None,
) -> dict[str, Any]:
    """The whole range stage as a pure function: the fields of a :class:`RangeEstimate`.

    Invalid input (no pairs, NaN, non-positive disparity, rays not meeting) never raises: it gives
    ``valid=False`` with a ``reason``. See :func:`triangulate`, :func:`combine`, :func:`free_space`.

    ``split_u``: the right-image column at which the interest points were split between two objects
    (``Correspondences.split_u``). Given, ``edges`` and ``auto`` split there; otherwise ``auto`` looks
    for two objects in the masks itself (``split_gap_px``).

    References
    ----------
    Tsalatsanis 2007, Eq. 7, 9-12, 15-17 and §3.8's combining rule; spec atrv.md §Distance.
    """
    lp = np.asarray(left_uv, np.float64).reshape(-1, 2)
    rp = np.asarray(right_uv, np.float64).reshape(-1, 2)
    if lp.shape[0] == 0 or lp.shape[0] != rp.shape[0]:
        return {"valid": False, "reason": f"no correspondences ({lp.shape[0]} left, {rp.shape[0]} right points)"}
    if tilt_rad and not height:
        return {"valid": False, "reason": "image height unknown: needed to undo the camera tilt"}
    z, y = triangulate(lp, rp, rig=rig, baseline_m=baseline_m, hfov_rad=hfov_rad, width=width, toe_in_rad=toe_in_rad,
                       tilt_rad=tilt_rad, height=height)
    ok = np.isfinite(z) & np.isfinite(y) & (z > 0)
    if not ok.any():
        return {"valid": False, "reason": f"no valid depth among {z.size} pairs (NaN or non-positive disparity)"}
    # auto: two values when both cameras see two objects side by side (§3.8: "two obstacles"),
    # split at the gap in the right image (whose columns rp holds): where the interest points were
    # split if they were (each object's pairs are then its own), else where the masks show one
    if split_u is not None and not math.isfinite(split_u):
        split_u = None
    if split_u is None and mode in ("auto", "edges") and left_mask is not None and right_mask is not None \
            and objects_apart(left_mask, label, split_gap_px):
        split_u = gap_column(right_mask, label, split_gap_px)
    ranges, lateral = combine(z[ok], y[ok], rp[ok, 0], mode, split_u)
    out: dict[str, Any] = {
        "ranges": ranges,
        "lateral": lateral,
        "bearings": np.arctan2(lateral, ranges),
        "depths": np.where(ok, z, np.nan),
        "valid": True,
        "reason": "" if ok.all() else f"{int((~ok).sum())} of {z.size} pairs dropped (invalid depth)",
    }
    if left_mask is not None and right_mask is not None:
        zl, zr = float(ranges[0]), float(ranges[-1])
        out["free_left_m"], out["free_right_m"] = free_space(
            left_mask, right_mask, zl, zr, rig=rig, hfov_rad=hfov_rad, label=label)
    return out


def _empty_masks(masks: StereoMasks, label: int) -> str:
    """``": no object pixels in the left mask"`` (right, either), or ``""`` when both hold some."""
    empty = [side for side, m in (("left", masks.left.data), ("right", masks.right.data))
             if not (np.any(m == label) if label else np.any(m))]
    if not empty:
        return ""
    what = "either mask" if len(empty) == 2 else f"the {empty[0]} mask"
    return f": no object pixels{f' (label {label})' if label else ''} in {what}"


class Range(Plugin):
    """Range, bearing and free space from correspondences of uncalibrated cameras (Eq. 7-12, 15-17).

    Camera parameters left at ``None`` come from the robot profile (``self.ctx.robot["camera"]``);
    the image width comes from the param, else from the correspondences' ``image_width``, else
    from the profile.
    """

    class Params(PluginParams):
        rig: Literal["parallel", "toed_in"] | None = Field(
            None, description="stereo rig; None = robot profile camera.rig (paper: toed_in, the 'rotated' rig)"
        )
        baseline_m: float | None = Field(None, gt=0, description="camera baseline B, m; None = profile (paper: 0.45)")
        toe_in_rad: float | None = Field(
            None, ge=0, lt=0.5 * math.pi, description="inward rotation of each camera, rad; None = profile (paper: 12 deg)"
        )
        hfov_rad: float | None = Field(
            None, gt=0, lt=math.pi, description="horizontal field of view, rad; None = profile (paper: 48.8 deg)"
        )
        width: int | None = Field(None, ge=1, description="image width W, px; None = correspondences, else profile (paper: 320)")
        tilt_rad: float | None = Field(
            None, gt=-0.5 * math.pi, lt=0.5 * math.pi,
            description="downward pitch of the cameras, rad; None = profile camera.tilt_rad (0 if absent); paper: 0")
        combine: Literal["single", "edges", "auto"] = Field(
            "auto", description="§3.8's combining rule. single (one obstacle): drop min and max, average the rest; "
            "edges (two obstacles, or one at an angle): one value per vertical edge; auto: edges when both masks "
            "hold two objects side by side (split_gap_px), else single. Interpretation: the paper does not say how "
            "it tells the cases apart; auto keeps one obstacle at an angle as single (its near and far edge averaged)"
        )
        split_gap_px: int = Field(
            3, ge=1, description="combine: auto: object-free columns (px) between two objects for them to count as two, "
            "when the correspondences carry no split (features.moravec_stereo's split_objects made none); a split "
            "they carry (split_u) is used as it is"
        )
        label: int = Field(0, ge=0, le=255, description="object label in the masks for free space; 0 = any non-zero")

    correspondences = Input(Correspondences, sync="pair", description="matched left/right pixels")
    masks = Input(StereoMasks, sync="pair", required=False, description="thresholded images, for free space (Eq. 15-17)")
    range = Output(RangeEstimate)

    @classmethod
    def check_params(cls, params, ctx) -> list[tuple[str, str]]:
        """A rig this node cannot range (a single camera), found before the run instead of in setup."""
        found = super().check_params(params, ctx)
        rig = params.rig if params.rig is not None else ctx.profile("camera", "rig")
        if rig is not None and rig not in ("parallel", "toed_in"):
            where = "params.rig" if params.rig is not None else "the robot profile's camera.rig"
            found.append(("rig" if params.rig is not None else "robot.camera.rig",
                          f"camera rig {rig!r} ({where}) has no stereo range; expected parallel or toed_in "
                          f"(use stereo.monocular for a single camera)"))
        return found

    def setup(self) -> None:
        p, ctx, node = self.params, self.ctx, self.ctx.node_id or "stereo.range"
        self._rig = ctx.setting(p.rig, "camera", "rig")
        if self._rig not in ("parallel", "toed_in"):
            raise ValueError(f"{node}: camera rig {self._rig!r} has no stereo range; expected parallel or toed_in "
                             f"(use stereo.monocular for a single camera)")
        self._baseline = float(ctx.setting(p.baseline_m, "camera", "baseline_m"))
        self._alpha = float(ctx.setting(p.toe_in_rad, "camera", "toe_in_rad")) if self._rig == "toed_in" else 0.0
        self._hfov = float(ctx.setting(p.hfov_rad, "camera", "hfov_rad"))
        self._width = p.width if p.width is not None else ctx.profile("camera", "width")
        self._height = ctx.profile("camera", "height")
        self._tilt = float(p.tilt_rad if p.tilt_rad is not None else ctx.profile("camera", "tilt_rad", 0.0))

    def process(self, correspondences: Correspondences, masks: StereoMasks | None = None) -> dict[str, Message]:
        c = correspondences
        width = self.params.width or c.image_width or self._width
        header = Header(seq=c.header.seq, stamp_ns=c.header.stamp_ns, frame_id="stereo_rig")
        method = f"{self._rig}:{c.method}"
        if not width:
            return {"range": RangeEstimate(header=header, method=method, valid=False,
                                           reason="image width unknown (param, correspondences and profile)")}
        fields = estimate_range(
            c.left, c.right, rig=self._rig, baseline_m=self._baseline, hfov_rad=self._hfov, width=int(width),
            toe_in_rad=self._alpha, tilt_rad=self._tilt, height=int(c.image_height or self._height or 0),
            mode=self.params.combine, split_gap_px=self.params.split_gap_px, split_u=c.split_u,
            left_mask=None if masks is None else masks.left.data,
            right_mask=None if masks is None else masks.right.data, label=self.params.label,
        )
        if not len(c.left) and c.method:  # say which stage found nothing (e.g. the epipolar check)
            fields["reason"] += f" from {c.method}"
            if masks is not None:  # the first cause, if the threshold found no object at all
                fields["reason"] += _empty_masks(masks, self.params.label)
        return {"range": RangeEstimate(header=header, method=method, **fields)}


def warmup() -> None:
    """Compile (or load from the cache) the kernels a range uses: the masks' bounding boxes (free
    space) and column gaps (``combine: auto``)."""
    m = np.zeros((12, 40), np.uint8)
    m[3:8, 4:12] = 100
    m[3:8, 20:30] = 100
    pts = np.array([[5.0, 4.0], [28.0, 4.0], [5.0, 7.0], [28.0, 7.0]])
    estimate_range(pts + [2.0, 0.0], pts, rig="toed_in", baseline_m=0.45, hfov_rad=0.85, width=40, toe_in_rad=0.2,
                   mode="auto", left_mask=m, right_mask=m, label=100)
