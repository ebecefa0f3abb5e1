"""``navflow reproduce atrv``: the ATRV-mini paper's three experiments against the simulator, and a
fourth on its two-obstacle rule.

Tsalatsanis, Valavanis, Tsourveloudis (2007); spec ``shared/spec/atrv.md`` ("Reported range results",
"Reported segmentation results", "Motion algorithm"). Every graph is built from a YAML pipeline in
``pipelines/studies/`` (which include the shipped ATRV pipelines and override what differs) and run
with the lockstep executor; between ticks the study steers the running simulator
(``executor.plugin("sim").sim``) and reads outputs through ``on_output``. No processing stage is
imported: they are reached through the plugin registry only.

1. **Range** (the paper's range tables, Figs. 11-12). A yellow Type II box (``atrv_range.yaml``,
   ``target``, 40 x 30 x 20 cm) is placed at ``n`` distances spread evenly over the span the rig
   can see (see :func:`visible_span`), with seeded lateral offsets (within the common field of
   view) and yaws (+-8 deg). One tick = one measurement: the sim renders, the pipeline thresholds,
   filters, finds Moravec points, pairs them and triangulates (``range/range``, the combined value
   of the paper's rule: four region pairs, drop the min and the max, average the other two).
   The world is lit by the ``diffuse`` preset (area lighting): the box's top and front faces then
   differ by ~3 Cb levels and Eq. 1-2 segment the whole silhouette, as in the paper's range images;
   under ``lab`` the top face is ~30 % brighter (Cb 23 vs 47) and Eq. 2's +-10 % band keeps the
   thin top face alone (its corners are 2-5 rows apart and pair badly). Region pairs whose left
   point lies more than 2 rows off the right point's epipolar line are dropped first
   (``correspond.params.epipolar_check_px`` in ``pipelines/studies/atrv_range_<rig>.yaml``): such a pair is two
   different physical corners (a side face seen by one camera only, a corner cut by the image
   border); before that check the yawed poses gave max errors of 4-9 %.

   **Ground truth**, per matched point: the left camera's ground-truth depth image at the matched
   left-image pixel (the nearest pixel of the target within 3 px, since region maxima sit on the
   silhouette's edge) gives the 3-D point the pixel shows; its ground truth is that point's
   distance along the robot's x axis from the rig centre (``camera.x_m``; the camera itself for
   the monocular rig). The reported value's ground truth is the same combining rule applied to the
   ground truths of the matched points (drop the smallest and the largest, average the rest), so
   the measured and the true value refer to the same corners. The region maxima lie on the front
   face (bottom corners) and, because the cameras look down from 0.6 m, on the far edge of the
   top face (top corners): a box-centre distance would be off by up to the box's length.
   A second, strict truth (``strict``, ``true_strict_m``; :func:`strict_truth`) is the mean truth
   of exactly the pairs the rule kept, from the stage's per-pair ``RangeEstimate.depths``: the
   default truth drops the truths' own extremes, which can be other pairs than the ones the
   measurement dropped (the top corners' truth is the far edge of a 1-2 px top face, 0.4 m behind
   the front: one row decides it).

   Per rig and method the error of one measurement is ``e = (Z - Z_true) / Z_true``; reported are
   ``max |e|`` (%), the normalised rmse ``sqrt(mean(e^2))``, the mean ``|e|`` (%) and the std of
   ``|e|`` (%), as the paper's table. Methods: ``integer`` = ``stereo.correspond`` ``regions``
   (integer-pixel region maxima, the paper's method on the robot); ``subpixel`` = the region pairs
   with ``refine: face_edge``: each pair re-measured on its vertical edge of the box's face, row by
   row in the anti-aliased colour pair (a side face beyond the edge, which the mask leaves out and
   which one camera alone sees when the edge lies between the cameras, told apart by its
   brightness); the top pair on the upper half of the edge's rows below the top face (the top 30 %
   left out), the bottom pair on the lower half; the matched points are the edge's points half a
   pixel inside the face, so the truth is read where the measurement was made. A 9x9 window at a
   silhouette corner measured the mix of what it held (the top face's receding edge, the side
   face). Pairs whose edge lacks its other corner in the right image (cut by the image border) get
   ``refine: epipolar`` (each right region point re-found in the left grey image along its epipolar
   line within 2 columns, zero-mean Eq. 6, parabolic sub-pixel peak in u, a top corner's window 4
   rows above and 1 below it; a refined point more than 1 column from the region point keeps the
   region point: at a silhouette corner the window holds different background in the two views).
   The stereo studies render with
   ``msaa_samples: 4`` (anti-aliased edges, as a real sensor integrates light over a pixel; without
   it a binary edge carries no sub-pixel information) while ``gt_mask`` / ``gt_depth`` stay exact.
   Each stereo result also has ``by_yaw`` (``small``: ``|yaw| < YAW_SPLIT_RAD``, ``large``), since
   with a larger yaw a side face is seen by one camera only. Monocular (``stereo.monocular``,
   anti-aliased renders too): ``integer`` / ``subpixel`` = ``refine: radial``: each region maximum
   of the second capture re-found in the first capture along its epipolar line (the ray from the
   focus of expansion), zero-mean Eq. 6 on the Cb plane in 1-px steps / with the parabolic
   sub-pixel peak (a point whose window holds the box's top edge on its horizontal gradient: that
   edge is the top face's far edge), Eq. 8 on the radial coordinate; ``region_pairs`` = the paper's pairing of the
   two captures' region maxima by region index (a quadrant's strongest corner is often a different
   physical corner in the two captures: errors of 10-45 %); ``subtraction`` = the Fig. 24 image
   subtraction + line scan (pixel-boundary edges, median per edge; its ground truth is the median
   over the rows of the true distance of the silhouette's left and right edge pixels, averaged;
   the same row of the two captures is not the same point on the top face's receding edges, and
   once the edge moves by more than the face is wide no run is bounded by the old object).
   ``subtraction_vertical`` = the same masks with ``pairing: vertical_edges`` (each capture's vertical
   silhouette edges, Eq. 8 on the left and the right pair; not in the paper); its ground truth,
   from the geometry alone (:func:`silhouette_edges_x`): the mean robot-x distance from the camera
   of the box's two silhouette vertical edges (the leftmost and rightmost of its four in bearing).
   Ground truth of the others: as the stereo rigs, at the second capture's region maxima (the
   depth is reported at the second capture, ``Z - B``). The rig takes its first capture at
   ``d + B`` with ``B`` = :func:`mono_baseline` (``max(0.4 m, d / 2)``: the paper does not state B;
   Eq. 8's error grows as ``Z^2 / B``), drives straight toward the box through ``Simulator.step``
   (exact travel, :func:`_drive`) and takes the second capture at ``d``. Each row has exact B (the
   encoder noise off: the paper's "no odometry" row); ``integer+odometry`` / ``subpixel+odometry``
   repeat them with the profile's encoder noise measuring B.
   Images are rendered without lens distortion (``distortion: false``: the paper's equations are
   for an uncalibrated pinhole; the profile's k1 = k2 = 0 anyway).

2. **Colour spaces** (Fig. 29): the four-colour obstacle of ``atrv_colours.yaml`` at several
   distances and two yaws (225 deg: red and green faces in view; 45 deg: blue and yellow) under the
   four lighting presets, thresholded in YCbCr, HSI and CMYK for red, green,
   blue and yellow. Per space and colour: ``detected`` = fraction of that colour's object pixels
   (the faces of that colour, plus the single-colour box of that colour) given that colour's label;
   ``fp`` = fraction of all other pixels given that label. Ground truth per face from the
   simulator's segmentation render, per geom (faces are geoms ``box:face``). Both the thresholded
   mask (``threshold/mask``, ``raw``) and the Gauss-filtered one (``gauss/filtered``) are scored
   over all frames, and the raw mask over only the frames in which that colour is in view
   (``in_view``, >= 50 px). Without ``colour.threshold``'s ``yellow_hue_check`` (on by default),
   Eq. 1's adaptive yellow threshold labels the darkest-Cb thing in view even when no yellow is there
   (a green or red face: 2.9 % of the background over all frames); with it, 0.00 %.

3. **Navigation** (Figs. 13-22): the four ATRV worlds with vision + sonar, vision only and sonar
   only (``motion.params.use_sonar`` / ``use_vision``), each a full ``run_graph`` with a report dir
   (``trajectory.png``, ``summary.json``): goal reached, collisions, minimum clearance, path length.

4. **Two obstacles** (§3.8: "in case of two obstacles ... two values"; not a table of the paper):
   two yellow Type II boxes side by side (``atrv_range_two.yaml``) at :func:`two_poses`, both
   stereo rigs with ``combine: auto``, each box's value against its front face, with each box's own
   quadrants (``features.moravec_stereo`` ``split_objects``, the pipelines' default) and with the
   paper's one box around both.

``results.json`` layout: see README "Reproducing the ATRV-mini paper".
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from nav_core.executors.lockstep import LockstepExecutor
from nav_core.graph import load_graph
from nav_core.plugin import report_file
from nav_core.run import Progress, run_graph, write_json

STUDIES = Path(__file__).resolve().parents[3] / "pipelines" / "studies"
WORLDS = STUDIES.parent / "worlds"

#: paper's range table (atrv.md "Reported range results"): max %, nrmse, mean %, std
PAPER_RANGE = {"rotated": (3.5, 0.023, 1.58, 1.0), "parallel": (4.21, 0.025, 2.26, 1.1),
               "monocular": (2.0, 0.011, 1.02, 0.54)}
#: targets for both stereo rigs (task): integer max/mean, sub-pixel max/mean (%)
RANGE_TARGETS = {"integer": (3.5, 1.58), "subpixel": (2.0, 1.0)}
RANGE_METHODS = {
    # sub-pixel: the region pairs re-measured on the face's vertical edges, row by row, in the
    # anti-aliased colour pair (stereo.correspond refine=face_edge); a pair whose edge lacks its other
    # corner is re-found along its epipolar line in the grey pair (zero-mean Eq. 6, parabola in u;
    # a top corner's window 4 rows above it and 1 below)
    "stereo": {"integer": [], "subpixel": ["correspond.params.refine=face_edge",
                                           "correspond.params.image=grey",
                                           "correspond.params.subpixel=true",
                                           "correspond.params.zero_mean=true",
                                           "correspond.params.refine_radius=2",
                                           "correspond.params.refine_max_shift_px=1.0",
                                           "correspond.params.refine_rows_below_top=1"]},
    # monocular: each second-capture region maximum re-found in the first capture along its radial
    # epipolar line (zero-mean Eq. 6 on the anti-aliased Cb plane; 1-px steps, or the parabolic
    # sub-pixel peak); the paper's region-index pairing and the Fig. 24 subtraction are kept as
    # reference rows. Every row has exact B (the paper's "no odometry"); MONO_ODOMETRY_ROWS also
    # with the profile's encoder noise.
    "monocular": {"integer": ["mono.params.refine=radial"],
                  "subpixel": ["mono.params.refine=radial", "mono.params.subpixel=true"],
                  "region_pairs": [], "subtraction": ["mono.params.method=subtraction"],
                  "subtraction_vertical": ["mono.params.method=subtraction", "mono.params.pairing=vertical_edges"]},
}
#: monocular rows also run with the simulated encoder noise (reported as "<method>+odometry")
MONO_ODOMETRY_ROWS = ("integer", "subpixel")
#: the range table is also reported split at this |yaw| (rad) of the target
YAW_SPLIT_RAD = 0.09
#: monocular study: B between the captures = max(MONO_MIN_B_M, MONO_B_FRACTION * d) for a second
#: capture at d (the paper does not state its B). Eq. 8's relative depth error is about
#: sigma_px (Z + B) Z / (f X B) for a point X off the axis: a B proportional to Z keeps it from growing
#: as Z^2 (with B fixed at 0.4 m, 1 px is 30-60 % at 4-8 m for the box's edges at X ~ 0.15 m).
MONO_B_FRACTION = 0.5
MONO_MIN_B_M = 0.4
#: robot x (m, from the world start) of the teleport before each pose; the first capture is
#: min_baseline_m + 2 cm further on, so that d + B <= 12 m (8 m + 4 m) fits the 14 m arena
MONO_START_X_M = -1.3
#: where the target waits (y, m) while the robot is teleported back (out of its path)
PARK_Y_M = 3.0
#: Type II box extents (m): x (length), y (width), z (height)
TARGET_SIZE = (0.4, 0.3, 0.2)

COLOURS = {"red": 255, "green": 200, "blue": 150, "yellow": 100}  # labels of colour.threshold (Eq. 3)
SPACES = ("ycbcr", "hsi", "cmyk")
LIGHTS = ("lab", "dim", "bright", "window")
#: yaws of the four-colour box: 225 deg shows the red (+x) and green (-y) faces, 45 deg blue and yellow
COLOUR_YAWS = (math.radians(225.0), math.radians(45.0))
#: a colour counts as in view in a frame with at least this many of its object pixels
MIN_IN_VIEW_PX = 50
#: paper (atrv.md "Reported segmentation results"): detected fraction of the yellow obstacle
PAPER_COLOUR = {"ycbcr": "> 92 %, no background", "hsi": "> 70 %, many background px",
                "cmyk": "> 85 %, many background px"}

#: the experiments of ``navflow reproduce atrv`` (``--only``), in the order they run
EXPERIMENTS = ("range", "two", "colour", "nav")
NAV_WORLDS = ("atrv_two_obstacles", "atrv_three_obstacles", "atrv_sonar_only", "atrv_vision_only")
NAV_MODES = {"vision+sonar": [], "vision": ["motion.params.use_sonar=false"],
             "sonar": ["motion.params.use_vision=false"]}


# --- small helpers --------------------------------------------------------------------------------
class _Tap:
    """``on_output`` callback keeping the latest message per (node, port) of the current tick."""

    def __init__(self) -> None:
        self.msgs: dict[tuple[str, str], Any] = {}

    def __call__(self, node: str, port: str, msg: Any) -> None:
        self.msgs[(node, port)] = msg

    def get(self, node: str, port: str) -> Any:
        return self.msgs.get((node, port))


def _label_of(labels: dict[int, str], name: str) -> int:
    for k, v in labels.items():
        if v == name:
            return int(k)
    raise KeyError(f"object {name!r} not in the ground-truth labels {sorted(labels.values())}")


def combine_single(values: np.ndarray) -> float:
    """The paper's single-obstacle rule (§3.8): drop the min and the max, average the rest."""
    v = np.sort(np.asarray(values, float))
    return float(v.mean() if v.size <= 2 else v[1:-1].mean())


def strict_truth(rng: Any, truths: np.ndarray) -> float:
    """Ground truth of exactly the measurements the single-obstacle rule kept (NaN if unknown).

    ``rng.depths`` are the stage's per-point depths in the order of ``truths``: the rule keeps all
    but the smallest and the largest valid depth, and this is the mean truth of those same points
    (the default truth, :func:`combine_single` of the truths, drops the truths' own extremes, which
    can be other points). NaN when there is no range, no per-point depths, or a kept point has no
    truth, or when the depths do not reproduce ``ranges[0]`` (another combining rule).
    """
    if rng is None or not rng.valid or not len(rng.ranges):
        return float("nan")
    z = np.asarray(rng.depths, float)
    t = np.asarray(truths, float)
    if z.size == 0 or z.size != t.size:
        return float("nan")
    ok = np.flatnonzero(np.isfinite(z))
    order = ok[np.argsort(z[ok], kind="stable")]
    kept = order if order.size <= 2 else order[1:-1]
    if not np.isclose(z[kept].mean(), float(rng.ranges[0]), rtol=1e-9) or not np.isfinite(t[kept]).all():
        return float("nan")
    return float(t[kept].mean())


class GroundTruth:
    """Distance along the robot x axis from the rig centre of the point a left-camera pixel shows.

    Built from ``Simulator.camera_intrinsics()`` and the sim node's ``gt_depth`` (depth along the
    left optical axis, m) and ``gt_mask`` (object labels) of the same frame.
    """

    def __init__(self, intr: dict[str, Any], rig_x_m: float):
        cam = intr["cameras"]["left"]
        rot = np.asarray(cam["rotation"], float)
        self.pos = np.asarray(cam["position"], float)
        self.right, self.up, self.fwd = rot[:, 0], rot[:, 1], -rot[:, 2]
        self.f, self.cx, self.cy = float(intr["fx"]), float(intr["cx"]), float(intr["cy"])
        self.rig_x = float(rig_x_m)

    def point(self, depth: np.ndarray, u: float, v: float) -> np.ndarray:
        """Base-frame 3-D point (m) shown at pixel (u, v) with optical-axis depth ``depth[v, u]``."""
        z = float(depth[int(v), int(u)])
        xn, yn = (u - self.cx) / self.f, (v - self.cy) / self.f
        return self.pos + z * (self.fwd + xn * self.right - yn * self.up)

    def x_at(self, depth: np.ndarray, mask: np.ndarray, label: int, u: float, v: float, radius: int = 3) -> float:
        """True robot-x distance (m) of the target pixel nearest (u, v) within ``radius`` px (NaN if none)."""
        h, w = mask.shape
        iu, iv = int(round(u)), int(round(v))
        u0, u1, v0, v1 = max(0, iu - radius), min(w, iu + radius + 1), max(0, iv - radius), min(h, iv + radius + 1)
        vv, uu = np.nonzero(mask[v0:v1, u0:u1] == label)
        if vv.size == 0:
            return float("nan")
        k = int(np.argmin((uu + u0 - u) ** 2 + (vv + v0 - v) ** 2))
        pu, pv = int(uu[k] + u0), int(vv[k] + v0)
        if not math.isfinite(float(depth[pv, pu])):
            return float("nan")
        return float(self.point(depth, pu, pv)[0] - self.rig_x)

    def edges_x(self, depth: np.ndarray, mask: np.ndarray, label: int) -> float:
        """Ground truth of the subtraction method: per row the first and last target pixel's true
        distance, the median per edge, the mean of the two edges (NaN without the target)."""
        left, right = [], []
        for v in np.flatnonzero((mask == label).any(axis=1)):
            cols = np.flatnonzero(mask[v] == label)
            for u, acc in ((cols[0], left), (cols[-1], right)):
                if math.isfinite(float(depth[v, u])):
                    acc.append(self.point(depth, float(u), float(v))[0] - self.rig_x)
        if not left or not right:
            return float("nan")
        return 0.5 * (float(np.median(left)) + float(np.median(right)))


# --- 1. range ---------------------------------------------------------------------------------------
def visible_span(robot: dict[str, Any], far_m: float = 8.0) -> tuple[float, float]:
    """Distances (m, rig centre to the box's front face along x) over which the rig sees the box.

    Near end: the front face's top edge (z = 0.2 m) must be in the image of a camera at height
    ``z_m`` pitched down by ``tilt_rad`` with half vertical FOV ``atan(H/2 / f)``, plus 5 cm so
    that the top face's far edge and some of the front face are seen too; the paper's 0.27 m
    (front bumper to camera base) lies inside the robot footprint for this profile's camera mount
    and is not visible. The lower part of the face is cut by the image border up to about 1.1 m.
    """
    cam = robot["camera"]
    f = cam["width"] / 2 / math.tan(cam["hfov_rad"] / 2)
    low = cam["tilt_rad"] + math.atan(cam["height"] / 2 / f)
    near = (cam["z_m"] - TARGET_SIZE[2]) / math.tan(low) + 0.05 if low > 0 else 1.0
    return round(near, 2), far_m


def _lateral_limit(robot: dict[str, Any], d: float) -> float:
    """Largest |y| (m) of the box centre that keeps the whole box in both cameras' views at ``d``."""
    cam = robot["camera"]
    t = math.tan(cam["hfov_rad"] / 2)
    half_b = cam.get("baseline_m", 0.0) / 2 if cam["rig"] != "mono" else 0.0
    alpha = cam.get("toe_in_rad", 0.0) if cam["rig"] == "toed_in" else 0.0
    common = d * t - half_b  # parallel / mono
    if alpha:
        common = min(common, d * math.tan(cam["hfov_rad"] / 2 - alpha) + half_b)
    return max(0.0, 0.6 * (common - 0.25))


def range_poses(robot: dict[str, Any], n: int, seed: int) -> list[tuple[float, float, float]]:
    """``n`` (distance m, lateral m, yaw rad) poses of the target: distances evenly over
    :func:`visible_span`, seeded lateral offsets within the common view and yaws within +-8 deg."""
    rng = np.random.default_rng(seed)
    near, far = visible_span(robot)
    out = []
    for d in np.linspace(near, far, n):
        lim = _lateral_limit(robot, float(d))
        out.append((float(d), float(rng.uniform(-lim, lim)), float(rng.uniform(-1, 1) * math.radians(8))))
    return out


def _place_target(sim: Any, robot: dict[str, Any], d: float, y: float, yaw: float) -> None:
    """Put the target's front face ``d`` ahead of the rig centre (robot frame), centre at lateral y."""
    x0, y0, th = sim.pose()
    bx = robot["camera"]["x_m"] + d + TARGET_SIZE[0] / 2
    c, s = math.cos(th), math.sin(th)
    sim.set_object_pose("target", x0 + c * bx - s * y, y0 + s * bx + c * y, th + yaw)


def silhouette_edges_x(sim: Any, gt: "GroundTruth", name: str = "target") -> float:
    """Ground truth of ``subtraction_vertical``, from the geometry alone: the mean robot-x distance
    from the camera of the box's two silhouette vertical edges (of its four, the leftmost and the
    rightmost in bearing seen from the camera: with a yaw one of them is a side face's far edge)."""
    x0, y0, th = sim.pose()
    bx, by, byaw = sim.box_pose[name]
    c, s_ = math.cos(th), math.sin(th)
    rel = np.array([bx - x0, by - y0])
    centre = np.array([c * rel[0] + s_ * rel[1], -s_ * rel[0] + c * rel[1]]) - gt.pos[:2]  # base frame, from the camera
    a = byaw - th
    ca, sa = math.cos(a), math.sin(a)
    hx, hy = TARGET_SIZE[0] / 2, TARGET_SIZE[1] / 2
    corners = np.array([centre + (ca * dx - sa * dy, sa * dx + ca * dy) for dx in (-hx, hx) for dy in (-hy, hy)])
    bearing = np.arctan2(corners[:, 1], corners[:, 0])
    return float(0.5 * (corners[np.argmax(bearing), 0] + corners[np.argmin(bearing), 0]))


def _stats(meas: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    ok = np.isfinite(meas) & np.isfinite(true)
    e = np.abs(meas[ok] - true[ok]) / true[ok]
    if e.size == 0:
        return {"n": 0, "n_total": int(meas.size), "max_pct": None, "nrmse": None, "mean_pct": None, "std_pct": None}
    return {"n": int(e.size), "n_total": int(meas.size), "max_pct": float(100 * e.max()),
            "nrmse": float(np.sqrt(np.mean(e ** 2))), "mean_pct": float(100 * e.mean()),
            "std_pct": float(100 * e.std())}


def _range_stereo(rig: str, overrides: list[str], poses, seed: int, tick: Callable[[], None]) -> dict[str, Any]:
    tap = _Tap()
    graph = load_graph(STUDIES / f"atrv_range_{rig}.yaml", overrides)
    robot = graph.robot
    rows = []
    with LockstepExecutor(graph, seed=seed, on_output=tap) as ex:
        sim = ex.plugin("sim").sim
        gt = GroundTruth(sim.camera_intrinsics(), robot["camera"]["x_m"])
        for d, y, yaw in poses:
            _place_target(sim, robot, d, y, yaw)
            tap.msgs.clear()
            ex.step()
            tick()
            rng, corr = tap.get("range", "range"), tap.get("correspond", "correspondences")
            depth, gmask = tap.get("sim", "gt_depth"), tap.get("sim", "gt_mask")
            label = _label_of(gmask.labels, "target")
            z = float(rng.ranges[0]) if rng is not None and rng.valid and len(rng.ranges) else float("nan")
            pts_true = [gt.x_at(depth.data, gmask.data, label, float(u), float(v)) for u, v in
                        (corr.left if corr is not None else np.zeros((0, 2)))]
            good = [t for t in pts_true if math.isfinite(t)]
            true = combine_single(np.array(good)) if good else float("nan")
            rows.append({"d_m": d, "lateral_m": y, "yaw_rad": yaw, "true_m": true, "measured_m": z,
                         "true_strict_m": strict_truth(rng, np.array(pts_true, float)),
                         "pairs": len(pts_true), "reason": "" if rng is None else rng.reason})
    return _range_result(rows, front_face=True)


def _range_result(rows: list[dict[str, Any]], front_face: bool = False) -> dict[str, Any]:
    """Stats against the matched corners' truth, the strict truth and by yaw; with ``front_face``
    (the stereo rigs, whose ``d_m`` is the box's front face ahead of the rig centre, where their
    ranges are measured from) also against ``d_m``: the distance to the obstacle itself, which is
    what a robot avoids. The cameras look down from 0.6 m, so near boxes are matched on the far
    edge of their top face too: the range the rule gives is then behind the front face."""
    meas = np.array([r["measured_m"] for r in rows], float)
    out = {"points": rows, **_stats(meas, np.array([r["true_m"] for r in rows], float)),
           "strict": _stats(meas, np.array([r.get("true_strict_m", math.nan) for r in rows], float)),
           "by_yaw": _by_yaw(rows)}
    if front_face:
        out["front_face"] = _stats(meas, np.array([r["d_m"] for r in rows], float))
    return out


def _by_yaw(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """:func:`_stats` of the poses with ``|yaw| <`` and ``>=`` :data:`YAW_SPLIT_RAD`: with a larger yaw
    a side face is seen by one camera only and the silhouettes' corners differ."""
    out = {}
    for key, sel in (("small", lambda a: abs(a) < YAW_SPLIT_RAD), ("large", lambda a: abs(a) >= YAW_SPLIT_RAD)):
        pick = [r for r in rows if sel(r["yaw_rad"])]
        out[key] = _stats(np.array([r["measured_m"] for r in pick], float), np.array([r["true_m"] for r in pick], float))
    return out


def _drive(sim: Any, distance_m: float, v: float = 0.4, dt: float = 0.05) -> float:
    """Drive straight ``distance_m`` forward by true travel (the encoder odometry measures it, with
    its noise) and stop there; the graph does not tick meanwhile. Returns the true travel (m).

    The speed follows the braking profile ``v <= sqrt(2 a s)`` of the travel ``s`` left and the last
    tick is shortened to land on the distance (a plain "brake once there" overshoots by
    ``v^2 / 2a``, 0.1 m at 0.4 m/s, so the second capture was ~8 cm nearer than planned).
    """
    x0, y0, _ = sim.pose()
    acc = float(sim.robot.drive.max_accel)
    for _ in range(100_000):
        x, y, _ = sim.pose()
        left = distance_m - math.hypot(x - x0, y - y0)
        if left <= 2e-4:
            break
        target = max(min(v, math.sqrt(2.0 * acc * left)), 0.02)
        sim.step(target, 0.0, dt if target * dt <= left else left / target)
    for _ in range(1000):
        if abs(sim.v) < 1e-9:
            break
        sim.step(0.0, 0.0, dt)
    x, y, _ = sim.pose()
    return math.hypot(x - x0, y - y0)


def mono_baseline(d_m: float) -> float:
    """B (m) of the monocular study for a second capture at ``d_m`` (see :data:`MONO_B_FRACTION`)."""
    return max(MONO_MIN_B_M, MONO_B_FRACTION * float(d_m))


def _range_monocular(overrides: list[str], poses, seed: int, tick: Callable[[], None],
                     odometry_noise: bool = True) -> dict[str, Any]:
    """Monocular range (Eq. 8/18): per pose, capture 1 at ``d + B``, drive ``B`` straight, capture 2.

    ``B`` = :func:`mono_baseline` (``d``). With ``odometry_noise`` False the encoder noise is off, so
    the odometry gives the exact B (the paper's "no odometry" row); otherwise the profile's
    ``drive.encoder_noise`` perturbs B (and the heading).
    """
    tap = _Tap()
    graph = load_graph(STUDIES / "atrv_range_monocular.yaml", overrides)
    robot = graph.robot
    pre = float(graph.nodes["mono"].params.min_baseline_m) + 0.02
    subtraction = graph.nodes["mono"].params.method == "subtraction"
    vertical = subtraction and graph.nodes["mono"].params.pairing == "vertical_edges"
    rows = []
    with LockstepExecutor(graph, seed=seed, on_output=tap) as ex:
        sim = ex.plugin("sim").sim
        if not odometry_noise:
            sim.odom.noise = 0.0
        x0, y0, th0 = sim.world.start
        gt = GroundTruth(sim.camera_intrinsics(), robot["camera"]["x_m"])
        for d, y, yaw in poses:
            b = mono_baseline(d)
            # capture 1 pairs with the previous pose's capture 2 (discarded): drive > min_baseline_m first
            sim.set_object_pose("target", x0 - 1.5, y0 + PARK_Y_M, 0.0)
            sim.set_robot_pose(x0 + MONO_START_X_M, y0, th0)  # a teleport: the odometry does not see it
            _drive(sim, pre)
            _place_target(sim, robot, d + b, y, yaw)
            tap.msgs.clear()
            ex.step()
            tick()
            o1 = tap.get("sim", "odom")
            b_true = _drive(sim, b)  # capture 2, B later: the measurement
            tap.msgs.clear()
            ex.step()
            tick()
            o2 = tap.get("sim", "odom")
            rng, pts = tap.get("mono", "range"), tap.get("moravec", "points")
            depth, gmask = tap.get("sim", "gt_depth"), tap.get("sim", "gt_mask")
            label = _label_of(gmask.labels, "target")
            z = float(rng.ranges[0]) if rng is not None and rng.valid and len(rng.ranges) else float("nan")
            if vertical:
                true = silhouette_edges_x(sim, gt)
                npts = 0
            elif subtraction:
                true = gt.edges_x(depth.data, gmask.data, label)
                npts = 0
            else:
                reg = np.asarray(pts.region) if pts is not None else np.zeros(0, int)
                sel = np.flatnonzero(reg >= 0)
                sel = sel[np.argsort(reg[sel], kind="stable")]  # region order: the stage's depths order
                uv = pts.points[sel] if pts is not None else np.zeros((0, 2))
                truths = np.array([gt.x_at(depth.data, gmask.data, label, float(u), float(v)) for u, v in uv], float)
                good = truths[np.isfinite(truths)]
                true = combine_single(good) if good.size else float("nan")
                # one point per region (the region maxima the stage used): the strict truth is defined
                strict = strict_truth(rng, truths) if len(set(reg[sel].tolist())) == len(sel) else float("nan")
                npts = len(uv)
            b_odom = math.hypot(o2.x - o1.x, o2.y - o1.y) if o1 is not None and o2 is not None else float("nan")
            rows.append({"d_m": d, "lateral_m": y, "yaw_rad": yaw, "true_m": true, "measured_m": z,
                         "true_strict_m": float("nan") if subtraction else strict,
                         "baseline_m": b_true, "baseline_odom_m": b_odom,
                         "pairs": npts, "reason": "" if rng is None else rng.reason})
    return {"odometry_noise": bool(odometry_noise), **_range_result(rows)}


def run_range(out: Path, n: int, seed: int, progress: Progress | None = None) -> dict[str, Any]:
    """The range experiment for the three rigs and two methods; writes ``range_<rig>.png``."""
    robot = load_graph(STUDIES / "atrv_range_rotated.yaml").robot
    poses = range_poses(robot, n, seed)
    total = n * (2 + 2 + 2 * (len(RANGE_METHODS["monocular"]) + len(MONO_ODOMETRY_ROWS)))
    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    res: dict[str, Any] = {"poses": [{"d_m": d, "lateral_m": y, "yaw_rad": a} for d, y, a in poses],
                           "span_m": list(visible_span(robot)), "rigs": {}}
    for rig in ("rotated", "parallel", "monocular"):
        res["rigs"][rig] = {}
        kind = "monocular" if rig == "monocular" else "stereo"
        for method, ov in RANGE_METHODS[kind].items():
            if rig == "monocular":
                res["rigs"][rig][method] = _range_monocular(ov, poses, seed, tick, odometry_noise=False)
                if method in MONO_ODOMETRY_ROWS:
                    res["rigs"][rig][f"{method}+odometry"] = _range_monocular(ov, poses, seed, tick, odometry_noise=True)
            else:
                res["rigs"][rig][method] = _range_stereo(rig, ov, poses, seed, tick)
        _plot_range(out / f"range_{rig}.png", rig, res["rigs"][rig])
    return res


#: the two-obstacle experiment's variants: each box's own quadrants (the pipelines' default) and the
#: paper's one box around both (features.moravec_stereo split_objects: false)
TWO_METHODS = {"split": [], "one_box": ["moravec.params.split_objects=false"]}
#: its boxes' front faces from the rig (m) and lateral offsets of their centres (|y|, m)
TWO_DEPTH_M, TWO_LATERAL_M = (1.5, 4.0), (0.25, 0.7)


def two_poses(robot: dict[str, Any], n: int, seed: int) -> list[tuple[float, float, float, float]]:
    """``n`` seeded ``(d_left, y_left, d_right, y_right)`` placements of the two boxes (front faces
    ahead of the rig, m; centres' lateral offsets, y left), each box wholly inside both images and
    clear of the other (its ground-truth mask at least 4 px from the borders in both cameras)."""
    from drivers.sim.core import Simulator

    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float, float]] = []
    with Simulator(robot, WORLDS / "atrv_range_two.yaml", seed=seed, distortion=False) as sim:
        for _ in range(200 * n):
            if len(out) == n:
                break
            d1, d2 = rng.uniform(*TWO_DEPTH_M, 2)
            y1, y2 = rng.uniform(*TWO_LATERAL_M), -rng.uniform(*TWO_LATERAL_M)
            _place_two(sim, robot, d1, y1, d2, y2)
            seen = True
            for cam in ("left", "right"):
                mask, labels = sim.gt_mask(cam)
                for name in ("left_box", "right_box"):
                    cols = np.flatnonzero((mask == _label_of(labels, name)).any(0))
                    seen = seen and cols.size > 0 and cols.min() > 3 and cols.max() < mask.shape[1] - 4
            if seen:
                out.append((float(d1), float(y1), float(d2), float(y2)))
    return out


def _place_two(sim: Any, robot: dict[str, Any], d1: float, y1: float, d2: float, y2: float) -> None:
    bx = robot["camera"]["x_m"] + TARGET_SIZE[0] / 2
    sim.set_object_pose("left_box", bx + d1, y1, 0.0)
    sim.set_object_pose("right_box", bx + d2, y2, 0.0)


def _two_stereo(rig: str, overrides: list[str], poses, seed: int, tick: Callable[[], None]) -> dict[str, Any]:
    """One rig and variant over the placements: each pose's two values against the boxes' front faces."""
    tap = _Tap()
    graph = load_graph(STUDIES / f"atrv_range_{rig}.yaml",
                       ["sim.params.world=../worlds/atrv_range_two.yaml", "range.params.combine=auto", *overrides])
    robot = graph.robot
    rows, errs = [], []
    with LockstepExecutor(graph, seed=seed, on_output=tap) as ex:
        sim = ex.plugin("sim").sim
        for d1, y1, d2, y2 in poses:
            _place_two(sim, robot, d1, y1, d2, y2)
            tap.msgs.clear()
            ex.step()
            tick()
            rng = tap.get("range", "range")
            got = [float(r) for r in rng.ranges] if rng is not None and rng.valid else []
            rows.append({"d_left_m": d1, "y_left_m": y1, "d_right_m": d2, "y_right_m": y2, "measured_m": got,
                         "reason": "" if rng is None else rng.reason})
            if len(got) == 2:  # the left edge's obstacle first
                errs += [abs(got[0] / d1 - 1), abs(got[1] / d2 - 1)]
    e = np.array(errs, float)
    return {"n_two": len(e) // 2, "n_total": len(rows), "points": rows,
            "max_pct": float(100 * e.max()) if e.size else None, "mean_pct": float(100 * e.mean()) if e.size else None}


def run_two(n: int, seed: int, progress: Progress | None = None) -> dict[str, Any]:
    """Two boxes side by side, both stereo rigs, each box's own quadrants against one box around both."""
    robot = load_graph(STUDIES / "atrv_range_rotated.yaml").robot
    poses = two_poses(robot, n, seed)
    total, done = len(poses) * 2 * len(TWO_METHODS), [0]

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    return {"depth_m": list(TWO_DEPTH_M), "lateral_m": list(TWO_LATERAL_M),
            "rigs": {rig: {m: _two_stereo(rig, ov, poses, seed, tick) for m, ov in TWO_METHODS.items()}
                     for rig in ("rotated", "parallel")}}


def _plot_range(path: Path, rig: str, by_method: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5), dpi=100)
    top = 0.0
    markers = ("o", "x", "s", "+", "^", "v", "D", "*", "<", ">")
    for i, (method, r) in enumerate(by_method.items()):
        mk = markers[i % len(markers)]
        t = np.array([p["true_m"] for p in r["points"]], float)
        m = np.array([p["measured_m"] for p in r["points"]], float)
        ok = np.isfinite(t) & np.isfinite(m)
        if ok.any():
            top = max(top, float(t[ok].max()), float(m[ok].max()))
        lab = f"{method}: max {r['max_pct']:.2f} %, mean {r['mean_pct']:.2f} %" if r["n"] else f"{method}: none"
        ax.plot(t[ok], m[ok], mk, label=lab, markersize=5, fillstyle="none")
        if i == 0 and r.get("front_face", {}).get("n"):
            d = np.array([p["d_m"] for p in r["points"]], float)
            ff = r["front_face"]
            okm = np.isfinite(m)
            ax.plot(d[okm], m[okm], ".", color="0.6", markersize=4,
                    label=f"{method} vs the front face (d_m): max {ff['max_pct']:.1f} %, mean {ff['mean_pct']:.1f} %")
    ax.plot([0, top], [0, top], "k-", linewidth=0.8, label="computed = real")
    ax.set_xlabel("real distance (m): ground truth at the matched points")
    ax.set_ylabel("computed distance (m)")
    ax.set_title(f"ATRV-mini range, {rig} rig (cf. paper Figs. 11-12)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with report_file(path, "wb") as f:  # an interrupted study leaves no half-written PNG
        fig.savefig(f, format="png")
    plt.close(fig)


# --- 2. colour spaces -------------------------------------------------------------------------------
def _colour_of(rgba: np.ndarray) -> str | None:
    """Nominal colour of a geom's rgba (the world's face colours), None for anything else."""
    r, g, b = (float(c) for c in rgba[:3])
    if r > 0.6 and g > 0.6 and b < 0.3:
        return "yellow"
    if r > 0.6 and g < 0.35 and b < 0.35:
        return "red"
    if g > 0.5 and r < 0.35 and b < 0.35:
        return "green"
    if b > 0.6 and r < 0.35 and g < 0.45:
        return "blue"
    return None


def colour_truth(sim: Any) -> dict[str, np.ndarray]:
    """Per colour, the (H, W) bool mask of the left camera's pixels showing a box face of that colour.

    The simulator's segmentation render gives a geom id per pixel (the one ``gt_mask`` maps to
    objects); the four-colour box's faces are separate geoms ``box:face``, so each pixel is
    classified by its geom's colour in the running model (``model.geom_rgba``). Walls and floor are
    never a colour.
    """
    import mujoco

    m = sim.model
    boxes = {b.name for b in sim.world.boxes}
    table = np.full(m.ngeom + 1, -1, np.int64)
    names = list(COLOURS)
    for g in range(m.ngeom):
        base = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").split(":")[0]
        c = _colour_of(m.geom_rgba[g]) if base in boxes else None
        if c is not None:
            table[g] = names.index(c)
    seg = sim._render("left", None, None, "seg")  # the same render gt_mask() labels per object
    ids = np.asarray(seg[..., 0]).astype(np.int64)
    types = np.asarray(seg[..., 1]).astype(np.int64)
    ids = np.where((ids >= 0) & (types == int(mujoco.mjtObj.mjOBJ_GEOM)), ids, m.ngeom)
    cls = table[ids]
    return {c: cls == i for i, c in enumerate(names)}


def channel_stats(bgr: np.ndarray) -> dict[str, list[float] | int]:
    """5th, 50th and 95th percentiles of the channels each space thresholds, over (N, 3) BGR pixels.

    Computed here, independently of ``colour.threshold``: YCbCr ``Cr``, ``Cb`` by
    ``cv2.COLOR_BGR2YCrCb``; HSI ``H_deg``, ``S`` (Gonzalez & Woods, as Eq. 19-20); CMY ``C, M, Y`` =
    255 - (R, G, B) (Eq. 21-22). It tells why a space's fixed bounds miss a colour (they were tuned
    to the paper's cameras and lights). A hue spread across 0 deg (red) is given in -180..180 deg.
    Empty lists without pixels.
    """
    import cv2

    px = np.asarray(bgr, np.uint8).reshape(-1, 3)
    out: dict[str, list[float] | int] = {"n": int(px.shape[0])}
    if px.shape[0] == 0:
        return {**out, **{k: [] for k in ("Cr", "Cb", "H_deg", "S", "C", "M", "Y")}}
    ycc = cv2.cvtColor(px[None], cv2.COLOR_BGR2YCrCb)[0].astype(np.float64)
    b, g, r = (px[:, i].astype(np.float64) / 255.0 for i in range(3))
    num = 0.5 * ((r - g) + (r - b))
    den = np.sqrt((r - g) ** 2 + (r - b) * (g - b))
    theta = np.degrees(np.arccos(np.clip(num / np.where(den > 0, den, 1.0), -1.0, 1.0)))
    hue = np.where(den > 0, np.where(b > g, 360.0 - theta, theta), 0.0)
    total = r + g + b
    sat = np.where(total > 0, 1.0 - 3.0 * np.minimum(np.minimum(r, g), b) / np.where(total > 0, total, 1.0), 0.0)
    wrapped = np.where(hue > 180.0, hue - 360.0, hue)  # red straddles 0 deg: 358..2 reads -2..2, not 2..358
    if np.ptp(np.percentile(wrapped, (5, 95))) < np.ptp(np.percentile(hue, (5, 95))):
        hue = wrapped
    planes = {"Cr": ycc[:, 1], "Cb": ycc[:, 2], "H_deg": hue, "S": sat,
              "C": 255.0 - px[:, 2], "M": 255.0 - px[:, 1], "Y": 255.0 - px[:, 0]}
    for k, v in planes.items():
        out[k] = [float(x) for x in np.percentile(v, (5, 50, 95))]
    return out


def _world_with_light(out: Path, preset: str) -> Path:
    import yaml

    data = yaml.safe_load((WORLDS / "atrv_colours.yaml").read_text())
    data["lighting"] = {**(data.get("lighting") or {}), "preset": preset}
    data["name"] = f"atrv_colours_{preset}"
    path = out / "worlds" / f"atrv_colours_{preset}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path.resolve()  # absolute: `sim.params.world` resolves a relative path against the pipeline's folder


def run_colour(out: Path, distances: list[float], lights: tuple[str, ...], seed: int,
               progress: Progress | None = None) -> dict[str, Any]:
    """The colour-space experiment; writes ``colour_grid.png`` (Fig. 29: input + the three masks)."""
    stages = ("raw", "filtered", "in_view")
    counts = {stage: {s: {c: np.zeros(4, np.int64) for c in COLOURS} for s in SPACES} for stage in stages}
    by_light = {s: {light: {c: np.zeros(4, np.int64) for c in COLOURS} for light in lights} for s in SPACES}
    grid: dict[str, dict[str, np.ndarray]] = {}
    seen: dict[str, dict[str, list[np.ndarray]]] = {c: {light: [] for light in lights} for c in COLOURS}
    show = distances[len(distances) // 2]
    total, done = len(SPACES) * len(lights) * len(distances) * len(COLOUR_YAWS), 0
    for light in lights:
        world = _world_with_light(out, light)
        for space in SPACES:
            tap = _Tap()
            graph = load_graph(STUDIES / "atrv_colours.yaml", [f"sim.params.world={world}",
                                                                 f"threshold.params.space={space}"])
            with LockstepExecutor(graph, seed=seed, on_output=tap) as ex:
                sim = ex.plugin("sim").sim
                _, by, _ = sim.box_pose["four_colour"]
                for d, yaw in ((d, y) for d in distances for y in COLOUR_YAWS):
                    sim.set_object_pose("four_colour", d, by, yaw)
                    tap.msgs.clear()
                    ex.step()
                    truth = colour_truth(sim)
                    if space == SPACES[0]:  # the same frames for every space: the face pixels once
                        img = tap.get("sim", "image").data
                        for c in COLOURS:
                            seen[c][light].append(img[truth[c]])
                    for stage, key in (("raw", ("threshold", "mask")), ("filtered", ("gauss", "filtered"))):
                        mask = tap.get(*key).data
                        for c, lab in COLOURS.items():
                            det = mask == lab
                            obj = truth[c]
                            n = np.array([np.count_nonzero(det & obj), np.count_nonzero(obj),
                                          np.count_nonzero(det & ~obj), np.count_nonzero(~obj)], np.int64)
                            counts[stage][space][c] += n
                            if stage == "raw":
                                by_light[space][light][c] += n
                                if n[1] >= MIN_IN_VIEW_PX:
                                    counts["in_view"][space][c] += n
                    if d == show and yaw == COLOUR_YAWS[-1]:
                        grid.setdefault(light, {})["input"] = tap.get("sim", "image").data.copy()
                        grid[light][space] = tap.get("threshold", "mask").data.copy()
                    done += 1
                    if progress is not None:
                        progress(done, total)

    def frac(n: np.ndarray) -> dict[str, Any]:
        return {"detected": float(n[0] / n[1]) if n[1] else None, "fp": float(n[2] / n[3]) if n[3] else None,
                "object_px": int(n[1]), "background_px": int(n[3])}

    res: dict[str, Any] = {"distances_m": list(distances), "yaws_rad": list(COLOUR_YAWS), "lights": list(lights)}
    for stage in stages:
        res[stage] = {s: {c: frac(counts[stage][s][c]) for c in COLOURS} for s in SPACES}
    res["by_light"] = {s: {light: {c: frac(by_light[s][light][c]) for c in COLOURS} for light in lights}
                       for s in SPACES}
    res["channels"] = {c: {light: channel_stats(np.concatenate(px) if px else np.zeros((0, 3), np.uint8))
                           for light, px in by.items()} for c, by in seen.items()}
    _plot_colour_grid(out / "colour_grid.png", grid, show)
    return res


SPACE_NAMES = {"ycbcr": "YCbCr", "hsi": "HSI", "cmyk": "CMYK"}


def _plot_colour_grid(path: Path, grid: dict[str, dict[str, np.ndarray]], d: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shade = {255: (0.9, 0.1, 0.1), 200: (0.1, 0.75, 0.15), 150: (0.15, 0.3, 0.95), 100: (0.95, 0.85, 0.05)}
    lights = list(grid)
    fig, axes = plt.subplots(len(lights), 4, figsize=(12, 2.4 * len(lights) + 0.4), dpi=90, squeeze=False)
    for i, light in enumerate(lights):
        for j, key in enumerate(("input", *SPACES)):
            ax = axes[i][j]
            img = grid[light][key]
            if key == "input":
                ax.imshow(img[..., ::-1])
            else:
                rgb = np.zeros((*img.shape, 3))
                for lab, col in shade.items():
                    rgb[img == lab] = col
                ax.imshow(rgb)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{light}: input" if key == "input" else f"{SPACE_NAMES.get(key, key)} masks", fontsize=9)
    fig.suptitle(f"Four-colour obstacle at {d:.1f} m, yaw 45 deg: input and thresholded labels (cf. paper Fig. 29)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))  # room for the suptitle above the first row's titles
    fig.subplots_adjust(hspace=0.35)
    with report_file(path, "wb") as f:  # an interrupted study leaves no half-written PNG
        fig.savefig(f, format="png")
    plt.close(fig)


# --- 3. navigation ----------------------------------------------------------------------------------
def run_nav(out: Path, worlds: tuple[str, ...], modes: dict[str, list[str]], seed: int,
            progress: Progress | None = None) -> dict[str, Any]:
    """The navigation runs; each writes ``nav/<world>/<mode>/{trajectory.png,summary.json}``."""
    res: dict[str, Any] = {}
    total, done = len(worlds) * len(modes), 0
    for world in worlds:
        res[world] = {}
        for mode, ov in modes.items():
            rdir = out / "nav" / world / mode.replace("+", "_")
            graph = load_graph(STUDIES / "atrv_nav.yaml", [f"sim.params.world=../worlds/{world}.yaml",
                                                           f"sim.params.report_title={mode}", *ov])
            r = run_graph(graph, seed=seed, report_dir=rdir, progress=False)
            if r.exit_code in (130, 143):  # Ctrl-C / SIGTERM stopped this run: it is no result, and the study stops
                raise KeyboardInterrupt(r.reason)
            s = r.summary  # the simulator's outcome (drivers.sim.report.outcome), as navflow run reports it
            res[world][mode] = {"goal_reached": bool(s.get("goal_reached")), "collisions": int(s.get("collisions", 0)),
                                "collided_with": s.get("collided_with", []), "min_clearance_m": s.get("min_clearance_m"),
                                "path_length_m": s.get("path_length_m"), "sim_time_s": s.get("sim_time_s"),
                                "final_goal_distance_m": s.get("final_goal_distance_m"), "exit_reason": r.reason,
                                "trajectory_png": str(rdir / "trajectory.png")}
            done += 1
            if progress is not None:
                progress(done, total)
    return res


# --- tables and main --------------------------------------------------------------------------------
def _f(x: Any, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def range_table(res: dict[str, Any]) -> str:
    lines = [f"Range (real distances {res['span_m'][0]:.2f}-{res['span_m'][1]:.2f} m, {len(res['poses'])} poses; "
             f"paper: 0.27-8 m)",
             "| rig | method | n valid | max error | normalised rmse | mean error | std | paper (max / nrmse / mean / std) |",
             "|---|---|---|---|---|---|---|---|"]
    for rig, by in res["rigs"].items():
        p = PAPER_RANGE[rig]
        for method, r in by.items():
            lines.append(f"| {rig} | {method} | {r['n']}/{r['n_total']} | {_f(r['max_pct'], '.2f')} % | "
                         f"{_f(r['nrmse'], '.4f')} | {_f(r['mean_pct'], '.2f')} % | {_f(r['std_pct'], '.2f')} | "
                         f"{p[0]} % / {p[1]} / {p[2]} % / {p[3]} |")
    lines.append("targets (both stereo rigs): integer max <= 3.5 %, mean <= 1.58 %; sub-pixel max <= 2.0 %, mean <= 1.0 %")
    for key, title in (("strict", "strict ground truth (the mean truth of exactly the pairs the rule kept, not the "
                                   "truths' own middle): max, mean"),
                       ("front_face", "against the box's front face (d_m: the distance to the obstacle, not to the "
                                      "corners matched; near boxes are matched on their top face's far edge too): "
                                      "max, mean")):
        lines.append(title)
        for rig, by in res["rigs"].items():
            cells = [f"{method} (n={r[key]['n']}) {_f(r[key]['max_pct'], '.2f')} % / {_f(r[key]['mean_pct'], '.2f')} %"
                     for method, r in by.items() if r.get(key, {}).get("n")]
            if cells:
                lines.append(f"  {rig}: " + "; ".join(cells))
    lines.append(f"split by target yaw (|yaw| < {YAW_SPLIT_RAD} rad / >= {YAW_SPLIT_RAD} rad): max, mean")
    for rig, by in res["rigs"].items():
        for method, r in by.items():
            if "by_yaw" not in r:
                continue
            sm, lg = r["by_yaw"]["small"], r["by_yaw"]["large"]
            lines.append(f"  {rig} {method}: small yaw (n={sm['n']}) {_f(sm['max_pct'], '.2f')} % / "
                         f"{_f(sm['mean_pct'], '.2f')} %; large yaw (n={lg['n']}) {_f(lg['max_pct'], '.2f')} % / "
                         f"{_f(lg['mean_pct'], '.2f')} %")
    return "\n".join(lines)


def two_table(res: dict[str, Any]) -> str:
    lines = [f"Two obstacles side by side (§3.8: two values, one per vertical edge; boxes' front faces "
             f"{res['depth_m'][0]:g}-{res['depth_m'][1]:g} m, |y| {res['lateral_m'][0]:g}-{res['lateral_m'][1]:g} m), "
             f"error of each box's value against its front face",
             "| rig | corners | poses with two values | max error | mean error |", "|---|---|---|---|---|"]
    names = {"split": "each box's own quadrants (split_objects)", "one_box": "one box around both (paper)"}
    for rig, by in res["rigs"].items():
        for method, r in by.items():
            lines.append(f"| {rig} | {names.get(method, method)} | {r['n_two']}/{r['n_total']} | "
                         f"{_f(r['max_pct'], '.2f')} % | {_f(r['mean_pct'], '.2f')} % |")
    return "\n".join(lines)


def colour_table(res: dict[str, Any], stage: str = "raw") -> str:
    nd = len(res['distances_m'])
    lines = [f"Colour segmentation ({stage} masks; {nd} distance{'s' if nd != 1 else ''} x lights "
             f"{', '.join(res['lights'])}): detected object px / background px wrongly labelled",
             "| space | " + " | ".join(COLOURS) + " | paper (yellow) |", "|---|" + "---|" * (len(COLOURS) + 1)]
    for s in SPACES:
        cells = [f"{100 * v['detected']:.1f} % / {100 * v['fp']:.2f} %" if v["detected"] is not None else "—"
                 for v in res[stage][s].values()]
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {PAPER_COLOUR[s]} |")
    lines.append("target: YCbCr yellow >= 92 % with <= 0.5 % background FP (aim 97 % / 0.2 %)")
    return "\n".join(lines)


def colour_light_table(res: dict[str, Any], colour: str = "yellow") -> str:
    lights = res["lights"]
    lines = [f"{colour.capitalize()} by lighting (raw masks): detected / background FP",
             "| space | " + " | ".join(lights) + " |", "|---|" + "---|" * len(lights)]
    for s in SPACES:
        cells = []
        for light in lights:
            v = res["by_light"][s][light][colour]
            cells.append(f"{100 * v['detected']:.1f} % / {100 * v['fp']:.2f} %" if v["detected"] is not None else "—")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _bounds_of_paper() -> dict[str, dict[str, str]]:
    """The fixed bounds of Eq. 3 / 19-20 / 21-22 as ``colour.threshold`` applies them by default."""
    from nav_core.registry import default_registry

    p = default_registry().record("colour.threshold").cls.Params()
    return {
        "red": {"ycbcr": f"Cr > T1, Cb {p.ycbcr_red_cb_min}-{p.ycbcr_red_cb_max}",
                "hsi": f"H >= {p.hsi_red_h_min_deg:g} or <= {p.hsi_red_h_max_deg:g}, S {p.hsi_red_s_min:g}-{p.hsi_red_s_max:g}",
                "cmyk": f"M > T3, C {p.cmyk_red_c_min}-{p.cmyk_red_c_max}"},
        "green": {"ycbcr": f"Cb {p.ycbcr_green_cb_min}-{p.ycbcr_green_cb_max}, Cr {p.ycbcr_green_cr_min}-{p.ycbcr_green_cr_max}",
                  "hsi": f"H {p.hsi_green_h_min_deg:g}-{p.hsi_green_h_max_deg:g}, S {p.hsi_green_s_min:g}-{p.hsi_green_s_max:g}",
                  "cmyk": f"Y >= T1, M {p.cmyk_green_m_min}-{p.cmyk_green_m_max}"},
        "blue": {"ycbcr": "Cb > T2, Cr < T3",
                 "hsi": f"H {p.hsi_blue_h_min_deg:g}-{p.hsi_blue_h_max_deg:g}, S {p.hsi_blue_s_min:g}-{p.hsi_blue_s_max:g}",
                 "cmyk": f"C >= T2, M {p.cmyk_blue_m_min}-{p.cmyk_blue_m_max}"},
        "yellow": {"ycbcr": "Cb within T4 +- 10 % (T4: darkest Cb)",
                   "hsi": f"H {p.hsi_yellow_h_min_deg:g}-{p.hsi_yellow_h_max_deg:g}, S {p.hsi_yellow_s_min:g}-{p.hsi_yellow_s_max:g}",
                   "cmyk": f"Y > T1, C < {p.cmyk_yellow_c_max}"},
    }


def colour_channel_table(res: dict[str, Any]) -> str:
    """Per colour, the faces' rendered channel values (5-95 % over every light and frame) beside the
    paper's fixed bounds: why a space finds a colour or not."""
    def span(key: str, fmt: str = ".0f") -> Callable[[dict], str]:
        def cell(by: dict) -> str:
            lo = [v[key][0] for v in by.values() if v[key]]
            hi = [v[key][2] for v in by.values() if v[key]]
            return f"{min(lo):{fmt}}-{max(hi):{fmt}}" if lo else "—"
        return cell

    bounds = _bounds_of_paper()
    lines = ["What the fixed bounds see: each colour's face pixels, 5-95 % range over all lights (lowest 5th to "
             "highest 95th percentile), beside the paper's bounds",
             "| colour | YCbCr Cr / Cb | Eq. 3 | HSI H (deg) / S | Eq. 19-20 | CMY C / M / Y | Eq. 21-22 |",
             "|---|---|---|---|---|---|---|"]
    for c, by in res["channels"].items():
        b = bounds[c]
        lines.append(f"| {c} | {span('Cr')(by)} / {span('Cb')(by)} | {b['ycbcr']} | {span('H_deg')(by)} / "
                     f"{span('S', '.2f')(by)} | {b['hsi']} | {span('C')(by)} / {span('M')(by)} / {span('Y')(by)} | "
                     f"{b['cmyk']} |")
    return "\n".join(lines)


def nav_table(res: dict[str, Any]) -> str:
    lines = ["Navigation (paper Figs. 13-22: goal reached without collision with vision, sonar and both; "
             "sonar alone cannot avoid Type II)",
             "| world | sensors | goal | final distance to goal | collisions (with) | min clearance | path length | sim time |",
             "|---|---|---|---|---|---|---|---|"]
    for world, by in res.items():
        for mode, r in by.items():
            lines.append(f"| {world} | {mode} | {'yes' if r['goal_reached'] else 'no'} | "
                         f"{_f(r['final_goal_distance_m'], '.2f')} m | {r['collisions']}"
                         f"{' (' + ', '.join(r['collided_with']) + ')' if r['collided_with'] else ''} | "
                         f"{_f(r['min_clearance_m'], '.2f')} m | {_f(r['path_length_m'], '.2f')} m | "
                         f"{_f(r['sim_time_s'], '.1f')} s |")
    return "\n".join(lines)


#: the settings each experiment's results depend on (results.json ``settings``, per experiment)
EXPERIMENT_SETTINGS = {"range": ("seed", "quick", "range_points"), "two": ("seed", "quick"),
                       "colour": ("seed", "quick"), "nav": ("seed", "quick")}


def _written(out: Path, exp: str, res: dict[str, Any] | None) -> list[str]:
    """The files experiment ``exp`` wrote into ``out`` (relative, POSIX), for results.json ``files``:
    the only ones a later run into ``out`` removes. ``res`` is the experiment's result, or None when
    it was interrupted (what it wrote so far is listed all the same)."""
    names: list[str] = []
    if exp == "range":
        names = [f"range_{rig}.png" for rig in ("rotated", "parallel", "monocular")]
    elif exp == "colour":  # the worlds of the lights it used, not every atrv_colours_* file there
        names = ["colour_grid.png"] + [f"worlds/atrv_colours_{light}.yaml" for light in (res or {}).get("lights", LIGHTS)]
    elif exp == "nav":
        for world in NAV_WORLDS:
            for mode in NAV_MODES:
                rdir = Path("nav") / world / mode.replace("+", "_")
                try:
                    listed = json.loads((out / rdir / "summary.json").read_text(encoding="utf-8")).get("files", [])
                except (OSError, ValueError):
                    continue
                names += [(rdir / str(n)).as_posix() for n in listed]
    return [n for n in names if (out / n).is_file()]


#: an older results.json lists no files: these fixed names of its experiments are removed instead
FIXED_FILES = {"range": [f"range_{rig}.png" for rig in ("rotated", "parallel", "monocular")],
               "colour": ["colour_grid.png"]}


def _remove_written(out: Path, names: Any, written_by: int) -> None:
    """Remove files an earlier run listed (only files under ``out`` not changed since its
    results.json was written, ``written_by`` ns: one a user edited stays), then the folders they
    leave empty."""
    root = out.resolve()
    for name in names if isinstance(names, list) else []:
        p = out / str(name)
        try:
            if p.resolve().is_relative_to(root) and p.is_file() and p.stat().st_mtime_ns <= written_by:
                p.unlink()
                for d in p.parents:  # nav/<world>/<mode>, then nav/<world>, ...: only if empty
                    if d == out or not d.resolve().is_relative_to(root):
                        break
                    d.rmdir()
        except OSError:
            continue


def _earlier_results(out: Path, settings: dict[str, Any], only: list[str]) -> dict[str, Any]:
    """What this run keeps of an earlier ``results.json`` in ``out``: the experiments it does not run
    again whose settings (:data:`EXPERIMENT_SETTINGS`) match this run's, with their ``settings`` and
    ``files``. The files of an earlier experiment that this run makes again, that was made with other
    settings, or that was interrupted, are removed (only those its ``files`` lists, or for an older
    results.json that lists none, :data:`FIXED_FILES`; none changed since), so results.json and the
    files beside it always agree. A setting an older results.json does not record counts as matching."""
    path = out / "results.json"
    try:
        prev = json.loads(path.read_text(encoding="utf-8"))
        written_by = path.stat().st_mtime_ns
    except (OSError, ValueError):
        return {}
    if not isinstance(prev, dict) or prev.get("study") != "atrv":
        return {}
    kept: dict[str, Any] = {"settings": {}, "files": {}}
    prev_settings = prev.get("settings") if isinstance(prev.get("settings"), dict) else {}
    prev_files = prev.get("files") if isinstance(prev.get("files"), dict) else None
    for exp in EXPERIMENTS:
        listed = prev_files.get(exp, []) if prev_files is not None else FIXED_FILES.get(exp, [])
        if exp not in prev:  # interrupted: its files are listed, its result is not
            _remove_written(out, listed, written_by)
            continue
        had = prev_settings.get(exp) if isinstance(prev_settings.get(exp), dict) else prev
        same = all(k not in had or had[k] == settings[k] for k in EXPERIMENT_SETTINGS[exp])
        if exp not in only and same:
            kept[exp] = prev[exp]
            kept["settings"][exp] = {k: settings[k] for k in EXPERIMENT_SETTINGS[exp]}
            kept["files"][exp] = listed
        else:
            _remove_written(out, listed, written_by)
    return kept


def main(argv: list[str] | None = None) -> int:
    """``navflow reproduce atrv [--out DIR] [--seed N] [--quick] [--only range,two,colour,nav]``.

    results.json is written after each experiment (``complete`` false until the last one), so an
    interrupted run (Ctrl-C: exit 130; SIGTERM: 143) keeps what it finished. With ``--only``, an earlier
    results.json in the same ``--out`` made with the same seed and size keeps its other experiments
    (``experiments`` lists every one present, ``ran`` this run's)."""
    from nav_core.cli import ArgumentParser, non_negative_int, path_arg, positive, sigterm_as_interrupt
    from nav_core.stop import STOP

    ap = ArgumentParser(prog="navflow reproduce atrv",
                        description="Reproduce the ATRV-mini paper's range, colour and navigation experiments")
    ap.add_argument("--out", default="runs/reproduce_atrv", type=path_arg,
                    help="output directory for results.json and the PNGs (default: runs/reproduce_atrv, under the current directory)")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="seed of the poses, world variation and sensor noise")
    ap.add_argument("--quick", action="store_true", help="a few points per experiment (for tests)")
    ap.add_argument("--only", default=",".join(EXPERIMENTS),
                    help=f"comma-separated subset of {','.join(EXPERIMENTS)}")
    ap.add_argument("--range-points", type=positive(int), default=None, help="range poses (default 32; quick 4)")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in EXPERIMENTS]
    if bad:
        print(f"{ap.prog}: error: argument --only: unknown experiment(s) {', '.join(bad)} (expected "
              f"{', '.join(EXPERIMENTS)})", file=sys.stderr)
        return 2
    if not only:  # '--only ""' or '--only ,' ran nothing and said the study was complete
        print(f"{ap.prog}: error: argument --only: no experiment named (got {args.only!r}; expected one or more "
              f"of {', '.join(EXPERIMENTS)}, comma-separated)", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        if out.exists() and not out.is_dir():
            raise NotADirectoryError(0, "is a file, not a directory")
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # before anything runs: nothing half-written
        print(f"{ap.prog}: error: argument --out: {out}: {e.strerror or e}", file=sys.stderr)
        return 2
    settings = {"seed": args.seed, "quick": bool(args.quick), "range_points": args.range_points or (4 if args.quick else 32)}
    results: dict[str, Any] = {"study": "atrv", **settings, "settings": {}, "files": {},
                               **_earlier_results(out, settings, only), "ran": [], "complete": False}
    t0 = time.perf_counter()

    def save(done: str | None) -> None:
        if done is not None:
            results["ran"].append(done)
            results["settings"][done] = {k: settings[k] for k in EXPERIMENT_SETTINGS[done]}
            results["files"][done] = _written(out, done, results[done])
        results["experiments"] = [k for k in EXPERIMENTS if k in results]
        results["wall_s"] = time.perf_counter() - t0
        write_json(out / "results.json", results)

    with sigterm_as_interrupt():  # SIGTERM stops the study as Ctrl-C does, with exit 143
        try:
            _experiments(args, only, out, results, save)
        except KeyboardInterrupt:
            reason, code = STOP.interrupted()
            results["interrupted"] = True
            for exp in [e for e in EXPERIMENTS if e in only]:  # what the one running wrote so far: a later run removes it
                if exp not in results["ran"]:
                    results["files"][exp] = _written(out, exp, None)
                    break
            save(None)
            done = ", ".join(results["ran"]) or "none"
            print(f"{reason}: finished experiments ({done}) are in {out / 'results.json'}", file=sys.stderr)
            return code
        results["complete"] = True
        save(None)
    print(f"results: {out / 'results.json'} ({results['wall_s']:.0f} s)")
    return 0


def _experiments(args, only: list[str], out: Path, results: dict[str, Any], save: Callable[[str], None]) -> None:
    """Run the chosen experiments in order, printing each table and saving results.json after each."""
    if "range" in only:
        bar = Progress("range")
        try:
            results["range"] = run_range(out, results["range_points"], args.seed, bar)
        finally:
            bar.close()
        print(range_table(results["range"]), end="\n\n")
        save("range")
    if "two" in only:
        bar = Progress("two")
        try:
            results["two"] = run_two(4 if args.quick else 16, args.seed, bar)
        finally:
            bar.close()
        print(two_table(results["two"]), end="\n\n")
        save("two")
    if "colour" in only:
        bar = Progress("colour")
        dists = [2.0] if args.quick else [1.5, 2.25, 3.0]
        lights = ("lab", "window") if args.quick else LIGHTS
        try:
            results["colour"] = run_colour(out, dists, lights, args.seed, bar)
        finally:
            bar.close()
        print(colour_table(results["colour"], "raw"), end="\n\n")
        print(colour_table(results["colour"], "filtered"), end="\n\n")
        print(colour_table(results["colour"], "in_view"), end="\n\n")
        print(colour_light_table(results["colour"]), end="\n\n")
        print(colour_channel_table(results["colour"]), end="\n\n")
        save("colour")
    if "nav" in only:
        bar = Progress("nav")
        worlds = ("atrv_two_obstacles",) if args.quick else NAV_WORLDS
        modes = {k: NAV_MODES[k] for k in (("vision+sonar", "sonar") if args.quick else NAV_MODES)}
        try:
            results["nav"] = run_nav(out, worlds, modes, args.seed, bar)
        finally:
            bar.close()
        print(nav_table(results["nav"]), end="\n\n")
        save("nav")


if __name__ == "__main__":
    sys.exit(main())
